"""Distributed training (learn/distributed.py): `tumbler train --nproc N` and torchrun, CPU / gloo,
2 ranks x 16 envs.  The weights are identical on every rank after every update, resume loads the
same checkpoint everywhere, only rank 0 writes, 2 x E and 1 x 2E envs both learn, and a rank that
dies or hangs makes the other stop with one clear line and a non-zero code, never hang."""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

from tumbler_app.learn import distributed
from tumbler_app.learn.checkpoint import load_training_checkpoint
from tumbler_app.learn.progress import read_history, read_progress
from tumbler_app.learn.runner import list_checkpoints
from tumbler_app.learn.train import add_train_args, run_train

ROOT = Path(__file__).resolve().parents[1]
ENVS = 16


def _args(run: Path, iterations: int, *extra: str, envs: int = ENVS, threads: int = 2) -> list[str]:
    # --threads is the whole machine's: each of two ranks gets one of 2 (a single process gets 1:
    # two torch threads on tiny batches only wait on each other, badly so on a busy machine)
    return ["train", "--mode", "hind", "--num-envs", str(envs), "--iterations", str(iterations),
            "--threads", str(threads), "--run-dir", str(run), *extra]


def _env(**extra: str) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK", "LOCAL_WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT")}
    return {**env, "GIT_PYTHON_REFRESH": "quiet", **extra}


def _run(argv: list[str], env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def _cli(*argv: str) -> list[str]:
    return [sys.executable, "-m", "tumbler_app.cli", *argv]


def _weights(log_dir: Path) -> dict[int, list[dict]]:
    return {rank: [json.loads(line) for line in (log_dir / f"rank{rank}.jsonl").read_text().splitlines()]
            for rank in (0, 1)}


def _checkpoint_hash(path: Path) -> str:
    data = load_training_checkpoint(path)
    return distributed.weights_hash(data["actor_state_dict"], data["critic_state_dict"])


def test_ranks_keep_identical_weights_through_torchrun_and_nproc_resume(tmp_path):
    run, log = tmp_path / "run", tmp_path / "weights"
    log.mkdir()
    env = _env(TUMBLER_TEST_WEIGHTS_DIR=str(log))
    # the documented command (torchrun's own parser would take an `--nproc` after the script for
    # its --nproc-per-node; the hung-rank test below checks that --nproc under WORLD_SIZE starts nothing)
    first = _run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                  "-m", "tumbler_app.cli", *_args(run, 2)], env)
    assert first.returncode == 0, first.stdout + first.stderr
    assert "distributed: 2 ranks x 16 envs, gloo, 1 thread on rank 0, seeds 0..1" in first.stdout
    got = _weights(log)
    assert [r["update"] for r in got[0]] == [1, 2]
    assert got[0] == got[1]                              # same weights and learning rate after each update
    assert got[0][0]["weights"] != got[0][1]["weights"]  # and they did train
    assert _checkpoint_hash(run / "model_2.pt") == got[0][-1]["weights"]
    # rank 0 alone writes: one record per iteration counting both ranks' samples, one tensorboard file
    assert [(r["iteration"], r["samples"]) for r in read_history(run)] == [(1, 2 * ENVS * 24), (2, 4 * ENVS * 24)]
    assert len(list(run.glob("events.out.tfevents.*"))) == 1
    assert first.stdout.count("it     1/2") == 1
    card = json.loads((run / "policy.json").read_text())
    assert card["world_size"] == 2 and card["num_envs"] == ENVS and card["samples"] == 4 * ENVS * 24

    # resume with --nproc: both ranks load model_2.pt; the optimizer state is not broadcast, so
    # identical weights after the next updates mean rank 1 loaded it too
    for path in log.iterdir():
        path.unlink()
    second = _run(_cli(*_args(run, 4, "--resume", "--nproc", "2")), env)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "iterations 2 -> 4" in second.stdout and "resumed from model_2.pt" in second.stdout
    got = _weights(log)
    assert [r["update"] for r in got[0]] == [1, 2] and got[0] == got[1]
    assert _checkpoint_hash(run / "model_4.pt") == got[0][-1]["weights"]
    assert [r["iteration"] for r in read_history(run)] == [1, 2, 3, 4]
    assert read_progress(run)["iteration"] == 4


def _value_losses(run: Path) -> list[float]:
    history = read_history(run)
    assert len(history) == 10
    for record in history:
        assert all(v is not None and math.isfinite(v) for v in record["losses"].values()), record
    return [r["losses"]["value"] for r in history]


def test_two_ranks_and_one_rank_with_the_same_batch_both_learn(tmp_path):
    two, one = tmp_path / "two", tmp_path / "one"
    started = time.monotonic()
    result = _run(_cli(*_args(two, 10, "--nproc", "2")), _env())
    assert result.returncode == 0, result.stdout + result.stderr
    result = _run(_cli(*_args(one, 10, envs=2 * ENVS, threads=1)), _env())
    assert result.returncode == 0, result.stdout + result.stderr
    for run in (two, one):
        losses = _value_losses(run)
        assert sum(losses[-3:]) < sum(losses[:3]), (run.name, losses)
        assert read_history(run)[-1]["samples"] == 10 * 2 * ENVS * 24     # the same samples either way
    print(f"2 x {ENVS} and 1 x {2 * ENVS} envs, 10 iterations each: {time.monotonic() - started:.0f} s")


def test_a_killed_rank_stops_the_other_with_a_clear_line(tmp_path):
    run = tmp_path / "run"
    started = time.monotonic()
    result = _run(_cli(*_args(run, 50, "--nproc", "2")),
                  _env(TUMBLER_DIST_TIMEOUT_S="20", TUMBLER_TEST_RANK_STOP="1:1:kill"), timeout=240)
    out = result.stdout + result.stderr
    assert result.returncode == 128 + 9, out                     # the launcher passes on rank 1's SIGKILL
    assert "tumbler train: error: rank 1 of 2 stopped (killed by SIGKILL)" in result.stderr, out
    assert "tumbler train: error: rank 0 of 2: rank 1 of 2 stopped or stopped answering" in result.stderr, out
    # rank 0 keeps what it trained (rank 1 died after update 1, rank 0 fails in update 2), ships nothing
    assert [done for done, _ in list_checkpoints(run)] == [1] and read_progress(run)["iteration"] == 1
    assert f"(saved {run / 'model_1.pt'}; continue with --resume)" in result.stderr
    assert not (run / "policy.pt").exists()
    print(f"killed rank: the run ended in {time.monotonic() - started:.0f} s")


def test_a_hung_rank_makes_the_other_exit_after_the_timeout(tmp_path):
    """Ranks started the way torchrun starts them (no launcher to end them): rank 1 stops answering
    after its first update; rank 0 gives up after TUMBLER_DIST_TIMEOUT_S and exits by itself."""
    run = tmp_path / "run"
    base = _env(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(distributed._free_port()), WORLD_SIZE="2",
                LOCAL_WORLD_SIZE="2", TUMBLER_DIST_TIMEOUT_S="20", TUMBLER_TEST_RANK_STOP="1:1:hang")
    # WORLD_SIZE is set: --nproc 2 must not start ranks of its own
    ranks = [subprocess.Popen(_cli(*_args(run, 50, "--nproc", "2")), cwd=ROOT,
                              env={**base, "RANK": str(r), "LOCAL_RANK": str(r)},
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for r in (0, 1)]
    try:
        started = time.monotonic()
        out, err = ranks[0].communicate(timeout=240)
        elapsed = time.monotonic() - started
    finally:
        for proc in ranks:
            proc.kill()
            proc.communicate()
    assert ranks[0].returncode == 1, out + err
    lines = [line for line in err.splitlines() if line.startswith("tumbler train: error:")]
    assert len(lines) == 1 and "rank 0 of 2: rank 1 of 2 stopped or stopped answering (timeout 20 s)" in lines[0], err
    assert "Traceback" not in err
    assert elapsed >= 20                                         # it waited the timeout, not for ever
    print(f"hung rank: rank 0 exited after {elapsed:.0f} s (timeout 20 s): {lines[0]}")


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_train_args(parser)
    return parser.parse_args(list(argv))


def test_bad_nproc_values_exit_2(tmp_path, capsys, monkeypatch):
    run = ["--run-dir", str(tmp_path / "r")]
    assert run_train(_parse("--nproc", "0", *run)) == 2
    assert "--nproc must be a positive integer, got 0" in capsys.readouterr().err
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert run_train(_parse("--nproc", "2", "--device", "cuda", *run)) == 2
    assert "--nproc 2 --device cuda needs 2 GPUs (one per rank); 1 visible" in capsys.readouterr().err
    assert run_train(_parse("--nproc", "2", "--device", "cuda:1", *run)) == 2
    assert "give --device cuda; rank r uses cuda:r" in capsys.readouterr().err
    monkeypatch.setenv(distributed.TIMEOUT_ENV, "soon")
    assert run_train(_parse("--nproc", "2", *run)) == 2
    assert "TUMBLER_DIST_TIMEOUT_S='soon'" in capsys.readouterr().err
    monkeypatch.delenv(distributed.TIMEOUT_ENV)
    assert run_train(_parse("--nproc", "2", "--resume", *run)) == 2   # checked once, before any rank starts
    assert "nothing to resume" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_threads_are_split_over_the_ranks_of_a_node():
    def split(threads, n):
        return [distributed.rank_threads(threads, distributed.World(r, r, n, n)) for r in range(n)]
    assert split(16, 2) == [8, 8] and split(5, 2) == [3, 2] and split(1, 2) == [1, 1]
    assert distributed.rank_device("cpu", distributed.World(1, 1, 2, 2)) == "cpu"
