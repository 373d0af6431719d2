"""Training progress: one terminal line per iteration, progress.json (the latest state, for model
cards) and history.jsonl (one record per iteration, for the learning curves) in the run dir.

`TrainingLog` replaces rsl-rl's Logger: it keeps rsl-rl's tensorboard scalars (losses, rewards,
episode extras, timings) and swaps its 30-line console block for one line.
"""
from __future__ import annotations

import contextlib
import datetime
import io
import json
import math
import os
import statistics
import time
from pathlib import Path

from rsl_rl.utils.logger import Logger

PROGRESS_FILE = "progress.json"
HISTORY_FILE = "history.jsonl"


def finite_or_none(value) -> float | None:
    """JSON has no NaN: a missing statistic is null."""
    return None if value is None or not math.isfinite(value) else float(value)


def read_history(run_dir: Path) -> list[dict]:
    path = Path(run_dir) / HISTORY_FILE
    if not path.is_file():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:   # the last line of a run killed mid-append
            continue
    return records


def read_progress(run_dir: Path) -> dict | None:
    path = Path(run_dir) / PROGRESS_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def truncate_history(run_dir: Path, iterations_done: int) -> list[dict]:
    """On resume, drop records of iterations after the checkpoint: they are trained again."""
    kept = [r for r in read_history(run_dir) if r["iteration"] <= iterations_done]
    path = Path(run_dir) / HISTORY_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in kept))
    os.replace(tmp, path)
    return kept


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def format_line(r: dict, target: int) -> str:
    def num(value, fmt):
        return format(value, fmt) if value is not None else "-"
    left = datetime.timedelta(seconds=int(r["eta_s"])) if r.get("eta_s") is not None else "-"
    return (f"it {r['iteration']:>5}/{target} | {r['samples_per_s'] / 1000:5.1f}k samples/s"
            f" | reward {num(r['mean_reward'], '8.3f')} | ep len {num(r['mean_episode_length'], '6.1f')}"
            f" | est loss {num(r['estimator_loss'], '.4f')}"
            f" | collect {r['collect_s']:.2f}s update {r['update_s']:.2f}s | {left} left")


class TrainingLog(Logger):
    """rsl-rl Logger with a one-line console display and JSON progress files."""

    def __init__(self, *args, run_dir: Path, run_meta: dict, target_iterations: int,
                 iterations_done: int = 0, samples_done: int = 0, wall_done_s: float = 0.0, curriculum=None,
                 **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.curriculum = curriculum    # read once per iteration, off the simulation step
        self.run_dir = Path(run_dir)
        self.run_meta = run_meta
        self.target_iterations = target_iterations
        self.iterations_done = iterations_done
        self.samples_done = samples_done
        self.wall_done_s = wall_done_s
        self._recent_iteration_s: list[float] = []

    def log(self, it: int, start_it: int, total_it: int, collect_time: float, learn_time: float,
            loss_dict: dict, learning_rate: float, action_std, rnd_weight=None, **kwargs) -> None:
        # rsl-rl writes the tensorboard scalars here; its console block is swallowed.
        with contextlib.redirect_stdout(io.StringIO()):
            super().log(it, start_it, total_it, collect_time, learn_time, loss_dict, learning_rate,
                        action_std, rnd_weight, **kwargs)
        iteration_s = collect_time + learn_time
        samples = self.cfg["num_steps_per_env"] * self.num_envs * self.gpu_world_size   # all ranks' envs
        self.iterations_done = it + 1
        self.samples_done += samples
        self.wall_done_s += iteration_s
        self._recent_iteration_s = (self._recent_iteration_s + [iteration_s])[-20:]
        remaining = self.target_iterations - self.iterations_done
        record = {
            "iteration": self.iterations_done,
            "samples": self.samples_done,
            "wall_s": round(self.wall_done_s, 3),
            "samples_per_s": samples / iteration_s,
            "collect_s": collect_time,
            "update_s": learn_time,
            "mean_reward": finite_or_none(statistics.mean(self.rewbuffer)) if self.rewbuffer else None,
            "mean_episode_length": finite_or_none(statistics.mean(self.lenbuffer)) if self.lenbuffer else None,
            "estimator_loss": finite_or_none(loss_dict.get("estimator")),
            "losses": {k: finite_or_none(v) for k, v in loss_dict.items()},
            "learning_rate": learning_rate,
            "action_std": float(action_std.detach().mean()),
            "eta_s": remaining * statistics.mean(self._recent_iteration_s),
            "time": time.time(),
        }
        if self.curriculum is not None:    # both read at the iteration's end
            record["terrain_level"] = self.curriculum.mean_level()
            record["terrain_levels"] = self.curriculum.mean_levels()
        if self.disable_logs:   # a distributed run's rank > 0: rank 0 prints and writes
            return
        if self.writer is not None:
            self.writer.add_scalar("Perf/samples_per_s", record["samples_per_s"], it)
            if "terrain_level" in record:
                self.writer.add_scalar("Curriculum/terrain_level", record["terrain_level"], it)
        print(format_line(record, self.target_iterations), flush=True)
        with open(self.run_dir / HISTORY_FILE, "a") as f:
            f.write(json.dumps(record) + "\n")
        write_json_atomic(self.run_dir / PROGRESS_FILE,
                           {**self.run_meta, "target_iterations": self.target_iterations, **record})
