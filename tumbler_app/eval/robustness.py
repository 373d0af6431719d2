"""`tumbler eval --suite robustness`: the policy on flat ground with one physical change at a time
(a robot that is not quite our Go1, a floor that is not quite ours).

Each condition: 100 agents for 20 s on the nominal model (no domain randomisation) with that one
change, commands drawn every 5 s uniformly within the mode's trained range, 0.5 m/s kicks from
random directions at 7 s and 14 s.  Bipedal agents start on four legs and must stand up within 3 s;
an agent is upright when it passes survival's rule (no trunk, hip, thigh or calf contact, lifted
feet up >= 90% of the time, standing at the end).  vx_error: mean |vx - commanded vx| of the agents
that did not fail, after the stand-up.  causes: the agents that are not upright, each once, by the
first rule it broke (no stand-up in 3 s, a fall within those 3 s after standing, a fall within 2 s
of a kick, another fall, lifted feet down, not standing at the end)."""
from __future__ import annotations

import numpy as np

from ..sim.env import CONTROL_DT
from ..sim.modes import COMMAND_RANGES
from ..sim.rollout import PostureTracker, Runner, eval_env, random_kick


def _dofs(env):
    return env.dr.dofs


def _scale_servo(env, kp: float, kd: float) -> None:
    act = env.index.actuator_ids
    for m in env.physics.models:
        m.actuator_gainprm[act, 0] *= kp
        m.actuator_biasprm[act, 1] *= kp
        m.actuator_biasprm[act, 2] *= kd


def _trunk_payload(env, kg: float) -> None:
    trunk = env.dr.trunk
    for m in env.physics.models:
        m.body_mass[trunk] += kg
        env.dr.update_subtree_masses(m)


def _joint(env, field: str, value: float) -> None:
    for m in env.physics.models:
        getattr(m, field)[_dofs(env)] += value


def _latency(env, substeps: int) -> None:
    env.dr.latency[:] = substeps


# name -> how it changes an env's models (all agents alike)
CONDITIONS = {
    "nominal": lambda env: None,
    "damping1.0": lambda env: _joint(env, "dof_damping", 1.0),
    "frictionloss0.3": lambda env: _joint(env, "dof_frictionloss", 0.3),
    "payload3kg": lambda env: _trunk_payload(env, 3.0),
    "floor_friction0.25": lambda env: env.dr.fix_floor_friction(0.25),
    "kd0.5": lambda env: _scale_servo(env, 1.0, 0.5),
    "kd2": lambda env: _scale_servo(env, 1.0, 2.0),
    "latency20ms": lambda env: _latency(env, 4),
    "motor0.8": lambda env: _scale_servo(env, 0.8, 0.8),
}
BAR = 0.90


def condition_run(policy, mode: str, condition: str, agents: int = 100, seed: int = 0, seconds: float = 20.0) -> dict:
    env = eval_env(mode, agents, seed=seed, seconds=seconds, randomize=False)
    CONDITIONS[condition](env)
    rng = np.random.default_rng(seed)
    run = Runner(env, policy)
    track = PostureTracker(mode, agents)
    ranges = COMMAND_RANGES[mode]
    kicks = {int(7.0 / CONTROL_DT), int(14.0 / CONTROL_DT)}
    errors, cmd = [], np.zeros((agents, 3))
    for t in range(int(round(seconds / CONTROL_DT))):
        if t % int(5.0 / CONTROL_DT) == 0:
            cmd = np.stack([rng.uniform(lo, hi, agents) for lo, hi in ranges], axis=1)
            env.set_commands(np.arange(agents), cmd)
        if t in kicks:
            random_kick(env, rng, 0.5)
        q = run.step()
        track.update(q, t)
        if t * CONTROL_DT >= 3.0:
            errors.append(np.abs(q["v_heading"][:, 0] - cmd[:, 0]))
    stood = (track.stand_step >= 0) & (track.stand_step * CONTROL_DT <= 3.0)
    lifted = track.lifted_air_fraction() >= 0.9 if mode != "quad" else np.ones(agents, bool)
    up = track.standing(q)
    ok = ~track.failed & up & stood & lifted
    after_kick = np.zeros(agents, bool)
    for k in kicks:     # a fall within 2 s of a kick is the kick's
        after_kick |= (track.failed_step >= k) & (track.failed_step < k + int(2.0 / CONTROL_DT))
    # every agent that is not upright, once, by the first rule it broke: what blocks the bar
    fell = stood & track.failed
    early = fell & (track.failed_step * CONTROL_DT < 3.0)    # up, then down within the stand-up's 3 s
    causes = {"no_stand_up": int((~stood).sum()), "fell_in_stand_up": int(early.sum()),
              "fell_after_kick": int((fell & ~early & after_kick).sum()),
              "fell_otherwise": int((fell & ~early & ~after_kick).sum()),
              "lifted_feet_down": int((stood & ~track.failed & ~lifted).sum()),
              "down_at_end": int((stood & ~track.failed & lifted & ~up).sum())}
    env.close()
    e = np.array(errors)[:, ~track.failed]
    return {"upright_rate": float(ok.mean()), "vx_error": float(e.mean()) if e.size else None, "causes": causes}


def robustness_suite(policy, mode: str, agents: int = 100, seed: int = 0, conditions=None, progress=print) -> dict:
    chosen = list(conditions or CONDITIONS)
    unknown = [c for c in chosen if c not in CONDITIONS]
    if unknown:
        raise ValueError(f"unknown condition {', '.join(unknown)}; choose from {', '.join(CONDITIONS)}")
    out = {"suite": "robustness", "mode": mode, "agents": agents, "seed": seed, "bar": BAR, "conditions": {}}
    for c in chosen:
        out["conditions"][c] = condition_run(policy, mode, c, agents, seed)
        progress(f"  {c}: {out['conditions'][c]}")
    out["passed"] = all(r["upright_rate"] >= BAR for r in out["conditions"].values())
    return out
