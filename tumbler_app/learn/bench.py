"""`tumbler bench`: raw MuJoCo stepping vs the full environment step, side by side.

Raw = the same per-env models stepped by the same rollout thread pool with constant controls
(mj_step only, 4 substeps per control step, nothing computed in Python).  Env = TumblerEnv.step
with random actions: physics + latency + sensors + balance math + rewards + resets + observations.
Both run in one process, on the same number of threads, interleaved in rounds so that a load
change on the machine hits both alike."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch

from tumbler_app.learn.config import PRECISIONS
from tumbler_app.sim.env import EnvConfig, TumblerEnv
from tumbler_app.sim.modes import MODE_NAMES


def _time_raw(env: TumblerEnv, steps: int) -> float:
    control = env._latency_control()
    t = time.perf_counter()
    for _ in range(steps):
        env.physics.step(control)
    return time.perf_counter() - t


def _time_env(env: TumblerEnv, steps: int, rng: torch.Generator) -> float:
    acts = [torch.randn(env.num_envs, 12, generator=rng) * 0.5 for _ in range(steps)]
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    return time.perf_counter() - t


def bench(num_envs: int, mode: str = "hind", threads: int = 2, seconds: float = 6.0, rounds: int = 3) -> dict:
    env = TumblerEnv(EnvConfig(mode=mode, num_envs=num_envs, threads=threads))
    rng = torch.Generator().manual_seed(0)
    _time_env(env, 5, rng)                       # warm-up: settle the robots, fill caches
    probe = max(5, int(2000 / num_envs * 5))
    per_step = _time_env(env, probe, rng) / probe
    steps = max(5, int(seconds / rounds / 2 / per_step))
    raw_t = env_t = 0.0
    for _ in range(rounds):
        raw_t += _time_raw(env, steps)
        env_t += _time_env(env, steps, rng)
    env.close()
    n = steps * rounds * num_envs
    env_sps, raw_sps = n / env_t, n / raw_t
    return {"num_envs": num_envs, "threads": threads, "env_steps_per_s": round(env_sps, 1),
            "raw_steps_per_s": round(raw_sps, 1), "ratio": round(env_sps / raw_sps, 3)}


def _check_args(args) -> str | None:
    if args.mode not in MODE_NAMES:
        return f"unknown mode {args.mode!r}; choose from hind, front, quad"
    if min(args.num_envs) <= 0 or args.threads <= 0 or args.iterations <= 0:
        return "--num-envs, --threads and --iterations must be positive"
    if args.seconds <= 0:
        return f"--seconds must be positive, got {args.seconds}"
    return None


def run_bench(args) -> int:
    problem = _check_args(args)
    if problem:
        print(f"tumbler bench: error: {problem}", file=sys.stderr)
        return 2
    if args.profile:
        from tumbler_app.learn.profile import format_profile, profile_json, profile_training
        for n in args.num_envs:
            result = profile_training(args.mode, n, args.iterations, args.threads, args.precision)
            print(json.dumps(profile_json(result)) if args.json else format_profile(result), flush=True)
        return 0
    results = []
    for n in args.num_envs:
        r = bench(n, mode=args.mode, threads=args.threads, seconds=args.seconds)
        results.append(r)
        if not args.json:
            print(f"{n:6d} envs  env {r['env_steps_per_s']:9.0f} steps/s   raw mj_step {r['raw_steps_per_s']:9.0f} "
                  f"steps/s   ratio {r['ratio']:.3f}   ({args.threads} threads)", flush=True)
    if args.json:
        print(json.dumps({"results": results}))
    return 0


def add_bench_args(p) -> None:
    p.add_argument("--num-envs", type=int, nargs="+", default=[256, 1024])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--mode", default="hind")
    p.add_argument("--seconds", type=float, default=6.0, help="measuring time per env count")
    p.add_argument("--json", action="store_true", help="print one JSON line")
    p.add_argument("--profile", action="store_true",
                   help="profile a real short training run instead: seconds per iteration in physics, the rest "
                        "of the env step, the policy forward, rsl-rl's bookkeeping and the PPO update")
    p.add_argument("--iterations", type=int, default=3, help="--profile: iterations measured after one warm-up")
    p.add_argument("--precision", choices=PRECISIONS, default="auto",
                   help="--profile: network precision (auto: bf16 only where the hardware has it)")
