"""A training run killed with SIGKILL, during and between saves, resumes from its newest
checkpoint: no corrupt newest file, the iteration count continues, the weights are the saved ones."""
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from tumbler_app.learn import checkpoint as ckpt
from tumbler_app.learn.progress import read_history, read_progress
from tumbler_app.learn.runner import list_checkpoints

ROOT = Path(__file__).resolve().parents[1]


def _train(run: Path, iterations: int, resume: bool) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "tumbler_app.cli", "train", "--mode", "hind", "--num-envs", "16",
           "--iterations", str(iterations), "--save-minutes", "0.002", "--keep", "100", "--threads", "1",
           "--run-dir", str(run)] + (["--resume"] if resume else [])
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_checkpoints(run: Path, n: int, proc, timeout: float = 240) -> None:
    deadline = time.time() + timeout
    while len(list_checkpoints(run)) < n:
        assert proc.poll() is None, proc.stdout.read()
        assert time.time() < deadline, "no checkpoints appeared"
        time.sleep(0.05)


def _assert_intact(run: Path) -> int:
    found = list_checkpoints(run)
    for _, path in found:                       # every file under a real name loads, the newest too
        ckpt.load_training_checkpoint(path)
    assert read_progress(run)["iteration"] >= 1
    return found[-1][0]


def test_sigkill_during_and_between_saves_then_resume(tmp_path):
    run = tmp_path / "run"
    rng = random.Random(0)
    proc = _train(run, 10_000, resume=False)
    _wait_for_checkpoints(run, 2, proc)
    newest = 0
    for kill in range(4):
        # saves come every iteration here (~0.1 s apart, each writing 6 MB), so random kill times
        # land both between saves and inside them
        time.sleep(rng.uniform(0.05, 0.6))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        newest = _assert_intact(run)
        if kill < 3:
            proc = _train(run, 10_000, resume=True)
            _wait_for_checkpoints(run, len(list_checkpoints(run)) + 2, proc)
    # a save cut off mid-write leaves only its temporary file, which resume ignores
    (run / f"model_{newest + 50}.pt.tmp").write_bytes(b"\x80\x02truncated")
    with open(run / "history.jsonl", "a") as f:
        f.write('{"iteration": 99')             # an append cut off by the kill
    saved = torch.load(run / f"model_{newest}.pt", weights_only=True)
    done = _train(run, newest, resume=True)       # target reached: loads and writes policy.pt only
    out, _ = done.communicate(timeout=240)
    assert done.returncode == 0, out
    assert f"iterations {newest} -> {newest}" in out and f"resumed from model_{newest}.pt" in out
    policy = torch.load(run / "policy.pt", weights_only=True)
    for name, tensor in saved["actor_state_dict"].items():
        assert torch.equal(policy["actor_state"][name], tensor), name
    more = _train(run, newest + 2, resume=True)
    out, _ = more.communicate(timeout=240)
    assert more.returncode == 0, out
    iterations = [r["iteration"] for r in read_history(run)]
    assert iterations == list(range(1, newest + 3))  # contiguous: nothing lost, nothing twice
    assert json.loads((run / "progress.json").read_text())["iteration"] == newest + 2
