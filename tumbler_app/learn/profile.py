"""`tumbler bench --profile`: where one training iteration's time goes, measured on a real short
run (the same env, networks and PPO as `tumbler train`, in a temporary run dir).

An iteration is 24 control steps of every env, then one PPO update.  The collection splits into
  physics         mj_step of all envs (4 substeps per control step, the rollout thread pool),
  env             the rest of TumblerEnv.step: latency, sensors, balance math, rewards, resets,
                  observations,
  policy forward  the actor (estimator in the path) and the critic on each step's observations,
  other           rsl-rl's storage and bookkeeping, what the three above do not cover;
and the update is rsl-rl's returns plus 5 epochs x 4 minibatches of PPO with the estimator loss."""
from __future__ import annotations

import contextlib
import io
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import torch

PHASES = ("physics", "env", "policy_forward", "other_collection", "ppo_update")


def _timed(totals: dict, name: str, fn):
    def wrapper(*args, **kwargs):
        started = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter() - started
    return wrapper


def profile_training(mode: str = "hind", num_envs: int = 1024, iterations: int = 3, threads: int = 2,
                     precision: str = "auto") -> dict:
    """Seconds per iteration in each phase, averaged over `iterations` after one warm-up iteration."""
    from .config import resolve_precision, train_config
    from .progress import read_history
    from .runner import TumblerRunner
    from .train import make_env

    torch.set_num_threads(threads)
    precision = resolve_precision(precision)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp)
        settings = {"mode": mode, "num_envs": num_envs, "terrain": "plane", "threads": threads,
                    "ablation": "none", "run_dir": run_dir}
        env = make_env(settings, seed=0)
        cfg = train_config(precision=precision)
        meta = {"mode": mode, "num_envs": num_envs, "profile": True}
        runner = TumblerRunner(env, cfg, run_dir, meta, iterations + 1, save_minutes=1e6)
        totals: dict = defaultdict(float)
        env.physics.step = _timed(totals, "physics", env.physics.step)
        env.step = _timed(totals, "env_step", env.step)
        runner.alg.act = _timed(totals, "policy_forward", runner.alg.act)
        with contextlib.redirect_stdout(io.StringIO()):
            runner.learn(1)                       # warm-up: caches, allocator, thread pool
            totals.clear()
            runner.learn(iterations)
        rows = read_history(run_dir)[-iterations:]
        raw_steps_per_s = _raw_steps_per_s(env)
        if runner.logger.writer is not None:
            runner.logger.writer.close()
        env.close()
    collect = sum(r["collect_s"] for r in rows) / iterations
    update = sum(r["update_s"] for r in rows) / iterations
    per_it = {k: v / iterations for k, v in totals.items()}
    phases = {"physics": per_it["physics"], "env": per_it["env_step"] - per_it["physics"],
              "policy_forward": per_it["policy_forward"],
              "other_collection": collect - per_it["env_step"] - per_it["policy_forward"], "ppo_update": update}
    total = collect + update
    return {"mode": mode, "num_envs": num_envs, "threads": threads, "precision": precision, "iterations": iterations,
            "seconds_per_iteration": {k: round(phases[k], 3) for k in PHASES}, "total_s": round(total, 3),
            "samples_per_s": round(num_envs * cfg["num_steps_per_env"] / total, 1),
            "raw_steps_per_s": round(raw_steps_per_s, 1)}


def _raw_steps_per_s(env, seconds: float = 3.0) -> float:
    """Control steps per second of bare mj_step on the same envs (4 substeps each, no env work):
    the ceiling that end-to-end training is measured against."""
    control = env._latency_control()
    env.physics.step(control)
    steps, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        env.physics.step(control)
        steps += 1
    return steps * env.num_envs / (time.perf_counter() - started)


def profile_json(result: dict) -> dict:
    """The one-line form: samples/s against raw mj_step steps/s, and the phases in seconds."""
    p = result["seconds_per_iteration"]
    return {"num_envs": result["num_envs"], "samples_per_s": result["samples_per_s"],
            "raw_steps_per_s": result["raw_steps_per_s"],
            "ratio": round(result["samples_per_s"] / result["raw_steps_per_s"], 3),
            "phases": {"physics": p["physics"], "env": p["env"], "policy": p["policy_forward"],
                       "bookkeeping": p["other_collection"], "update": p["ppo_update"]}}


def format_profile(result: dict) -> str:
    total = result["total_s"]
    lines = [f"one training iteration, {result['num_envs']} envs x 24 steps, {result['threads']} threads, "
             f"{result['precision']} (mean of {result['iterations']}):"]
    for name in PHASES:
        seconds = result["seconds_per_iteration"][name]
        lines.append(f"  {name.replace('_', ' '):17s} {seconds:6.3f} s  {100 * seconds / total:5.1f}%")
    lines.append(f"  {'total':17s} {total:6.3f} s  -> {result['samples_per_s']:.0f} samples/s end to end")
    lines.append(f"  raw mj_step        {result['raw_steps_per_s']:.0f} control steps/s "
                 f"(end to end / raw = {result['samples_per_s'] / result['raw_steps_per_s']:.2f})")
    return "\n".join(lines)
