"""`tumbler serve` as its own process, stopped the ways a server is stopped: SIGTERM (`docker stop`)
and Ctrl-C end it cleanly (exit 0, a complete .rrd); SIGKILL leaves an .rrd that reads back and
holds the steps up to about a second before the kill."""
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest
import rerun.chunk as rrc

from conftest import free_port

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 180          # imports and the first model build on a busy machine


class Serve:
    """`tumbler serve` on a free port, its output collected line by line."""

    def __init__(self, checkpoints: Path, rrd: Path, *extra: str):
        cmd = [sys.executable, "-m", "tumbler_app.cli", "serve", "--checkpoints", str(checkpoints),
               "--port", str(free_port()), "--rrd", str(rrd), "--max-seconds", "600", *extra]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.out, self.err = [], []
        for stream, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.err)):
            threading.Thread(target=lambda s=stream, l=lines: l.extend(s), daemon=True).start()

    def wait_until_serving(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not any("open http://127.0.0.1:" in line for line in self.out):
            assert self.proc.poll() is None, f"serve exited {self.proc.returncode}: {''.join(self.err)}"
            assert time.monotonic() < deadline, "serve did not start"
            time.sleep(0.05)

    def output(self) -> str:
        return "".join(self.out + self.err)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)


@pytest.fixture
def serve(untrained_checkpoints):
    started = []

    def start(rrd: Path, *extra: str) -> Serve:
        started.append(Serve(untrained_checkpoints, rrd, *extra))
        started[-1].wait_until_serving()
        return started[-1]

    yield start
    for s in started:
        s.kill()


def upright_batches(path: Path) -> list:
    """(send time in ns, steps) of each chunk of the per-step `upright` series, in file order.  The
    send time is that of the chunk's row ids, which Rerun stamps from the wall clock."""
    batches = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # a killed file has no footer: read as a stream
        for chunk in rrc.RrdReader(path).stream().to_chunks():
            if chunk.entity_path != "/upright" or chunk.is_static:
                continue
            batch = chunk.to_record_batch()
            row_id = batch.column("rerun.controls.RowId").to_pylist()[-1]
            batches.append((int.from_bytes(row_id[:8], "big"), batch.column("step").to_pylist()))
    return batches


def wait_for_growth(path: Path, times: int, timeout_s: float = 120) -> None:
    """Until the file has grown `times` times (a flush each)."""
    deadline, size, grown = time.monotonic() + timeout_s, -1, -1
    while grown < times:
        assert time.monotonic() < deadline, f"{path} grew only {grown} times"
        now = path.stat().st_size if path.exists() else -1
        if now > size:
            size, grown = now, grown + 1
        time.sleep(0.02)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "Ctrl-C"])
def test_sigterm_and_ctrl_c_shut_down_cleanly_with_a_complete_rrd(serve, tmp_path, signum):
    rrd = tmp_path / "serve.rrd"
    server = serve(rrd)
    wait_for_growth(rrd, 3)
    server.proc.send_signal(signum)
    assert server.proc.wait(timeout=60) == 0, server.output()
    assert f"stopping ({signal.Signals(signum).name})" in server.output()
    assert rrc.RrdReader(rrd).blueprints()           # the blueprint, sent first, reads back
    steps = [s for _, batch in upright_batches(rrd) for s in batch]
    # every step up to the signal, none missing (how many depends on how busy the machine is)
    assert len(steps) > 0 and steps == list(range(1, len(steps) + 1))


def test_sigkill_loses_at_most_the_last_second_of_the_rrd(serve, tmp_path):
    """At a quarter speed 50 steps (a batch) take 4 s to fill: only the once-a-second flush keeps
    the file this close to the kill."""
    rrd = tmp_path / "killed.rrd"
    server = serve(rrd, "--speed", "0.25")
    serving = time.monotonic()
    wait_for_growth(rrd, 2)                       # started logging (the time of the kill stays its own)
    time.sleep(max(0.0, serving + 4.0 - time.monotonic()))
    killed_ns = time.time_ns()
    server.proc.send_signal(signal.SIGKILL)
    server.proc.wait(timeout=30)
    batches = upright_batches(rrd)
    steps = [s for _, batch in batches for s in batch]
    assert len(batches) >= 2 and steps == list(range(1, len(steps) + 1))
    newest_s = (killed_ns - batches[-1][0]) / 1e9
    print(f"\nSIGKILL: {len(steps)} steps in the file, the newest sent {newest_s:.2f} s before the kill")
    assert newest_s < 1.2
