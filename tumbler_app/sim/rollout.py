"""Closed-loop batched rollouts for evaluation: a TumblerEnv stepped by a policy, all agents at
once, with the evaluation (not the training schedule) deciding commands, kicks and policy swaps.

The episode never resets itself here (no contact termination of any kind, no timeout): the
suites decide what counts as failure and read the measured state every step."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .env import CONTROL_DT, EnvConfig, TumblerEnv
from ..robot.names import CONTACT_BODIES
from .modes import STAND_COS, get_mode, up_alignment


def eval_env(mode: str, agents: int, terrain: str = "plane", seed: int = 0, randomize: bool = True,
             start: str = "quad", seconds: float = 20.0, threads: int = 2,
             biped_tilt: tuple = (1.0, 1.0), fallen_tilt: tuple = (1.0, 1.0),
             floor_friction: float | None = None) -> TumblerEnv:
    """start: 'quad' (quadruped stance), 'stance' (the mode's own stance; for quad a hind or front
    stance, tilted a fraction biped_tilt of the way up) or 'fallen'.  floor_friction: every agent's,
    in place of the randomisation's draw (None: drawn)."""
    shares = {"quad": (1.0, 0.0, 0.0), "stance": (0.0, 1.0, 0.0), "fallen": (0.0, 0.0, 1.0)}[start]
    cfg = EnvConfig(mode=mode, num_envs=agents, terrain=terrain, seed=seed, threads=threads, randomize=randomize,
                    noise=True, pushes=False, command_interval_s=1e9, episode_s=seconds + 60.0,
                    reset_shares=shares, terminate_on_contact=False, terminate_on_limb_contact=False,
                    terminate_on_lifted_contact=False, fallen_grace_s=0.0, biped_tilt=tuple(biped_tilt),
                    fallen_tilt=tuple(fallen_tilt), floor_friction=floor_friction)
    return TumblerEnv(cfg)


FLIGHT_STEPS = int(round(0.3 / CONTROL_DT))    # 0.3 s: longer in the air is not standing


@dataclass
class PostureTracker:
    """Per-agent bookkeeping of the paper's failure rule and of standing in a mode."""
    mode: str
    n: int
    failed: np.ndarray = field(init=False)        # trunk, hip, thigh or calf touched the ground
    failed_step: np.ndarray = field(init=False)
    failed_bodies: np.ndarray = field(init=False)  # (n, 13) what touched at the failure (robot/names.CONTACT_BODIES)
    stand_step: np.ndarray = field(init=False)    # first step standing in the mode (-1: never)
    lifted_up_steps: np.ndarray = field(init=False)
    steps_since_stand: np.ndarray = field(init=False)
    airborne_steps: np.ndarray = field(init=False)   # steps since a stance foot last touched down

    def __post_init__(self):
        self.failed = np.zeros(self.n, bool)
        self.failed_step = np.full(self.n, -1)
        self.failed_bodies = np.zeros((self.n, len(CONTACT_BODIES)), bool)
        self.stand_step = np.full(self.n, -1)
        self.lifted_up_steps = np.zeros(self.n)
        self.steps_since_stand = np.zeros(self.n)
        self.airborne_steps = np.zeros(self.n, dtype=np.int64)

    def standing(self, q: dict) -> np.ndarray:
        m = get_mode(self.mode)
        cos = up_alignment(q["rot"], m)
        ok = (cos > STAND_COS) & (q["base_height"] > 0.75 * m.target_height)
        # On its feet, not thrown into the air: a stance foot touched down within FLIGHT_STEPS.
        # The flight phase of a hopping or bounding gait is not a fall (docs/decisions.md,
        # "Flight phase is not a fall").
        ok &= self.airborne_steps <= FLIGHT_STEPS
        if m.lifted.any():
            ok &= ~(q["feet_contact"] & m.lifted).any(axis=1)
        return ok

    def update(self, q: dict, step: int, count_failures: bool = True) -> None:
        m = get_mode(self.mode)
        grounded = (q["feet_contact"] & m.stance_feet).any(axis=1)
        self.airborne_steps = np.where(grounded, 0, self.airborne_steps + 1)
        touching = q["trunk_contact"] | (q["limb_contacts"] > 0)
        if count_failures:
            new = touching & ~self.failed
            self.failed_step[new] = step
            self.failed_bodies[new] = q["body_contacts"][new]
            self.failed |= touching
        st = self.standing(q)
        first = st & (self.stand_step < 0)
        self.stand_step[first] = step
        after = self.stand_step >= 0
        lifted_up = ~(q["feet_contact"] & m.lifted).any(axis=1)
        self.steps_since_stand += after
        self.lifted_up_steps += after & lifted_up

    def lifted_air_fraction(self) -> np.ndarray:
        return self.lifted_up_steps / np.maximum(self.steps_since_stand, 1)


class Runner:
    """Steps an eval env with a policy callable (obs, history) -> (actions, estimate)."""

    def __init__(self, env: TumblerEnv, policy):
        self.env, self.policy = env, policy
        self.obs = env.get_observations()
        self.step_count = 0
        self.estimate = np.zeros((env.num_envs, 6))

    def step(self) -> dict:
        actions, est = self.policy(self.obs["policy"].numpy(), self.obs["history"].numpy())
        self.estimate = np.asarray(est)
        self.obs, _, _, _ = self.env.step(torch.as_tensor(np.asarray(actions), dtype=torch.float32))
        self.step_count += 1
        return self.env.measure()

    def hand_over(self, policy, rows: np.ndarray | None = None) -> None:
        """Rows (default all) that policy takes over from here, as the app's Controller hands over:
        the previous-action input zeroed (TumblerEnv.forget_action).  A caller that mixes
        policies per row passes policy=None and picks the actions itself."""
        if policy is not None:
            self.policy = policy
        self.env.forget_action(rows)
        self.obs = self.env.get_observations()

    @property
    def time_s(self) -> float:
        return self.step_count * CONTROL_DT


def random_kick(env: TumblerEnv, rng: np.random.Generator, magnitude: float, rows=None) -> None:
    rows = np.arange(env.num_envs) if rows is None else rows
    ang = rng.uniform(-np.pi, np.pi, len(rows))
    env.push(rows, np.stack([np.cos(ang), np.sin(ang)], 1), magnitude)
