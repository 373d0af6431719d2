"""The batched TumblerNet training environment (rsl-rl-lib 5.5.1 VecEnv).

One control step (50 Hz) = 4 physics steps of 5 ms.  Per step: actions -> joint targets (with
per-env latency) -> batched MuJoCo rollout -> sensors -> balance quantities -> rewards ->
terminations / timeouts -> resets -> observations.  All of it is numpy over the env axis.

Observation groups returned to rsl-rl (fresh tensors every step):
  policy           o_t (45), with training noise
  history          the last 4 frames of o_t (180), oldest first: the estimator's input
  critic           clean o_t (45) + privileged state (see PRIVILEGED_DIM)
  estimator_target true body velocity (3, m/s, base frame) + true CoM-CoP vector (3, m, base frame),
                   + the floor friction (1) with EnvConfig.estimate_friction
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
import torch
from tensordict import TensorDict

from .. import balance
from ..rewards import LOADED_FOOT_N, RewardInputs, roll_potential, scales_for, total_reward
from ..robot import GroundHeight, RobotIndex, SensorLayout, build_model, names, parse_terrain
from ..robot.terrain import MIXED
from . import observations as ob
from .modes import COMMAND_RANGES, STAND_COS, get_mode, heading_yaw, up_alignment, world_to_heading
from .curriculum import TerrainCurriculum
from .randomization import PRIVILEGED_DR_DIM, RANGES, DomainRandomization
from .starts import StartStates
from .measure import balance_state, shin_clearance, shin_points
from .start_bank import StartBankError, draw_bank_states, load_start_bank
from .timing import CONTROL_DT, MAX_QVEL, SUBSTEPS

# privileged: body vel (3), CoM-CoP base (3), feet heights (4), contacts (4), push xy (2), theta,
# handle (2), DR parameters, terrain level and ground softness (2)
PRIVILEGED_DIM = 3 + 3 + 4 + 4 + 2 + 2 + PRIVILEGED_DR_DIM + 2
CRITIC_DIM = ob.OBS_DIM + PRIVILEGED_DIM
# the widest command range a stage may train (vx, vy m/s; yaw rate rad/s): twice the authors' [-1, 1]
COMMAND_LIMITS = np.array([2.0, 2.0, 2.0])
# Where episodes start (quadruped stance, the mode's own stance, fallen).  On two legs half the
# starts are already standing: rearing up is easy, balancing is where the samples go
# (docs/decisions.md, "Reset shares").
RESET_SHARES = {"quad": (0.8, 0.1, 0.1), "hind": (0.4, 0.5, 0.1), "front": (0.4, 0.5, 0.1)}
# a bipedal run stands this long before its first command: the paper suite (eval/paper.py) and
# the still starts
STILL_START_S = 3.0


@dataclass
class EnvConfig:
    mode: str = "hind"
    num_envs: int = 1024
    terrain: str = "plane"
    seed: int = 0
    threads: int = 2
    ablation: str = "none"                 # none | no-r3 | no-r5 (reward groups dropped)
    randomize: bool = True
    randomization: str = "narrow"          # a key of sim/randomization.py RANGES
    noise: bool = True
    pushes: bool = True
    push_interval_s: float = 8.0           # each interval x U(0.75, 1.25) ...
    push_interval_range: tuple | None = None   # ... or, when given, U(lo, hi) seconds
    push_max: float = 1.0                  # m/s velocity kick, random horizontal direction
    episode_s: float = 20.0
    command_interval_s: float = 10.0
    command_range: tuple | None = None     # vx, vy, yaw rate ranges; None: the mode's (COMMAND_RANGES)
    zero_command_below: float = 0.2        # linear commands with norm < 0.2 are zeroed (authors)
    reset_shares: tuple | None = None      # quadruped stance, this mode's stance, fallen pose;
                                           # None: RESET_SHARES of the mode
    biped_tilt: tuple = (1.0, 1.0)         # quad envs' bipedal starts: fraction of the full stance
                                           # tilt, U(lo, hi) (see sim/starts.py tilted_biped)
    fallen_tilt: tuple = (1.0, 1.0)        # fallen starts: fraction of the roll onto the side / back,
                                           # U(lo, hi) (see sim/starts.py fallen)
    start_bank: str | None = None          # .npz of recorded states (start_bank.py): bipedal ones for
                                           # quad envs, quadruped ones for hind and front envs
    start_bank_share: float = 0.5          # the share of those starts drawn from it
    terminate_on_contact: bool = True      # trunk / hip ground contact ends the episode
    terminate_on_limb_contact: bool = True  # thigh / calf contact ends it too (see _done_flags)
    terminate_on_lifted_contact: bool = True  # on two legs, a lifted foot down after standing ends it
    fallen_grace_s: float = 4.0            # fallen starts may touch the ground this long
    righting: float = 0.0                  # weight of the righting shaping (rewards.roll_potential); 0: off
    shin_clearance: float = 0.0            # weight of the shin-clearance penalty (rewards.shin_clearance); 0: off
    swing_height: float = 0.0              # weight of the swing-height penalty (rewards.swing_height); 0: off
    touchdown_speed: float = 0.0           # weight of the touchdown-speed penalty (rewards.touchdown_speed); 0: off
    fall_penalty: float = 0.0              # paid on the step an episode ends in a fall (rewards.termination); 0: off
    friction_demand: float = 0.0           # weight of the friction-demand penalty (rewards.friction_demand); 0: off
    still_start: float = 0.0               # share of episodes told to stand still for STILL_START_S first, as
                                           # the suites and the app rear up before any command
    tracking_sigma: float | None = None    # width of the linear tracking reward; None: the mode's (rewards.TRACKING_SIGMA)
    uneven_tracking: float | None = None   # mixed terrain: the linear tracking weight's factor on uneven tiles; None: 1
    latency_substeps: tuple | None = None  # physics steps, inclusive; None: the randomisation's
    curriculum_init_level: int = 3         # mixed terrain: envs start on levels 0..this
    curriculum_keep_after: float | None = None  # mixed terrain: a fall after this share of the episode keeps the level
    floor_friction: float | None = None    # every env's floor friction, in place of the drawn or nominal one
    estimate_friction: bool = False        # the estimator also learns the floor friction (a 7th target)
    tile_weights: tuple | None = None      # mixed terrain: envs per tile type, in MIXED.types order;
                                           # None: sim/curriculum.py TILE_WEIGHTS
    uneven_cm: tuple | None = None         # mixed terrain: uneven amplitude (cm) at the lowest and the
                                           # top level; None: robot/terrain.py MIXED's

    def validate(self) -> None:
        get_mode(self.mode)
        parse_terrain(self.terrain)
        if not isinstance(self.num_envs, int) or self.num_envs <= 0:
            raise ValueError(f"num_envs must be a positive integer, got {self.num_envs!r}")
        if self.threads <= 0:
            raise ValueError(f"threads must be positive, got {self.threads!r}")
        if self.reset_shares is not None and (abs(sum(self.reset_shares) - 1.0) > 1e-6 or min(self.reset_shares) < 0):
            raise ValueError(f"reset_shares must be non-negative and sum to 1, got {self.reset_shares}")
        for name in ("biped_tilt", "fallen_tilt"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi <= 1.0:
                raise ValueError(f"{name} must satisfy 0 < lo <= hi <= 1, got {getattr(self, name)}")
        if self.randomization not in RANGES:
            raise ValueError(f"unknown randomization {self.randomization!r}; choose from {', '.join(RANGES)}")
        latency = self.latency_substeps or RANGES[self.randomization].latency_substeps
        if not 0 <= latency[0] <= latency[1] <= 2 * SUBSTEPS:
            raise ValueError("latency_substeps must lie within [0, 8] (two control steps)")
        if self.push_interval_range is not None and not 0.5 <= self.push_interval_range[0] <= self.push_interval_range[1]:
            raise ValueError(f"push_interval_range must satisfy 0.5 <= lo <= hi, got {self.push_interval_range}")
        if self.tracking_sigma is not None and not 0.01 <= self.tracking_sigma <= 2.0:
            raise ValueError(f"tracking_sigma must lie in [0.01, 2], got {self.tracking_sigma}")
        if not 0.0 <= self.still_start <= 1.0:
            raise ValueError(f"still_start must lie in [0, 1], got {self.still_start}")
        if not 0.0 <= self.start_bank_share <= 1.0:
            raise ValueError(f"start_bank_share must lie in [0, 1], got {self.start_bank_share}")
        if self.floor_friction is not None and not 0.05 <= self.floor_friction <= 2.0:
            raise ValueError(f"floor_friction must lie in [0.05, 2], got {self.floor_friction}")
        if self.command_range is not None:
            r = np.asarray(self.command_range, float)
            if r.shape != (3, 2) or not (r[:, 0] <= r[:, 1]).all() or (np.abs(r) > COMMAND_LIMITS[:, None]).any():
                raise ValueError(f"command_range must be three (lo, hi) pairs, lo <= hi, for vx, vy and yaw rate, "
                                 f"within +-{COMMAND_LIMITS[0]:g} m/s, +-{COMMAND_LIMITS[1]:g} m/s and "
                                 f"+-{COMMAND_LIMITS[2]:g} rad/s; got {self.command_range}")
        if self.tile_weights is not None:
            w = self.tile_weights
            if (len(w) != len(MIXED.types) or not all(isinstance(x, int) and x >= 0 for x in w)
                    or sum(w) == 0):
                raise ValueError(f"tile_weights must be {len(MIXED.types)} non-negative integers, not all 0, "
                                 f"one per tile type ({', '.join(MIXED.types)}); got {w}")
        if self.uneven_tracking is not None:
            if parse_terrain(self.terrain).kind != "mixed":
                raise ValueError(f"uneven_tracking weights the mixed ground's uneven tiles; terrain is {self.terrain!r}")
            if not 0.0 <= self.uneven_tracking <= 1.0:
                raise ValueError(f"uneven_tracking must lie in [0, 1], got {self.uneven_tracking}")
        if self.uneven_cm is not None:
            if parse_terrain(self.terrain).kind != "mixed":
                raise ValueError(f"uneven_cm sets the mixed ground's uneven tiles; terrain is {self.terrain!r}")
            lo, hi = self.uneven_cm
            if not 0.0 < lo <= hi <= 20.0:
                raise ValueError(f"uneven_cm must satisfy 0 < lo <= hi <= 20, got {self.uneven_cm}")
        scales_for(self.mode, self.ablation, self.righting, self.shin_clearance, self.swing_height, self.fall_penalty,
                   self.friction_demand, self.touchdown_speed)


class TumblerEnv:
    """rsl-rl VecEnv of N Go1s in one mode on one terrain (duck-typed: rsl-rl only calls the
    VecEnv methods and attributes)."""

    num_actions = 12

    def __init__(self, cfg: EnvConfig | None = None, **overrides):
        cfg = cfg or EnvConfig()
        for k, v in overrides.items():
            setattr(cfg, k, v)
        cfg.validate()
        self.config = cfg
        self.cfg = asdict(cfg)
        self.device = "cpu"
        self.mode = get_mode(cfg.mode)
        self.num_envs = n = cfg.num_envs
        self.rng = np.random.default_rng(cfg.seed)
        terrain = replace(parse_terrain(cfg.terrain, seed=cfg.seed), uneven_cm=cfg.uneven_cm)
        self.model = build_model(terrain)
        self.ground = GroundHeight(terrain, self.model)
        self.terrain = terrain
        self.layout = SensorLayout.of(self.model)
        self.shin_fractions, self.shin_radius = shin_points(self.model)
        self.index = RobotIndex.of(self.model)
        from .stepper import BatchedPhysics
        self.physics = BatchedPhysics(self.model, n, SUBSTEPS, cfg.threads)
        self.start_bank = (load_start_bank(cfg.start_bank, self.physics.nstate, ob.HISTORY_DIM - ob.OBS_DIM)
                           if cfg.start_bank else None)
        if self.start_bank is not None:
            takes_over_from = {"hind", "front"} if cfg.mode == "quad" else {"quad"}
            if not set(self.start_bank.modes) <= takes_over_from:
                raise StartBankError(f"start bank {cfg.start_bank}: holds {', '.join(self.start_bank.modes)} states; "
                                     f"a {cfg.mode} env starts from {' or '.join(sorted(takes_over_from))} ones")
        ranges = None
        if cfg.randomize:
            ranges = RANGES[cfg.randomization]
            if cfg.latency_substeps is not None:
                ranges = replace(ranges, latency_substeps=tuple(cfg.latency_substeps))
            if cfg.floor_friction is not None:   # still drawn, so every other parameter keeps its value
                ranges = replace(ranges, friction=(cfg.floor_friction, cfg.floor_friction))
        self.curriculum = (TerrainCurriculum(n, self.rng, cfg.curriculum_init_level,
                                             keep_after=cfg.curriculum_keep_after,
                                             tile_weights=cfg.tile_weights)
                           if terrain.kind == "mixed" else None)
        self._survived = np.zeros(n, bool)    # why the rows being reset ended: read by the curriculum
        self._fell = np.zeros(n, bool)
        self._progress = np.zeros(n)          # the share of its episode a row had run when it ended
        self.dr = DomainRandomization(self.model, self.physics.models, self.rng, ranges, self.index.actuator_ids)
        if cfg.floor_friction is not None and ranges is None:
            self.dr.fix_floor_friction(cfg.floor_friction)
        self.scales = scales_for(cfg.mode, cfg.ablation, cfg.righting, cfg.shin_clearance, cfg.swing_height,
                                 cfg.fall_penalty, cfg.friction_demand, cfg.touchdown_speed)
        if cfg.uneven_tracking is not None:    # an env keeps its tile type for the run, so its weight is fixed
            on_uneven = self.curriculum.kind == self.curriculum.layout.types.index("uneven")
            self.scales["tracking_lin_vel"] = self.scales["tracking_lin_vel"] * np.where(on_uneven, cfg.uneven_tracking, 1.0)
        self.q_default = np.array(names.DEFAULT_POSE)
        self.max_episode_length = int(round(cfg.episode_s / CONTROL_DT))
        self._episode_length = np.zeros(n, dtype=np.int64)
        self.episode_length_buf = torch.from_numpy(self._episode_length)  # shares memory
        self.qadr = self.physics.qpos.start + self.index.qpos_adr
        self.vadr = self.physics.qvel.start + self.index.qvel_adr
        self.base_qpos = self.physics.qpos.start + np.arange(7)
        self.base_qvel = self.physics.qvel.start + np.arange(6)
        self.jnt_range = self.model.jnt_range[[self.model.actuator_trnid[a, 0] for a in self.index.actuator_ids]]
        # per-env buffers
        self.actions = np.zeros((n, 12))
        self.prev_actions = np.zeros((n, 12))
        self.targets = np.tile(self.q_default, (n, 3, 1))       # current, previous, before that
        self.commands = np.zeros((n, 3))
        self.command_timer = np.zeros(n)
        self.push_timer = np.zeros(n)
        self.last_push = np.zeros((n, 2))
        self.air_time = np.zeros((n, 4))
        self.swing_peak = np.zeros((n, 4))          # highest foot centre above the ground since lift-off
        self.feet_xy = np.zeros((n, 4, 2))          # the feet's place one control step back (touchdown speed)
        self.last_contact = np.zeros((n, 4), dtype=bool)
        self.grace_steps = np.zeros(n, dtype=np.int64)
        self.has_stood = np.zeros(n, dtype=bool)     # stood in the mode's stance this episode
        self.roll_potential = np.zeros(n)            # rewards.roll_potential at the last step
        self.obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
        self.clean_obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
        self.history = np.zeros((n, ob.HISTORY_DIM), dtype=np.float32)
        self.start_history = np.zeros((n, ob.HISTORY_DIM - ob.OBS_DIM), dtype=np.float32)  # a banked start's older frames
        self.carry_history = np.zeros(n, dtype=bool)  # rows whose fresh history begins with start_history
        self.privileged = np.zeros((n, PRIVILEGED_DIM), dtype=np.float32)
        self.estimator_target = np.zeros((n, ob.ESTIMATE_DIM + int(cfg.estimate_friction)), dtype=np.float32)
        self.unstable_resets = 0
        self.starts = StartStates(self)
        self.episode_sums: dict = {}
        self.reset_all()

    # ---------------------------------------------------------------- public VecEnv API
    def get_observations(self) -> TensorDict:
        # fresh tensors every call: rsl-rl keeps a reference to the previous observation
        return TensorDict({
            "policy": torch.from_numpy(self.obs.copy()),
            "history": torch.from_numpy(self.history.copy()),
            "critic": torch.from_numpy(np.concatenate([self.clean_obs, self.privileged], axis=1)),
            "estimator_target": torch.from_numpy(self.estimator_target.copy()),
        }, batch_size=[self.num_envs])

    def forget_action(self, rows: np.ndarray | None = None) -> None:
        """A policy taking over mid-episode (a mode switch) reads a previous action of zero, as at
        the start of its training episodes, not the last output of the policy before it; the
        history the estimator reads carries over (docs/decisions.md, "A handover forgets the
        previous action")."""
        rows = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        self.actions[rows] = 0.0
        self.prev_actions[rows] = 0.0
        for frame in (self.obs, self.clean_obs, self.history[:, -ob.OBS_DIM:]):
            frame[rows, ob.ACTION_SLOT] = 0.0

    def step(self, actions):
        a = actions.detach().cpu().numpy() if torch.is_tensor(actions) else np.asarray(actions, float)
        if a.shape != (self.num_envs, 12):
            raise ValueError(f"actions must have shape ({self.num_envs}, 12), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"actions contain NaN or inf in {int((~np.isfinite(a).all(1)).sum())} envs")
        self.prev_actions[:] = self.actions
        self.actions[:] = np.clip(a, -ob.ACTION_CLIP, ob.ACTION_CLIP)
        self.targets[:, 2] = self.targets[:, 1]
        self.targets[:, 1] = self.targets[:, 0]
        self.targets[:, 0] = ob.actions_to_targets(self.actions, self.q_default) + self.dr.joint_offset
        time_before = self.physics.state[:, 0].copy()
        self.physics.step(self._latency_control())
        self._episode_length += 1
        self._advance_timers()

        unstable = self._unstable_rows(time_before)
        q = self._measure(shins="shin_clearance" in self.scales)
        terminated, timed_out = self._done_flags(q)
        terminated |= unstable
        rew, parts = total_reward(self._reward_inputs(q, terminated), self.scales, CONTROL_DT)
        rew[unstable] = 0.0
        self.roll_potential[:] = roll_potential(q["gravity_body"])
        for k, v in parts.items():
            self.episode_sums[k] = self.episode_sums.get(k, 0.0) + v
        dones = terminated | timed_out
        done_rows = np.flatnonzero(dones)
        log = {"/upright": float((q["up_cos"] > STAND_COS).mean()), "/unstable_resets": float(self.unstable_resets)}
        log.update({f"/reward/{k}": v for k, v in parts.items()})
        if len(done_rows):
            self._survived[done_rows] = timed_out[done_rows] & ~terminated[done_rows]
            self._fell[done_rows] = terminated[done_rows]
            self._progress[done_rows] = self._episode_length[done_rows] / self.max_episode_length
            self._reset_rows(done_rows)
            q = self._measure(shins=False)
            self.roll_potential[done_rows] = roll_potential(q["gravity_body"][done_rows])
        self._write_observations(q)
        extras = {"time_outs": torch.from_numpy(timed_out & ~terminated), "log": log}
        return self.get_observations(), torch.from_numpy(rew.astype(np.float32)), torch.from_numpy(dones), extras

    def reset_all(self) -> None:
        rows = np.arange(self.num_envs)
        self._reset_rows(rows)
        q = self._measure(shins=False)
        self.roll_potential[:] = roll_potential(q["gravity_body"])
        self._write_observations(q)

    def push(self, rows, direction_xy, magnitude: float) -> None:
        """Velocity kick: add magnitude * unit(direction) (m/s) to the base xy velocity of rows."""
        rows = np.atleast_1d(np.asarray(rows))
        d = np.asarray(direction_xy, float).reshape(-1, 2)
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        kick = magnitude * d
        self.physics.state[rows[:, None], self.base_qvel[:2]] += kick
        self.last_push[rows] = kick

    def set_commands(self, rows, commands) -> None:
        """Fix commands (vx, vy, yaw rate) for rows; they stay until the next resample."""
        self.commands[np.atleast_1d(rows)] = commands

    def measure(self) -> dict:
        """The current batch of measured quantities (base pose, CoM/CoP, contacts, ...): what the
        evaluator and tests read."""
        return self._measure()

    def close(self) -> None:
        self.physics.close()

    # ---------------------------------------------------------------- internals
    def _latency_control(self) -> np.ndarray:
        """(N, 4, 12) targets per physics substep: substep j of an env with latency L applies the
        target decided floor((j - L) / 4) control steps ago."""
        j = np.arange(SUBSTEPS)
        age = -np.floor_divide(j[None, :] - self.dr.latency[:, None], SUBSTEPS)   # 0, 1 or 2
        return np.take_along_axis(self.targets, age[:, :, None], axis=1)

    def _advance_timers(self) -> None:
        cfg = self.config
        self.command_timer -= CONTROL_DT
        rows = np.flatnonzero(self.command_timer <= 0)
        if len(rows):
            self._resample_commands(rows)
        if cfg.pushes:
            self.push_timer -= CONTROL_DT
            rows = np.flatnonzero(self.push_timer <= 0)
            if len(rows):
                ang = self.rng.uniform(-np.pi, np.pi, len(rows))
                mag = self.rng.uniform(0.0, cfg.push_max, len(rows))
                kick = np.stack([np.cos(ang), np.sin(ang)], 1) * mag[:, None]
                self.physics.state[rows[:, None], self.base_qvel[:2]] += kick
                self.last_push[rows] = kick
                self.push_timer[rows] = self._push_intervals(len(rows), first=False)
        self.last_push *= 0.9   # the critic sees a fading memory of the last kick

    @property
    def command_range(self) -> tuple:
        return self.config.command_range or COMMAND_RANGES[self.mode.name]

    def _resample_commands(self, rows: np.ndarray) -> None:
        r = self.command_range
        c = np.stack([self.rng.uniform(lo, hi, len(rows)) for lo, hi in r], axis=1)
        small = np.linalg.norm(c[:, :2], axis=1) < self.config.zero_command_below
        c[small, :2] = 0.0
        self.commands[rows] = c
        self.command_timer[rows] = self.config.command_interval_s

    def _unstable_rows(self, time_before: np.ndarray) -> np.ndarray:
        """Envs whose physics diverged: non-finite or huge velocities, or reset by MuJoCo itself
        (its instability check restarts the data at time 0, so the clock went backwards)."""
        st = self.physics.state
        bad = ~np.isfinite(st).all(axis=1) | (np.abs(st[:, self.physics.qvel]) > MAX_QVEL).any(axis=1)
        bad |= st[:, 0] < time_before + CONTROL_DT * 0.5
        if bad.any():
            self.unstable_resets += int(bad.sum())
            # keep garbage out of every array computed from this state: park a valid state first
            st[bad] = self.starts.stance(np.flatnonzero(bad), "quad")
            self.physics.refresh_sensors(np.flatnonzero(bad))
        return bad

    def _measure(self, shins: bool = True) -> dict:
        """Everything the rewards, observations and terminations need, from state + sensors; the
        shins' clearance only where asked (a training step computes it when a reward reads it)."""
        st, sd, L = self.physics.state, self.physics.sensordata, self.layout
        rot = ob.quat_to_rot(sd[:, L["base_quat"]])
        base_pos = sd[:, L["base_pos"]]
        feet_pos = sd[:, L["feet_pos"]].reshape(-1, 4, 3)
        feet_force = sd[:, L["feet_force"]]
        com = sd[:, L["com"]]
        bal = balance_state(rot, com, feet_pos, feet_force, self.ground(com[:, 0], com[:, 1]))
        v_local = sd[:, L["base_linvel_local"]]
        v_world = balance.base_to_world(v_local, rot)
        w_local = sd[:, L["gyro"]]
        w_world = balance.base_to_world(w_local, rot)
        yaw = heading_yaw(rot, self.mode)
        contacts = sd[:, L["ground_contacts"]] > 0
        return dict(
            rot=rot, base_pos=base_pos, feet_pos=feet_pos, feet_force=feet_force, com=com, **bal,
            v_local=v_local, v_world=v_world,
            v_heading=world_to_heading(v_world, yaw), w_local=w_local, w_world=w_world,
            up_cos=up_alignment(rot, self.mode), gravity_body=ob.projected_gravity(rot),
            up_world=rot @ np.asarray(self.mode.up_axis),
            base_height=base_pos[:, 2] - self.ground(base_pos[:, 0], base_pos[:, 1]),
            feet_height=feet_pos[:, :, 2] - self.ground(feet_pos[:, :, 0], feet_pos[:, :, 1]),
            shin_clearance=shin_clearance(sd[:, L["knees_pos"]].reshape(-1, 4, 3), feet_pos, self.ground,
                                          self.shin_fractions, self.shin_radius) if shins else None,
            trunk_contact=contacts[:, 0] | contacts[:, 1:5].any(axis=1),
            limb_contacts=contacts[:, 5:13].sum(axis=1), body_contacts=contacts,
            q=st[:, self.qadr], qd=st[:, self.vadr],
        )

    def _done_flags(self, q: dict):
        """Trunk or hip on the ground ends an episode (authors); so does thigh or calf contact
        (departure; the authors only penalise it, and the paper's evaluation counts it as a
        failure), from the start of a run: with the penalty alone our hind policy learned to kneel
        on its rear shins (docs/decisions.md, "Limb contact ends the episode")."""
        self.grace_steps -= 1
        armed = self.grace_steps <= 0
        touching = np.zeros(self.num_envs, bool)
        if self.config.terminate_on_contact:
            touching |= q["trunk_contact"]
        if self.config.terminate_on_limb_contact:
            touching |= q["limb_contacts"] > 0
        if self.config.terminate_on_lifted_contact and self.mode.lifted.any():
            # Departure: the authors only penalise lifted-foot forces, which left our hind policy
            # putting its front feet down too often; once it has stood, a touch ends the episode
            # (docs/decisions.md, "Lifted-foot touch ends the episode").
            lifted_down = (q["feet_contact"] & self.mode.lifted).any(axis=1)
            self.has_stood |= (q["up_cos"] > STAND_COS) & ~lifted_down
            touching |= self.has_stood & lifted_down
        terminated = touching & armed
        timed_out = self._episode_length >= self.max_episode_length
        return terminated, timed_out

    def _reward_inputs(self, q: dict, fell: np.ndarray) -> RewardInputs:
        contact = q["feet_contact"]
        first = contact & ~self.last_contact
        air = self.air_time.copy()
        self.air_time += CONTROL_DT
        self.air_time[contact] = 0.0
        peak = None
        if "swing_height" in self.scales:   # tracked only where a reward reads it, as the shins are
            peak = self.swing_peak.copy()
            np.maximum(self.swing_peak, q["feet_height"], out=self.swing_peak)
            self.swing_peak[contact] = 0.0
        self.last_contact = contact
        speed = None
        if "touchdown_speed" in self.scales:
            xy = q["feet_pos"][:, :, :2]
            speed = np.linalg.norm(xy - self.feet_xy, axis=2) / CONTROL_DT
            self.feet_xy[:] = xy
        ratio = None
        if "friction_demand" in self.scales:   # read from the sensors only where a reward reads it
            cone = self.physics.sensordata[:, self.layout["feet_cone"]].reshape(-1, 4, 3)
            # in the mode's stance only: rearing up or getting up has to push
            loaded = (cone[:, :, 0] > LOADED_FOOT_N) & (q["up_cos"] > STAND_COS)[:, None]
            tangential = np.hypot(cone[:, :, 1], cone[:, :, 2])
            ratio = np.where(loaded, tangential / np.maximum(cone[:, :, 0], LOADED_FOOT_N), 0.0)
        return RewardInputs(
            mode=self.mode.name, command=self.commands, vel_heading=q["v_heading"], yaw_rate=q["w_world"][:, 2],
            vel_up=(q["v_world"] * q["up_world"]).sum(axis=1), ang_vel_tilt=q["w_world"][:, :2],
            action=self.actions, prev_action=self.prev_actions, q_dev=q["q"] - self.q_default,
            up_cos=q["up_cos"], base_height=q["base_height"], target_height=self.mode.target_height,
            feet_force=q["feet_force"], feet_contact=contact, first_contact=first, air_time=air,
            swing_peak=peak, touchdown_speed=speed, lifted=self.mode.lifted, collisions=q["limb_contacts"],
            shin_clearance=q["shin_clearance"],
            friction_ratio=ratio,
            theta=q["theta"], pendulum_length=q["length"], handle=q["handle"], gravity_body=q["gravity_body"],
            prev_roll_potential=self.roll_potential, fell=fell, tracking_sigma=self.config.tracking_sigma)

    def _write_observations(self, q: dict) -> None:
        gravity_b = q["gravity_body"]
        ob.build_observation(q["w_local"], gravity_b, self.commands, q["q"], q["qd"], self.actions,
                             self.q_default, out=self.clean_obs)
        self.obs[:] = self.clean_obs
        if self.config.noise:
            n, u = self.num_envs, self.rng.uniform
            self.obs[:, 0:3] += u(-1, 1, (n, 3)) * ob.NOISE["ang_vel"] * ob.ANG_VEL_SCALE
            self.obs[:, 3:6] += u(-1, 1, (n, 3)) * ob.NOISE["gravity"]
            self.obs[:, 9:21] += u(-1, 1, (n, 12)) * ob.NOISE["dof_pos"]
            self.obs[:, 21:33] += u(-1, 1, (n, 12)) * ob.NOISE["dof_vel"] * ob.DOF_VEL_SCALE
        fresh = self._episode_length == 0
        ob.push_history(self.history, self.obs)
        if fresh.any():
            ob.fill_history(self.history, self.obs, fresh)
            carried = fresh & self.carry_history
            if carried.any():       # the recorded policy's frames, under this episode's command as at a switch
                older = self.start_history[carried].reshape(-1, ob.HISTORY_LEN - 1, ob.OBS_DIM)
                older[:, :, ob.COMMAND_SLOT] = self.obs[carried, None, ob.COMMAND_SLOT]
                self.history[carried, :-ob.OBS_DIM] = older.reshape(len(older), -1)
        self.estimator_target[:, :3] = q["v_local"]
        self.estimator_target[:, 3:6] = q["c_base"]
        if self.config.estimate_friction:
            self.estimator_target[:, ob.FRICTION_INDEX] = self.dr.friction
        p = self.privileged
        p[:, 0:3] = q["v_local"] * 2.0
        p[:, 3:6] = q["c_base"] * 4.0
        p[:, 6:10] = np.clip(q["feet_height"], -0.1, 0.5) * 5.0
        p[:, 10:14] = q["feet_contact"]
        p[:, 14:16] = self.last_push
        p[:, 16] = q["theta"]
        p[:, 17] = q["handle"] * 4.0
        p[:, 18:18 + PRIVILEGED_DR_DIM] = self.dr.privileged()
        if self.curriculum is not None:
            p[:, 18 + PRIVILEGED_DR_DIM:] = self.curriculum.privileged()

    # ---------------------------------------------------------------- resets
    def _reset_rows(self, rows: np.ndarray) -> None:
        cfg = self.config
        if self.curriculum is not None:
            self.curriculum.update(rows, self._survived[rows], self._fell[rows], self._progress[rows])
            self._survived[rows] = self._fell[rows] = False
            self.curriculum.apply(self.physics.models, rows)
        self.dr.resample(rows)
        kind = self.rng.choice(3, size=len(rows), p=cfg.reset_shares or RESET_SHARES[self.mode.name])
        states = np.empty((len(rows), self.physics.nstate))
        quad, own, fallen = rows[kind == 0], rows[kind == 1], rows[kind == 2]
        states[kind == 0] = self.starts.stance(quad, "quad")
        tilted = self.mode.name == "quad" and cfg.biped_tilt != (1.0, 1.0)
        if tilted:
            own_states = self.starts.tilted_biped(own)
        else:
            own_mode = self.mode.name if self.mode.name != "quad" else None
            own_states = self.starts.stance(own, own_mode)
        # a bank replaces a share of the starts of the mode it was recorded in: the bipedal ones
        # of a quad env, the quadruped ones of a hind or front env
        pool = own if self.mode.name == "quad" else quad
        banked, pick = np.zeros(len(pool), bool), None
        if self.start_bank is not None:     # drawn only with a bank: runs without keep their random stream
            banked = self.rng.random(len(pool)) < cfg.start_bank_share
        banked_rows = pool[banked]
        # the starts drawn here, not from the bank, are the ones to set on their feet
        quad_free, own_free = (quad, pool[~banked]) if self.mode.name == "quad" else (pool[~banked], own)
        states[kind == 1] = own_states
        if len(banked_rows):
            xy, _ = self.starts.spawn_xy_yaw(banked_rows)
            states[np.isin(rows, banked_rows)], pick = draw_bank_states(
                self.start_bank, len(banked_rows), self.rng, xy, self.ground, self.base_qpos)
        states[kind == 2] = self.starts.fallen(fallen)
        self.physics.state[rows] = states
        self.physics.refresh_sensors(rows)
        if tilted and len(own_free):
            self.starts.lower_onto_feet(own_free)
        self.starts.lift_over_bumps(np.concatenate([quad_free, own_free]) if not tilted else quad_free)
        self.grace_steps[rows] = 0
        self.has_stood[rows] = False
        self.grace_steps[fallen] = int(cfg.fallen_grace_s / CONTROL_DT)
        self._episode_length[rows] = 0
        self.actions[rows] = 0.0
        self.prev_actions[rows] = 0.0
        self.targets[rows] = self.q_default
        self.carry_history[rows] = False
        if pick is not None:
            if self.start_bank.targets is not None:  # the recorded policy's targets act through the latency, as at a switch
                self.targets[banked_rows] = self.start_bank.targets[pick] + self.dr.joint_offset[banked_rows, None, :]
            if self.start_bank.history is not None:  # and the estimator reads its last frames
                self.start_history[banked_rows] = self.start_bank.history[pick]
                self.carry_history[banked_rows] = True
        self.air_time[rows] = 0.0
        self.swing_peak[rows] = 0.0
        if "touchdown_speed" in self.scales:   # a reset moves the feet: the next speed starts from their new place
            self.feet_xy[rows] = self.physics.sensordata[rows, self.layout["feet_pos"]].reshape(-1, 4, 3)[:, :, :2]
        self.last_contact[rows] = False
        self.last_push[rows] = 0.0
        self._resample_commands(rows)
        if cfg.still_start > 0:     # drawn only when asked: runs without keep their random stream
            still = rows[self.rng.random(len(rows)) < cfg.still_start]
            self.commands[still] = 0.0
            self.command_timer[still] = STILL_START_S
        self.push_timer[rows] = self._push_intervals(len(rows), first=True)

    def _push_intervals(self, k: int, first: bool) -> np.ndarray:
        """Seconds to the next kick; an episode's first one may come sooner, so kicks are not
        in step with resets."""
        if self.config.push_interval_range is not None:
            lo, hi = self.config.push_interval_range
            return self.rng.uniform(lo / 3 if first else lo, hi, k)
        return self.config.push_interval_s * self.rng.uniform(0.25 if first else 0.75, 1.25, k)
