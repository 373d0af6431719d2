"""Record where one mode's policies hand over to another's: the states of the hind and front
policies walking, saved as a start bank (sim/start_bank.py) for a quad training run, or of the
quad policy walking, for a hind or front run (its rear-ups start from them).

Each policy starts in the quadruped stance (a bipedal one rises), and walks under random
commands with an occasional small kick; every SNAPSHOT_S while it stands in its mode (no trunk,
thigh or calf contact so far), its state is kept.  That is the distribution a mode switch meets
in the app and in `tumbler eval --suite transitions`, recorded with other seeds than the
evaluation's.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.rollout import PostureTracker, Runner, eval_env, random_kick
from ..sim.env import CONTROL_DT
from ..sim.observations import OBS_DIM
from ..sim.start_bank import save_start_bank
from .checkpoint import load_policy

SNAPSHOT_S = 0.25
WALK_S = (1.5, 8.0)          # keep states from 1.5 s (risen) to 8 s
COMMANDS = ((-0.3, 0.5), (-0.2, 0.2), (-0.4, 0.4))   # vx, vy (m/s), yaw rate (rad/s)


def record_walking_states(policy, agents: int, seed: int, threads: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kept states (k, nstate), the joint targets acting in them (k, 3, 12), less each
    robot's joint offsets, and the history frames before each state's own (k, 3 * OBS_DIM)."""
    mode = policy.meta["mode"]
    env = eval_env(mode, agents, seed=seed, seconds=WALK_S[1], threads=threads)
    rng = np.random.default_rng(seed)
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    kept, targets, history = [], [], []
    every = int(round(SNAPSHOT_S / CONTROL_DT))
    for t in range(int(WALK_S[1] / CONTROL_DT)):
        if t % int(2.0 / CONTROL_DT) == 0:
            env.set_commands(np.arange(agents), np.stack([rng.uniform(lo, hi, agents) for lo, hi in COMMANDS], 1))
        if t == int(4.0 / CONTROL_DT):
            random_kick(env, rng, 0.4)
        q = run.step()
        track.update(q, t)
        if t * CONTROL_DT >= WALK_S[0] and t % every == 0:
            good = ~track.failed & track.standing(q)
            kept.append(env.physics.state[good].copy())
            targets.append(env.targets[good] - env.dr.joint_offset[good, None, :])
            history.append(env.history[good, :-OBS_DIM].copy())
    env.close()
    return np.concatenate(kept), np.concatenate(targets), np.concatenate(history)


def record_handover_bank(policy_paths: list, path: Path, for_mode: str = "quad", agents: int = 256,
                         seed: int = 1000, threads: int = 2) -> dict:
    """Record the bank of every policy in policy_paths into path, for a for_mode run to start
    from: bipedal policies for a quad run, the quad policy for a hind or front one; a summary dict."""
    recorded, recorded_targets, recorded_history, modes = [], [], [], []
    for source in policy_paths:
        policy = load_policy(source)
        mode = policy.meta["mode"]
        if (mode == "quad") == (for_mode == "quad"):
            wanted = "hind and front policies" if for_mode == "quad" else "quad policy"
            raise ValueError(f"{source}: a {mode} policy; the {for_mode} run's handover bank records the {wanted}")
        got, got_targets, got_history = record_walking_states(policy, agents, seed, threads)
        if len(got) == 0:
            raise ValueError(f"{source}: the {mode} policy never stood, so it leaves no handover states")
        recorded.append(got)
        recorded_targets.append(got_targets)
        recorded_history.append(got_history)
        modes.append(mode)
    picks = balance_by_mode([len(r) for r in recorded], modes, np.random.default_rng(seed))
    counts = {}
    for mode, pick in zip(modes, picks):
        counts[mode] = counts.get(mode, 0) + len(pick)
    save_start_bank(path, np.concatenate([r[p] for r, p in zip(recorded, picks)]),
                    np.repeat(modes, [len(p) for p in picks]), [str(p) for p in policy_paths],
                    targets=np.concatenate([t[p] for t, p in zip(recorded_targets, picks)]),
                    history=np.concatenate([h[p] for h, p in zip(recorded_history, picks)]))
    return {"path": str(path), "states": counts}


def balance_by_mode(sizes: list, modes: list, rng: np.random.Generator) -> list:
    """Which of each file's recorded states to keep (sorted indices), so each mode holds as many
    as the smallest, split evenly among its files: a bank is drawn uniformly, and a second hind
    file must not halve the front starts."""
    per_mode = min(sum(n for n, m in zip(sizes, modes) if m == mode) for mode in set(modes))
    return [np.sort(rng.choice(n, min(n, per_mode // modes.count(mode)), replace=False))
            for n, mode in zip(sizes, modes)]
