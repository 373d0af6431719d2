"""The paper's experiments (Figs. 1c, 4c, 5, 6, 7) on our MuJoCo Go1."""
from __future__ import annotations

from collections import Counter

import numpy as np

from ..robot.names import CONTACT_BODIES
from ..sim.env import CONTROL_DT, STILL_START_S
from ..sim.modes import get_mode, heading_yaw
from ..sim.observations import ESTIMATE_DIM, FRICTION_INDEX
from ..sim.rollout import PostureTracker, Runner, eval_env, random_kick

PAPER_TERRAINS = ("plane", "slope20", "uneven4", "uneven8", "rough4", "rough8")
# The paper ran its comparison in Isaac Gym; legged_gym's play script, which the authors' code
# builds on, evaluates with floor friction not randomised (the terrain's 1.0).  Drawn per agent
# from the training range instead, slope20 would hold some agents below tan(20 deg) = 0.36, where
# no policy can stand still on it; low floor friction is the robustness suite's condition.
PAPER_FRICTION = 1.0
CHECKPOINT_STEPS = (200, 400, 600, 800, 1000)


def paper_terrain_run(policy, mode: str, terrain: str, agents: int, steps: int, seed: int,
                      command: float = 0.8, settle_s: float = STILL_START_S, friction: float | None = None) -> dict:
    """Fig. 6: walk forward at `command` m/s; an agent fails once trunk, hip, thigh or calf touch
    the ground.  Success at each checkpoint step = agents not failed by then.  Bipedal agents
    start on four legs and are given settle_s to stand before the command starts.  friction: every
    agent's floor friction (None: drawn from the eval randomisation)."""
    env = eval_env(mode, agents, terrain=terrain, seed=seed, seconds=steps * CONTROL_DT, floor_friction=friction)
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    cmd = np.zeros((agents, 3))
    cmd[:, 0] = command
    vx = []
    settle = int(round(settle_s / CONTROL_DT)) if mode != "quad" else 0   # the step the command starts
    for t in range(steps):
        env.set_commands(np.arange(agents), cmd if t >= settle else cmd * 0)
        q = run.step()
        track.update(q, t)
        if t >= settle:
            vx.append(np.where(track.failed, np.nan, q["v_heading"][:, 0]))
        if track.failed.all():      # the steps left would change no figure: every agent has failed
            break
    env.close()
    vx += [np.full(agents, np.nan)] * (max(steps - settle, 0) - len(vx))
    failed = track.failed_step >= 0
    # what blocks the bar: which bodies touched first, and how many fell before the command
    touched = track.failed_bodies[failed].sum(axis=0)
    causes = {"failed": int(failed.sum()), "before_command": int((failed & (track.failed_step < settle)).sum()),
              "first_contacts": {b: int(n) for b, n in zip(CONTACT_BODIES, touched) if n}}
    marks = [s for s in CHECKPOINT_STEPS if s <= steps] or [steps]
    success = {str(s): float(1.0 - ((track.failed_step >= 0) & (track.failed_step < s)).mean()) for s in marks}
    v = np.array(vx)
    with np.errstate(all="ignore"):
        vx_mean = float(np.nanmean(v)) if np.isfinite(v).any() else None
        vx_rmse = float(np.sqrt(np.nanmean((v - command) ** 2))) if np.isfinite(v).any() else None
    return {"success": success, "causes": causes, "vx_mean": vx_mean, "vx_rmse": vx_rmse,
            "vx_trace": np.nanmean(v, axis=1).tolist() if len(v) else []}


def paper_suite(policy, mode: str, checkpoint: str, agents: int = 100, steps: int = 1000, repeats: int = 10,
                terrains=PAPER_TERRAINS, seed: int = 0, progress=print, friction: float | None = PAPER_FRICTION) -> dict:
    out = {"suite": "paper", "mode": mode, "checkpoint": checkpoint, "agents": agents, "steps": steps,
           "repeats": repeats, "seed": seed, "command_mps": 0.8,
           "floor_friction": "randomized" if friction is None else friction, "terrains": {}}
    for terrain in terrains:
        runs = []
        for r in range(repeats):
            runs.append(paper_terrain_run(policy, mode, terrain, agents, steps, seed + 1000 * r, friction=friction))
            progress(f"  {terrain} repeat {r + 1}/{repeats}: success {runs[-1]['success']}")
        keys = runs[0]["success"].keys()
        vxm = [x["vx_mean"] for x in runs if x["vx_mean"] is not None]
        vxr = [x["vx_rmse"] for x in runs if x["vx_rmse"] is not None]
        out["terrains"][terrain] = {
            "success_mean": {k: float(np.mean([x["success"][k] for x in runs])) for k in keys},
            "success_std": {k: float(np.std([x["success"][k] for x in runs])) for k in keys},
            "vx_mean": float(np.mean(vxm)) if vxm else None,
            "vx_rmse": float(np.mean(vxr)) if vxr else None,
            "vx_trace": runs[0]["vx_trace"],
            "causes": {"failed": sum(x["causes"]["failed"] for x in runs),
                       "before_command": sum(x["causes"]["before_command"] for x in runs),
                       "first_contacts": dict(sum((Counter(x["causes"]["first_contacts"]) for x in runs),
                                                 Counter()).most_common())},
        }
    return out


def push_suite(policy, mode: str, directions: int = 8, magnitudes=None, agents_per_cell: int = 10,
               seed: int = 0, settle_s: float = 3.0, watch_s: float = 3.0) -> dict:
    """Fig. 4c: kicks from `directions` horizontal directions (relative to the heading: 0 deg =
    from behind, pushing forward) at increasing magnitudes; per direction the largest magnitude
    after which >= 90% of agents still stand watch_s later.  All cells run as one batch."""
    mags = np.round(np.arange(0.25, 3.01, 0.25), 2) if magnitudes is None else np.asarray(magnitudes, float)
    angles = np.arange(directions) * 2 * np.pi / directions
    cells = [(a, m) for a in angles for m in mags]
    n = len(cells) * agents_per_cell
    env = eval_env(mode, n, seed=seed)
    run = Runner(env, policy)
    for t in range(int(settle_s / CONTROL_DT)):
        run.step()
    q = env.measure()
    yaw = heading_yaw(q["rot"], get_mode(mode))
    cell_angle = np.repeat([a for a, _ in cells], agents_per_cell)
    cell_mag = np.repeat([m for _, m in cells], agents_per_cell)
    world = yaw + cell_angle
    track = PostureTracker(mode, n)
    standing_before = track.standing(q)
    for m in np.unique(cell_mag):
        rows = np.flatnonzero(cell_mag == m)
        env.push(rows, np.stack([np.cos(world[rows]), np.sin(world[rows])], 1), float(m))
    for t in range(int(watch_s / CONTROL_DT)):
        q = run.step()
        track.update(q, t)
    ok = standing_before & ~track.failed & track.standing(q)
    env.close()
    result = {}
    for a in angles:
        best = 0.0
        for m in mags:
            sel = (cell_angle == a) & (cell_mag == m)
            if ok[sel].mean() >= 0.9:
                best = float(m)
            else:
                break
        result[f"{np.degrees(a):.1f}"] = best
    return {"suite": "push", "mode": mode, "directions_deg": list(result), "max_survived_mps": result,
            "magnitudes": mags.tolist(), "agents_per_cell": agents_per_cell}


def kick_recovery(policy, mode: str = "hind", agents: int = 100, seed: int = 0, kick: float = 2.5,
                  limit_s: float = 8.0) -> dict:
    """Fig. 5 extended: after a strong kick, how many stand again within limit_s, and when."""
    env = eval_env(mode, agents, seed=seed)
    run = Runner(env, policy)
    for t in range(int(3.0 / CONTROL_DT)):
        run.step()
    random_kick(env, np.random.default_rng(seed), kick)
    track = PostureTracker(mode, agents)
    down = np.zeros(agents, bool)
    back_step = np.full(agents, -1)
    for t in range(int(limit_s / CONTROL_DT)):
        q = run.step()
        track.update(q, t, count_failures=False)
        st = track.standing(q)
        down |= ~st
        first = down & st & (back_step < 0)
        back_step[first] = t
    env.close()
    fell = down
    rec = fell & (back_step >= 0)
    return {"kick_mps": kick, "knocked_down_rate": float(fell.mean()),
            "recovered_rate": float(rec.sum() / max(fell.sum(), 1)),
            "mean_time_s": float((back_step[rec] * CONTROL_DT).mean()) if rec.any() else None}


def estimator_suite(policy, mode: str, agents: int = 32, seconds: float = 10.0, seed: int = 0) -> dict:
    """Fig. 1c: estimated vs true body velocity and CoM-CoP vector (base frame) over rollouts."""
    env = eval_env(mode, agents, seed=seed, seconds=seconds)
    rng = np.random.default_rng(seed)
    run = Runner(env, policy)
    est, true = [], []
    for t in range(int(seconds / CONTROL_DT)):
        if t % 150 == 0:
            c = rng.uniform(-0.5, 0.5, (agents, 3))
            env.set_commands(np.arange(agents), c)
        obs_target = env.estimator_target.copy()
        q = run.step()
        est.append(run.estimate.copy())
        true.append(obs_target)
    friction = env.dr.friction.copy()
    env.close()
    e, y = np.array(est), np.array(true)           # (T, agents, 6 or 7), (T, agents, 6)
    rmse = np.sqrt(((e[..., :ESTIMATE_DIM] - y) ** 2).mean(axis=(0, 1)))
    out = {"suite": "estimator", "mode": mode, "agents": agents, "seconds": seconds,
           "velocity_rmse": rmse[:3].tolist(), "com_cop_rmse": rmse[3:].tolist(),
           "trace_estimate": e[:, 0, :ESTIMATE_DIM].tolist(), "trace_true": y[:, 0].tolist()}
    if e.shape[-1] > FRICTION_INDEX:     # an estimator that guesses the floor friction, against each agent's drawn one
        out["friction_rmse"] = float(np.sqrt(((e[..., FRICTION_INDEX] - friction) ** 2).mean()))
    return out
