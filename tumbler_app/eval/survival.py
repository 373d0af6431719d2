"""Issue 3's bars: survival, transitions and recovery of the shipped policies, and how the quad
policy comes down from bipedal stances (come_down: what front->quad depends on).

survival: 100 agents, flat ground, 20 s (1000 steps), commands resampled every 5 s uniformly in
vx, vy, yaw rate in [-0.5, 0.5], 0.5 m/s kicks from random directions every 4 s, domain
randomisation on.  Bipedal agents start in the quadruped stance and must stand up within 3 s,
never touch the ground with trunk, hip, thigh or calf, keep the lifted feet up >= 90% of the time
after standing, and be standing at the end.  Plus velocity tracking: a forward command (0.5 m/s
on two legs; vx uniform in [-1, 1] on four) held for 10 s after a 3 s stand-up.
"""
from __future__ import annotations

import numpy as np
import torch

from ..sim.env import CONTROL_DT
from ..sim.modes import VIA_QUAD_S
from ..sim.observations import ESTIMATE_DIM
from ..sim.rollout import PostureTracker, Runner, eval_env, random_kick

BARS = {"hind": 0.95, "front": 0.90, "quad": 0.99}


def survival(policy, mode: str, agents: int = 100, seed: int = 0, seconds: float = 20.0) -> dict:
    env = eval_env(mode, agents, seed=seed, seconds=seconds)
    rng = np.random.default_rng(seed)
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    steps = int(round(seconds / CONTROL_DT))
    for t in range(steps):
        if t % int(5.0 / CONTROL_DT) == 0:
            env.set_commands(np.arange(agents), rng.uniform(-0.5, 0.5, (agents, 3)))
        if t > 0 and t % int(4.0 / CONTROL_DT) == 0:
            random_kick(env, rng, 0.5)
        q = run.step()
        track.update(q, t)
    end_standing = track.standing(q)
    stood_in_time = (track.stand_step >= 0) & (track.stand_step * CONTROL_DT <= 3.0)
    ok = ~track.failed & end_standing & stood_in_time
    if mode != "quad":
        ok &= track.lifted_air_fraction() >= 0.9
    env.close()
    stood = track.stand_step >= 0
    tracking = velocity_tracking(policy, mode, agents, seed + 1)
    return {"suite": "survival", "mode": mode, "agents": agents, "upright_rate": float(ok.mean()),
            "stand_up_time_s": float((track.stand_step[stood] * CONTROL_DT).mean()) if stood.any() else None,
            "vx_error": tracking["vx_error"], "vx_rmse": tracking["vx_rmse"],
            "failed_rate": float(track.failed.mean()), "bar": BARS[mode],
            # bars: mean forward error <= 0.15 m/s on two legs, vx RMSE <= 0.15 m/s on four
            "passed": bool(ok.mean() >= BARS[mode]
                           and tracking["vx_rmse" if mode == "quad" else "vx_error"] <= 0.15)}


def velocity_tracking(policy, mode: str, agents: int = 100, seed: int = 1, settle_s: float = 3.0,
                      hold_s: float = 10.0) -> dict:
    """Mean |vx - command| and RMSE in the heading frame while a forward command is held
    (agents that fell are excluded from the mean, counted in `tracked_agents`)."""
    env = eval_env(mode, agents, seed=seed, seconds=settle_s + hold_s)
    rng = np.random.default_rng(seed)
    vx_cmd = np.full(agents, 0.5) if mode != "quad" else rng.uniform(-1.0, 1.0, agents)
    cmd = np.zeros((agents, 3))
    cmd[:, 0] = vx_cmd
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    errs = []
    for t in range(int((settle_s + hold_s) / CONTROL_DT)):
        env.set_commands(np.arange(agents), cmd if t * CONTROL_DT >= 1.0 or mode == "quad" else cmd * 0)
        q = run.step()
        track.update(q, t)
        if t * CONTROL_DT >= settle_s:
            errs.append(q["v_heading"][:, 0] - vx_cmd)
    env.close()
    e = np.array(errs)                      # (T, agents)
    keep = ~track.failed
    if not keep.any():
        return {"vx_error": float("inf"), "vx_rmse": float("inf"), "tracked_agents": 0}
    # the command is tracked on average: mean over time of the velocity, then the error
    return {"vx_error": float(np.abs(e[:, keep].mean(axis=0)).mean()),
            "vx_rmse": float(np.sqrt((e[:, keep] ** 2).mean())), "tracked_agents": int(keep.sum())}


def transitions(policies: dict, agents: int = 100, seed: int = 0, before_s: float = 5.0, after_s: float = 6.0,
                via_quad_s: float = VIA_QUAD_S) -> dict:
    """Switch a walking agent's policy mid-episode; success = standing in the new mode at the end
    with no trunk/thigh/calf contact after the switch.  `rates` holds the issue's four switches;
    `via_quad` the hind <-> front switches the app makes, with the quad policy in between for
    via_quad_s (from the switch on, every contact counts), and the same switches made directly."""
    pairs = [("quad", "hind"), ("hind", "quad"), ("quad", "front"), ("front", "quad")]
    rates = {f"{a}->{b}": _switch_rate(policies, a, b, agents, seed, before_s, after_s) for a, b in pairs}
    bipedal = [("hind", "front"), ("front", "hind")]
    via = {f"{a}->{b}": _switch_rate(policies, a, b, agents, seed, before_s, after_s, via_quad_s) for a, b in bipedal}
    direct = {f"{a}->{b}": _switch_rate(policies, a, b, agents, seed, before_s, after_s) for a, b in bipedal}
    return {"suite": "transitions", "agents": agents, "rates": rates,
            "via_quad": {"seconds": via_quad_s, "rates": via, "direct_rates": direct}}


def _switch_rate(policies: dict, a: str, b: str, agents: int, seed: int, before_s: float, after_s: float,
                 via_quad_s: float = 0.0) -> float | None:
    """Walk agents in mode a (forward commands U(0, 0.4) m/s) for before_s, then hand over to b,
    optionally through the quad policy for via_quad_s; the share standing in b at the end."""
    needed = {a, b} | ({"quad"} if via_quad_s > 0 else set())
    if not needed <= set(policies):
        return None
    env = eval_env(a, agents, seed=seed)
    rng = np.random.default_rng(seed)
    run = Runner(env, policies[a])
    cmd = np.zeros((agents, 3))
    cmd[:, 0] = rng.uniform(0.0, 0.4, agents)
    env.set_commands(np.arange(agents), cmd)
    for t in range(int(before_s / CONTROL_DT)):
        run.step()
    track = PostureTracker(b, agents)
    handovers = ([("quad", via_quad_s)] if via_quad_s > 0 else []) + [(b, after_s)]
    t = 0
    for mode, seconds in handovers:
        run.hand_over(policies[mode])
        for _ in range(int(round(seconds / CONTROL_DT))):
            q = run.step()
            track.update(q, t)
            t += 1
    env.close()
    return float((~track.failed & track.standing(q)).mean())


def recovery(policy, mode: str = "hind", agents: int = 100, seed: int = 0, limit_s: float = 6.0,
             roll: float = 1.0) -> dict:
    """From fallen poses (side or back; with roll < 1 rolled only that fraction of the way), the
    rate standing in the mode again within limit_s."""
    env = eval_env(mode, agents, seed=seed, start="fallen", fallen_tilt=(roll, roll))
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    for t in range(int(limit_s / CONTROL_DT)):
        q = run.step()
        track.update(q, t, count_failures=False)
    env.close()
    ok = track.stand_step >= 0
    return {"suite": "recovery", "mode": mode, "agents": agents, "roll": roll, "recovered_rate": float(ok.mean()),
            "mean_time_s": float((track.stand_step[ok] * CONTROL_DT).mean()) if ok.any() else None}


def recovery_with_quad(policy, quad_policy, mode: str, agents: int = 100, seed: int = 0,
                       limit_s: float = 10.0) -> dict:
    """From fallen poses, a bipedal mode with the quad policy's help (sim/getup.py): the rate
    standing in the mode again within limit_s, and how many agents the quad policy helped."""
    from ..sim.getup import GetUpHandover
    env = eval_env(mode, agents, seed=seed, start="fallen")
    run = Runner(env, policy)
    own, quad = policy, quad_policy
    track = PostureTracker(mode, agents)
    four = PostureTracker("quad", agents)
    handover = GetUpHandover(agents, mode, CONTROL_DT)
    helped = np.zeros(agents, bool)
    q = env.measure()
    for t in range(int(limit_s / CONTROL_DT)):
        obs, history = run.obs["policy"].numpy(), run.obs["history"].numpy()
        actions, estimate = own(obs, history)
        if handover.helping.any():
            quad_actions, quad_estimate = quad(obs, history)
            actions = np.where(handover.helping[:, None], quad_actions, actions)
            # the paper's six estimates: one of the two may also guess the floor friction
            estimate = np.where(handover.helping[:, None], quad_estimate[:, :ESTIMATE_DIM], estimate[:, :ESTIMATE_DIM])
        run.estimate = np.asarray(estimate)
        run.obs, _, _, _ = env.step(torch.as_tensor(np.asarray(actions), dtype=torch.float32))
        q = env.measure()
        track.update(q, t, count_failures=False)
        four.update(q, t, count_failures=False)
        standing = track.standing(q)
        # upright as a quadruped (a trotting quad policy seldom has all four feet down at once)
        on_four_feet = four.standing(q) & ~q["trunk_contact"]
        lying = ~standing & ~on_four_feet
        take, give = handover.update(lying & (track.stand_step < 0), on_four_feet)
        helped |= take
        if (take | give).any():      # the policy that takes over forgets the other's last action
            run.hand_over(None, np.flatnonzero(take | give))
    env.close()
    ok = track.stand_step >= 0
    return {"suite": "recovery", "mode": mode, "agents": agents, "limit_s": limit_s, "with_quad": True,
            "recovered_rate": float(ok.mean()),
            "mean_time_s": float((track.stand_step[ok] * CONTROL_DT).mean()) if ok.any() else None,
            "helped_by_quad": float(helped.mean()),
            "recovered_when_helped": float(ok[helped].mean()) if helped.any() else None}


COME_DOWN_TILTS = (0.4, 0.6, 0.8, 1.0)


def come_down(policy, agents: int = 100, seed: int = 0, tilts=COME_DOWN_TILTS, seconds: float = 3.0) -> dict:
    """The quad policy from static hind and front stances tilted a fraction of the way up (half the
    agents each, zero command): the rate on four feet at the end with no trunk / thigh / calf
    contact on the way, per stance and tilt.  Tilt 1.0 is the full stance the bipedal policies hold."""
    rates = {"hind": {}, "front": {}}
    for f in tilts:
        env = eval_env("quad", agents, seed=seed, start="stance", seconds=seconds, biped_tilt=(f, f))
        nose_down = env.measure()["rot"][:, 2, 0] < 0          # body x axis pointing down: front stance
        env.set_commands(np.arange(agents), np.zeros((agents, 3)))
        run = Runner(env, policy)
        track = PostureTracker("quad", agents)
        for t in range(int(seconds / CONTROL_DT)):
            q = run.step()
            track.update(q, t)
        ok = ~track.failed & track.standing(q)
        for name, rows in (("hind", ~nose_down), ("front", nose_down)):
            rates[name][f"{f:g}"] = float(ok[rows].mean()) if rows.any() else None
        env.close()
    return {"suite": "comedown", "mode": "quad", "agents": agents, "seconds": seconds, "rates": rates}
