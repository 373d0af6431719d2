"""The deployment-side controller: MjData + a TumblerNet checkpoint -> joint targets.

It works on any MuJoCo model whose joints follow Unitree naming (FL_hip_joint ... RR_calf_joint)
on a free-floating base, and reads only what a real Go1 has: base orientation and angular
velocity (the IMU), joint angles and velocities (the encoders).  The observation code is the
training environment's own (sim/observations.py), so the policy sees the same numbers here.

    model = mujoco.MjModel.from_xml_path("my_go1.xml")
    data = mujoco.MjData(model)
    controller = Controller(model, load_policy("checkpoints/hind.pt"))
    while True:
        step = controller.step(data, command=np.array([0.5, 0.0, 0.0]))   # 50 Hz
        mujoco.mj_step(model, data, nstep=controller.substeps)

The app drives the robot through `step` on one MjData.  The batched evaluator steps the training
env and calls the policy directly; both build the observation with sim/observations.py and the
truth with sim/measure.py, and tests/test_parity.py checks that one state gives both the same.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .robot import RobotIndex, names
from .sim import observations as ob
from .sim.measure import balance_state
from .sim.modes import STAND_COS, get_mode, up_alignment


@dataclass
class ControlStep:
    action: np.ndarray               # (12,) policy output a_t
    target: np.ndarray               # (12,) joint targets q_0 + 0.25 a_t (rad)
    estimate_velocity: np.ndarray    # (3,) estimated body velocity, base frame (m/s)
    estimate_com_cop: np.ndarray     # (3,) estimated CoM-CoP vector, base frame (m)
    obs: np.ndarray                  # (45,) o_t


def _free_joint_of(model: mujoco.MjModel, body: int) -> int:
    """The free joint that carries `body` (walk up the tree)."""
    while body > 0:
        for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                return j
        body = model.body_parentid[body]
    raise ValueError("the robot has no free joint: the controller needs a floating base")


def base_free_joint(model: mujoco.MjModel) -> int:
    """The free joint of the body that carries the Unitree-named legs."""
    root = model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, names.JOINTS[0])]
    return _free_joint_of(model, model.body_parentid[root])


class Controller:
    """Turns MjData into actuator commands with a loaded policy (see module docstring).

    policy: callable (obs (B, 45), history (B, 180)) -> (actions (B, 12), estimate (B, 6)),
    e.g. learn.checkpoint.load_policy(path).  Position servos get the joint target as ctrl;
    torque motors get alpha-free PD torques (Kp 30, Kd 0.8) clipped to their ctrl range."""

    substeps = 4          # physics steps of 5 ms per 50 Hz control step (the training rate)
    kp, kd = 30.0, 0.8

    def __init__(self, model: mujoco.MjModel, policy, q_default=names.DEFAULT_POSE):
        self.model = model
        self.policy = policy
        self.index = RobotIndex.of(model)
        free = base_free_joint(model)
        self.base_body = model.jnt_bodyid[free]
        self.base_qpos = model.jnt_qposadr[free]
        self.base_qvel = model.jnt_dofadr[free]
        self.q_default = np.asarray(q_default, float)
        act = self.index.actuator_ids
        self.position_servo = model.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_AFFINE
        self.history = np.zeros((1, ob.HISTORY_DIM), np.float32)
        self.prev_action = np.zeros(12)
        self._fresh = True

    def set_policy(self, policy) -> None:
        """Swap the policy live (mode switch): the robot's state carries over, so it transitions
        from where it is; its previous-action input starts at zero, as in the new policy's
        training episodes, and the history carries over (TumblerEnv.forget_action)."""
        self.policy = policy
        self.prev_action[:] = 0.0

    def reset(self) -> None:
        self.history[:] = 0.0
        self.prev_action[:] = 0.0
        self._fresh = True

    def observe(self, data: mujoco.MjData, command) -> np.ndarray:
        """o_t from MjData: the free joint gives the IMU's orientation and body-frame angular
        velocity; the Unitree-named joints give the encoders."""
        quat = data.qpos[self.base_qpos + 3: self.base_qpos + 7]
        rot = ob.quat_to_rot(quat[None])
        w_local = data.qvel[self.base_qvel + 3: self.base_qvel + 6][None]
        q = data.qpos[self.index.qpos_adr][None]
        qd = data.qvel[self.index.qvel_adr][None]
        return ob.build_observation(w_local, ob.projected_gravity(rot), np.asarray(command, float)[None],
                                    q, qd, self.prev_action[None], self.q_default)

    def act(self, obs: np.ndarray, history: np.ndarray):
        """Batched policy call: (B, 45), (B, 180) -> actions (B, 12), estimate (B, 6)."""
        return self.policy(obs, history)

    def step(self, data: mujoco.MjData, command) -> ControlStep:
        obs = self.observe(data, command)
        if self._fresh:
            ob.fill_history(self.history, obs)
            self._fresh = False
        else:
            ob.push_history(self.history, obs)
        action, estimate = self.act(obs, self.history)
        action = np.clip(np.asarray(action, float)[0], -ob.ACTION_CLIP, ob.ACTION_CLIP)
        target = ob.actions_to_targets(action, self.q_default)
        self._apply(data, target)
        self.prev_action[:] = action
        est = np.asarray(estimate, float)[0]
        return ControlStep(action, target, est[:3].copy(), est[3:6].copy(), obs[0].copy())

    def _apply(self, data: mujoco.MjData, target: np.ndarray) -> None:
        act = self.index.actuator_ids
        ctrl = target.copy()
        if not self.position_servo.all():
            q = data.qpos[self.index.qpos_adr]
            qd = data.qvel[self.index.qvel_adr]
            torque = self.kp * (target - q) - self.kd * qd
            ctrl = np.where(self.position_servo, target, torque)
        lo, hi = self.model.actuator_ctrlrange[act].T
        limited = self.model.actuator_ctrllimited[act].astype(bool)
        data.ctrl[act] = np.where(limited, np.clip(ctrl, lo, hi), ctrl)


@dataclass
class Truth:
    body_velocity: np.ndarray   # (3,) base frame (m/s)
    com: np.ndarray             # (3,) world
    cop: np.ndarray             # (3,) world (CoM's ground projection when airborne)
    com_cop_base: np.ndarray    # (3,)
    com_cop_world: np.ndarray   # (3,)
    theta: float                # VHIP angle (rad)
    handle: float               # cart-table handle |c_xy| (m)
    up_cos: float               # cos(mode's up axis, world z)
    trunk_contact: bool         # trunk or hip touches the ground
    limb_contact: bool          # thigh or calf touches the ground
    feet_contact: np.ndarray    # (4,) bool
    feet_pos: np.ndarray        # (4, 3) world, where each foot's ground force acts
    feet_force: np.ndarray      # (4,) summed ground normal force per foot (N)

    @property
    def upright(self) -> bool:
        return self.up_cos > STAND_COS and not self.trunk_contact and not self.limb_contact

    @property
    def fallen(self) -> bool:
        return self.trunk_contact or self.up_cos < 0.3


class TruthProbe:
    """Ground truth the estimator is judged against, from one MjData (the app's view): CoM from
    MuJoCo's subtree CoM of the base (eq. 8), each foot's summed ground normal force at its foot
    site (the contact point where a model has no such site), and from those the training env's
    own balance quantities (sim/measure.py).  ground(x, y) gives the height under an airborne
    robot's CoM (default: a floor at z = 0)."""

    def __init__(self, model: mujoco.MjModel, ground=None):
        self.model = model
        self.ground = ground
        self.foot_sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f) for f in names.FEET]
        free = base_free_joint(model)
        self.base_body = model.jnt_bodyid[free]
        self.base_qvel = model.jnt_dofadr[free]
        body_of = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b): b for b in
                   (*names.HIPS, *names.THIGHS, *names.CALVES)}
        self.foot_geoms = {}
        for i, foot in enumerate(names.FEET):
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, foot)
            if g >= 0:
                self.foot_geoms[g] = i
        self.trunk_bodies = {self.base_body} | {b for b, n in body_of.items() if n.endswith("hip")}
        self.limb_bodies = {b for b, n in body_of.items() if n.endswith(("thigh", "calf"))}
        self.robot_bodies = set(range(model.nbody)) - {0}
        self._force = np.zeros(6)

    def measure(self, data: mujoco.MjData, mode: str) -> Truth:
        m = self.model
        rot = data.xmat[self.base_body].reshape(3, 3)
        com = data.subtree_com[self.base_body].copy()
        pts, forces = np.zeros((4, 3)), np.zeros(4)
        trunk = limb = False
        for k in range(data.ncon):
            c = data.contact[k]
            g1, g2 = c.geom1, c.geom2
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            ground1, ground2 = b1 == 0, b2 == 0
            if ground1 == ground2:
                continue
            g, b = (g2, b2) if ground1 else (g1, b1)
            if g in self.foot_geoms:
                mujoco.mj_contactForce(m, data, k, self._force)
                i = self.foot_geoms[g]
                forces[i] += abs(self._force[0])
                pts[i] = data.site_xpos[self.foot_sites[i]] if self.foot_sites[i] >= 0 else c.pos
            elif b in self.trunk_bodies:
                trunk = True
            elif b in self.limb_bodies:
                limb = True
        for i, s in enumerate(self.foot_sites):
            if s >= 0 and forces[i] == 0.0:
                pts[i] = data.site_xpos[s]
        under = float(self.ground(com[0], com[1])) if self.ground is not None else 0.0
        b = balance_state(rot[None], com[None], pts[None], forces[None], np.array([under]))
        v_world = data.qvel[self.base_qvel: self.base_qvel + 3]
        return Truth(
            body_velocity=rot.T @ v_world, com=com, cop=b["cop"][0], com_cop_base=b["c_base"][0],
            com_cop_world=b["c_world"][0], theta=float(b["theta"][0]), handle=float(b["handle"][0]),
            up_cos=float(up_alignment(rot[None], get_mode(mode))[0]), trunk_contact=trunk, limb_contact=limb,
            feet_contact=b["feet_contact"][0], feet_pos=pts, feet_force=forces)


_PROBES: dict = {}


def measure_truth(model: mujoco.MjModel, data: mujoco.MjData, mode: str, ground=None) -> Truth:
    """TruthProbe(model, ground).measure(data, mode), with the probe cached per model."""
    probe = _PROBES.get(id(model))
    if probe is None or probe.model is not model or probe.ground is not ground:
        probe = _PROBES[id(model)] = TruthProbe(model, ground)
    return probe.measure(data, mode)


def push(data: mujoco.MjData, direction_xy, magnitude: float) -> np.ndarray:
    """Velocity kick: add magnitude (m/s) along the horizontal unit direction to the base's
    world-frame linear velocity (the free joint's first three dofs).  Returns the kick."""
    if not np.isfinite(magnitude) or magnitude < 0:
        raise ValueError(f"push magnitude must be a non-negative number, got {magnitude!r}")
    d = np.asarray(direction_xy, float)[:2]
    norm = np.linalg.norm(d)
    if norm < 1e-9:
        raise ValueError("push direction must be non-zero")
    model = data.model
    free = base_free_joint(model)
    kick = magnitude * d / norm
    data.qvel[model.jnt_dofadr[free]: model.jnt_dofadr[free] + 2] += kick
    return kick
