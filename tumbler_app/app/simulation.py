"""The live simulation behind the app: one Go1 in MuJoCo at the training rate (5 ms physics steps,
4 per 20 ms control step), driven by the project's shared Controller.

Single-threaded on purpose: only the loop thread calls into this class (the UI posts requests
through the Inbox), so MjData never sees two writers.  Every control step returns a StepReport
that the scene, the readouts and the Rerun logger all read, so they always agree."""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .. import balance, control
from ..robot import GroundHeight, RobotIndex, build_model, names, parse_terrain
from ..sim.timing import CONTROL_DT, MAX_QVEL
from ..sim.getup import GetUpHandover
from ..sim.modes import COMMAND_RANGES, VIA_QUAD_S, get_mode, heading_yaw
from ..sim.spawn import lift_over_bumps, place_on_ground
from ..sim.observations import COMMAND_SCALE, COMMAND_SLOT, OBS_DIM
from .policy_guard import GuardedController
from .scene import BalanceMarkers

PUSH_MAX = 3.0                 # m/s: the strongest velocity kick the UI offers
# A click push is a force at the clicked point for this many control steps (0.1 s), sized so the
# impulse gives the whole robot the push slider's velocity change.
CLICK_PUSH_STEPS = 5
QUAD_RESET_HEIGHT = 0.34       # base height of the authors' quadruped reset (m)
# A bipedal robot lying fallen hands over to the quad policy to get up (sim/getup.py); one still
# lying after the recovery suite's 10 s window is put back on its feet rather than left there.
AUTO_RESET_S = 10.0
BIPEDAL = ("hind", "front")


def _on_four_feet(truth) -> bool:
    """All four feet on the ground and the trunk off it: down from two legs, not fallen over."""
    return bool(np.all(truth.feet_contact) and not truth.trunk_contact)


def command_range(mode: str) -> np.ndarray:
    """(3, 2) low / high of vx, vy (m/s) and yaw rate (rad/s) the mode's policy was trained on."""
    return np.array(COMMAND_RANGES[mode], dtype=float)


def clamp_command(command, mode: str) -> np.ndarray:
    """Commands from the UI, clamped to the active policy's trained ranges; NaN becomes 0."""
    c = np.nan_to_num(np.asarray(command, dtype=float).reshape(3), nan=0.0)
    r = command_range(mode)
    return np.clip(c, r[:, 0], r[:, 1])


@dataclass
class Event:
    """Something a person should see happen: push, mode, fall, recovery, reset, unstable, terrain."""
    kind: str
    text: str
    step: int
    sim_time: float
    data: dict = field(default_factory=dict)


@dataclass
class ForcePush:
    """A click push in progress: a world-frame force at a point fixed on one body."""
    body: int
    local_point: np.ndarray      # body frame
    force: np.ndarray            # world frame (N)
    steps_left: int


@dataclass
class StepReport:
    """One control step: what the controller got and did, what it estimated, what was true."""
    step: int
    sim_time: float                 # simulated seconds since the server started (monotonic)
    mode: str
    command: np.ndarray             # (3) vx, vy (m/s), yaw rate (rad/s), heading frame
    controller_command: np.ndarray  # (3) the command as read back from the policy's observation
    action: np.ndarray              # (12)
    joint_pos: np.ndarray           # (12) rad
    body_pos: np.ndarray            # (nbody - 1, 3) world position of every robot body
    body_quat: np.ndarray           # (nbody - 1, 4) world orientation, wxyz
    feet_pos: np.ndarray            # (4, 3) world, where each foot's ground force acts
    feet_force: np.ndarray          # (4,) ground normal force per foot (N)
    velocity_estimate: np.ndarray   # (3) base frame, m/s
    velocity_true: np.ndarray       # (3) base frame, m/s
    com_cop_estimate: np.ndarray    # (3) base frame, m
    com_cop_true: np.ndarray        # (3) base frame, m
    theta_estimate: float           # rad, from the estimated CoM-CoP vector
    theta_true: float
    handle_estimate: float          # m
    handle_true: float
    upright: bool
    fallen: bool
    on_four_feet: bool              # all feet loaded and the trunk clear of the ground
    markers: BalanceMarkers
    events: list


class LiveSimulation:
    def __init__(self, policies: dict, mode: str, terrain: str, origin=(0.0, 0.0)):
        if mode not in policies:
            raise ValueError(f"no policy for mode {mode!r}")
        self.policies = policies
        self.origin = np.asarray(origin, dtype=float).reshape(2)   # where a reset puts the robot (m)
        self.mode = mode
        self.step_count = 0
        self.sim_time = 0.0
        self.model_version = 0          # bumps when the terrain (hence the MjModel) changes
        self._events: list[Event] = []
        self._via_quad = None            # (target mode, sim time to switch) of a hind <-> front switch
        self._getup = None               # GetUpHandover of the bipedal mode in use, or being got up for
        self._getting_up_for = None      # the bipedal mode the quad policy is getting the robot up for
        self._force_push = None          # ForcePush acting on the robot (a click push), or None
        self._build(terrain)
        self.reset("start")

    # --- requests (run on the loop thread, between steps) ---------------------------------
    def reset(self, reason: str = "reset") -> None:
        """Put the robot back at its origin in the authors' quadruped reset; a bipedal policy
        rears up from there."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._force_push = None
        x, y = self.origin[:1], self.origin[1:]
        position, quat = place_on_ground(self.ground, x, y, QUAD_RESET_HEIGHT,
                                         np.array([[1.0, 0.0, 0.0, 0.0]]))
        d.qpos[0:3], d.qpos[3:7] = position[0], quat[0]
        d.qpos[self.index.qpos_adr] = names.DEFAULT_POSE
        d.ctrl[self.index.actuator_ids] = names.DEFAULT_POSE
        mujoco.mj_forward(m, d)
        feet = np.array([d.site(f).xpos for f in names.FEET])[None]
        lift = lift_over_bumps(self.ground, position[:, :2], feet)[0]
        if abs(lift) > 1e-9:
            d.qpos[2] += lift
            mujoco.mj_forward(m, d)
        self.controller.reset()
        self._warnings_seen = self._bad_state_warnings()
        self._fallen = None      # unknown until the first step measures it
        self._fell = False
        self._lying_since = None
        target, self._getting_up_for = self._getting_up_for, None
        if target is not None:           # back on four feet: the mode's own policy again
            self._switch(target)
        self._getup = None
        self._emit("reset", f"reset ({reason})", reason=reason)
        if self._via_quad is not None:   # back in the quadruped stance: the target can rear up now
            self._switch(self._via_quad[0])

    @property
    def pending_mode(self) -> str | None:
        """The bipedal mode a hind <-> front switch is heading for while quad brings the robot down,
        or the one the quad policy is getting the robot up for."""
        if self._getting_up_for is not None:
            return self._getting_up_for
        return self._via_quad[0] if self._via_quad is not None else None

    def set_mode(self, mode: str) -> None:
        """Swap the policy live: the robot keeps its state and transitions.  Hind <-> front goes
        down onto four legs with the quad policy first (VIA_QUAD_S), then rears up the other way."""
        if mode not in self.policies:
            raise ValueError(f"mode {mode!r} has no checkpoint")
        self._via_quad = None            # a new request replaces one still on its way
        if self._getting_up_for is not None:
            self._getting_up_for = None
            if mode == "quad":           # already driving: the user keeps it
                self._emit("mode", "mode quad (getting up cancelled)", previous="quad", mode="quad",
                           on_the_way_to=None)
                return
        if mode == self.mode:
            return
        if {self.mode, mode} == set(BIPEDAL) and "quad" in self.policies:
            self._switch("quad", on_the_way_to=mode)
            self._via_quad = (mode, self.sim_time + VIA_QUAD_S)
            return
        self._switch(mode)

    def _switch(self, mode: str, on_the_way_to: str | None = None, why: str = "on the way to") -> None:
        self._via_quad = None
        self._getup = None
        previous, self.mode = self.mode, mode
        self.controller.set_policy(self.policies[mode])
        # "upright" means another body axis in the new mode: a transition is not a fall
        self._fallen, self._fell = None, False
        via = f" ({why} {on_the_way_to})" if on_the_way_to else ""
        self._emit("mode", f"mode {previous} -> {mode}{via}", previous=previous, mode=mode,
                   on_the_way_to=on_the_way_to)

    def replace_policy(self, mode: str, policy, name: str) -> None:
        """Another checkpoint for `mode` (the picker); in use at once if `mode` is driving, with the
        robot's state and the controller's history carried over as for a mode switch."""
        self.policies[mode] = policy
        if self.mode == mode:
            self.controller.set_policy(policy)
        self._emit("checkpoint", f"{mode} policy now {name}", mode=mode, file=name)

    def set_terrain(self, terrain: str) -> None:
        if terrain == self.terrain:
            return
        self._build(terrain)
        self.reset(f"terrain {terrain}")
        self._emit("terrain", f"terrain {terrain}", terrain=terrain)

    def push(self, direction_heading_xy, magnitude: float) -> None:
        """Velocity kick (m/s) along a direction given in the robot's heading frame (x forward,
        y left), so "push forward" means the same in every mode."""
        direction = np.asarray(direction_heading_xy, dtype=float).reshape(2)
        norm = np.linalg.norm(direction)
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError("push direction must be a non-zero finite vector")
        magnitude = float(np.clip(np.nan_to_num(magnitude), 0.0, PUSH_MAX))
        yaw = self.heading_yaw()
        c, s = np.cos(yaw), np.sin(yaw)
        world = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]]) / norm
        before = self.data.qvel[:2].copy()     # the free joint's linear velocity comes first
        control.push(self.data, world, magnitude)
        after = self.data.qvel[:2].copy()
        self._emit("push", f"push {magnitude:.1f} m/s towards ({world[0]:+.2f}, {world[1]:+.2f})",
                   direction_world=world.tolist(), magnitude=magnitude,
                   velocity_before=before.tolist(), velocity_after=after.tolist(),
                   at=self.data.xpos[self.trunk_id].tolist())

    def ray_hit(self, origin, direction) -> tuple[int, np.ndarray] | None:
        """(body id, world point) where a ray in simulation coordinates first meets the robot, or
        None when it misses the robot or the ground is in the way.  Only robot geoms count."""
        m, d = self.model, self.data
        pnt = np.asarray(origin, dtype=np.float64).reshape(3)
        vec = np.asarray(direction, dtype=np.float64).reshape(3)
        norm = np.linalg.norm(vec)
        if not (np.isfinite(pnt).all() and np.isfinite(norm)) or norm < 1e-9:
            return None
        vec = vec / norm
        geom = np.zeros(1, np.int32)
        # flg_static=0 and bodyexclude=0 (the world body): the ground is never a hit
        dist = mujoco.mj_ray(m, d, pnt, vec, None, 0, 0, geom)
        if dist < 0 or geom[0] < 0 or m.geom_bodyid[geom[0]] == 0:
            return None
        ground_geom = np.zeros(1, np.int32)
        ground = mujoco.mj_ray(m, d, pnt, vec, None, 1, -1, ground_geom)
        if ground >= 0 and ground_geom[0] >= 0 and m.geom_bodyid[ground_geom[0]] == 0 and ground < dist - 1e-9:
            return None                  # the robot is behind the ground (a hill) from here
        return int(m.geom_bodyid[geom[0]]), pnt + dist * vec

    def push_at(self, body: int, point_world, direction_xy, magnitude: float) -> None:
        """Push the robot at a point on one body: a horizontal force for CLICK_PUSH_STEPS control
        steps whose impulse equals robot mass x magnitude (m/s), so the robot as a whole picks up
        about that velocity change; off the centre of mass it also turns the robot."""
        direction = np.asarray(direction_xy, dtype=float).reshape(-1)[:2]
        norm = np.linalg.norm(direction)
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError("push direction must be a non-zero finite vector")
        m, d = self.model, self.data
        if not 0 < int(body) < m.nbody:
            raise ValueError(f"body {body} is not a robot body")
        world = direction / norm
        magnitude = float(np.clip(np.nan_to_num(magnitude), 0.0, PUSH_MAX))
        duration = CLICK_PUSH_STEPS * CONTROL_DT
        force = np.array([world[0], world[1], 0.0]) * self.robot_mass * magnitude / duration
        point = np.asarray(point_world, dtype=float).reshape(3)
        rot = d.xmat[body].reshape(3, 3)
        local = rot.T @ (point - d.xpos[body])   # the point rides with the body while the force acts
        self._force_push = ForcePush(int(body), local, force, CLICK_PUSH_STEPS)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(body)) or f"body{body}"
        before = d.qvel[:2].copy()
        self._emit("push", f"push {magnitude:.1f} m/s at the {name} towards ({world[0]:+.2f}, {world[1]:+.2f})",
                   direction_world=world.tolist(), magnitude=magnitude, at=point.tolist(), body=name,
                   force_n=float(np.linalg.norm(force)), duration_s=duration, via="click",
                   velocity_before=before.tolist(), kick=(magnitude * world).tolist())

    @property
    def robot_mass(self) -> float:
        return float(self.model.body_mass[1:].sum())

    def _apply_force_push(self) -> None:
        """qfrc_applied for this control step: the active click push's force at its point (mj_applyFT,
        recomputed each step as the body moves), zero once the push is over."""
        push, d = self._force_push, self.data
        d.qfrc_applied[:] = 0.0
        if push is None:
            return
        point = d.xpos[push.body] + d.xmat[push.body].reshape(3, 3) @ push.local_point
        mujoco.mj_applyFT(self.model, d, push.force, np.zeros(3), point, push.body, d.qfrc_applied)
        push.steps_left -= 1
        if push.steps_left <= 0:
            self._force_push = None

    # --- one control step -----------------------------------------------------------------
    def step(self, command) -> StepReport:
        command = clamp_command(command, self.mode)
        m, d = self.model, self.data
        # Truth is measured on the state the controller observes, so estimate and truth line up.
        truth = control.measure_truth(m, d, self.mode, self.ground)
        out = self.controller.step(d, command)
        rot = self.base_rotation()
        joint_pos = d.qpos[self.index.qpos_adr].copy()
        poses = d.xpos[1:].copy(), d.xquat[1:].copy()      # the pose the controller observed
        if self._force_push is not None or d.qfrc_applied.any():
            self._apply_force_push()
        mujoco.mj_step(m, d, self.controller.substeps)
        self.step_count += 1
        self.sim_time += CONTROL_DT
        self._track_falls(truth)
        if self._via_quad is not None and self.sim_time >= self._via_quad[1]:
            self._switch(self._via_quad[0])
        fault = self.controller.take_fault()
        if fault is not None:   # the policy raised or returned NaN: this step held the default pose
            self._emit("policy", f"{self.mode} policy failed ({fault}): robot reset", error=fault)
            self.reset("policy failed")
        if self._unstable():
            self._emit("unstable", "simulation went unstable (NaN or huge velocity): robot reset")
            self.reset("unstable")
        return self._report(command, out, truth, rot, joint_pos, poses)

    # --- internals ------------------------------------------------------------------------
    def _build(self, terrain: str) -> None:
        spec = parse_terrain(terrain)
        self.terrain = terrain
        self.model = build_model(spec)
        self.data = mujoco.MjData(self.model)
        self.ground = GroundHeight(spec, self.model)
        self.index = RobotIndex.of(self.model)
        self.trunk_id = self.index.body_ids[names.TRUNK]
        self.controller = GuardedController(self.model, self.policies[self.mode])
        self.model_version += 1

    def base_rotation(self) -> np.ndarray:
        return self.data.xmat[self.trunk_id].reshape(3, 3).copy()

    def heading_yaw(self) -> float:
        """Yaw of the mode's heading frame.  While a bipedal mode's robot is still on four legs
        its forward axis points at the ground; then the nose gives the heading, which is where
        the forward axis will point once the robot has reared up."""
        rot = self.base_rotation()[None]
        candidates = (get_mode(self.mode), get_mode("quad"))
        forward = [np.linalg.norm((rot[0] @ np.asarray(m.forward_axis))[:2]) for m in candidates]
        return float(heading_yaw(rot, candidates[int(np.argmax(forward))])[0])

    def _bad_state_warnings(self) -> int:
        w = self.data.warning
        return sum(int(w[k].number) for k in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                               mujoco.mjtWarning.mjWARN_BADQACC))

    def _unstable(self) -> bool:
        d = self.data
        if self._bad_state_warnings() > self._warnings_seen:
            return True   # MuJoCo has already reset the state itself; put the robot back properly
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True
        return bool(np.abs(d.qvel).max() > MAX_QVEL)

    def _track_falls(self, truth) -> None:
        """A fall is the step the robot goes from standing to fallen; a recovery is the step it
        is upright again after a fall (a bipedal start on four legs is neither).  A bipedal robot
        that comes down on all four feet has "fallen" out of its mode, and the event says so."""
        fallen = bool(truth.fallen)
        if self._fallen is False and fallen:
            self._fell = True
            on_four_feet = _on_four_feet(truth)
            self._emit("fall", "dropped onto four legs" if on_four_feet else "fell")
        elif self._fell and truth.upright:
            self._fell = False
            self._emit("recovery", "upright again")
        self._fallen = fallen
        # lying = out of the mode's stance and not on four feet (a bipedal robot down on four feet
        # can rear up), for AUTO_RESET_S without a break; this also catches a fall that a mode
        # switch started, which is no "fall" event (set_mode)
        lying = fallen and not _on_four_feet(truth)
        self._hand_over_to_get_up(truth, lying)
        if not lying:
            self._lying_since = None
        elif self._lying_since is None:
            self._lying_since = self.sim_time
        elif self.sim_time - self._lying_since >= AUTO_RESET_S:
            self.reset(f"lay fallen for {AUTO_RESET_S:g} s")

    def _hand_over_to_get_up(self, truth, lying: bool) -> None:
        """A bipedal robot lying fallen: the quad policy gets it onto four feet, then the mode's
        own policy rears up again (sim/getup.py, the rule the recovery suite measures)."""
        target = self._getting_up_for or self.mode
        if target not in BIPEDAL or "quad" not in self.policies or self._via_quad is not None:
            return
        if self._getup is None:
            self._getup = GetUpHandover(1, target, CONTROL_DT)
        helping = self._getting_up_for is not None
        on_four = helping and bool(truth.upright) and not bool(truth.trunk_contact)
        take, give = self._getup.update(np.array([lying and not helping]), np.array([on_four]))
        if take[0]:
            getup = self._getup
            self._switch("quad", on_the_way_to=target, why="getting up for")
            self._getup, self._getting_up_for = getup, target
        elif give[0]:
            self._getting_up_for = None
            self._switch(target)

    def _emit(self, kind: str, text: str, **data) -> None:
        self._events.append(Event(kind, text, self.step_count, self.sim_time, data))

    def take_events(self) -> list[Event]:
        events, self._events = self._events, []
        return events

    def _report(self, command, out, truth, rot, joint_pos, poses) -> StepReport:
        v_est = np.asarray(out.estimate_velocity, dtype=float)
        c_est = np.asarray(out.estimate_com_cop, dtype=float)
        c_est_world = rot @ c_est
        # o_t, or a history whose newest frame comes last: the command sits in its slot, scaled
        newest = np.asarray(out.obs, dtype=float).reshape(-1)[-OBS_DIM:]
        markers = BalanceMarkers(
            has_cop=bool(np.any(truth.feet_contact)), com=np.asarray(truth.com, float), cop=np.asarray(truth.cop, float),
            com_cop_true=np.asarray(truth.com_cop_world, float), com_cop_estimate=c_est_world,
            velocity_true=rot @ np.asarray(truth.body_velocity, float), velocity_estimate=rot @ v_est,
            feet_pos=np.asarray(truth.feet_pos, float).copy(),
            feet_force=np.asarray(truth.feet_force, float).copy())
        return StepReport(
            step=self.step_count, sim_time=self.sim_time, mode=self.mode, command=command,
            controller_command=newest[COMMAND_SLOT] / COMMAND_SCALE, action=np.asarray(out.action, float).copy(),
            joint_pos=joint_pos, body_pos=poses[0], body_quat=poses[1], feet_pos=np.asarray(truth.feet_pos, float),
            feet_force=np.asarray(truth.feet_force, float), velocity_estimate=v_est, velocity_true=np.asarray(truth.body_velocity, float),
            com_cop_estimate=c_est, com_cop_true=np.asarray(truth.com_cop_base, float),
            theta_estimate=float(balance.vhip_angle(c_est_world)), theta_true=float(truth.theta),
            handle_estimate=float(balance.cart_table_handle(c_est_world)), handle_true=float(truth.handle),
            upright=bool(truth.upright), fallen=bool(truth.fallen),
            on_four_feet=_on_four_feet(truth), markers=markers, events=self.take_events())
