"""Domain randomisation: per-env physical parameters, sampled at every reset and written into
that env's own MjModel copy (MuJoCo rollouts accept one model per env).

Two sets of ranges.  NARROW is what the first policies trained with (departures from the
authors' code noted in docs/decisions.md): ground friction U(0.3, 1.25), trunk mass +U(-1, 1) kg,
trunk CoM +-3 cm, link masses, motor strength, Kp and Kd x U(0.9, 1.1), joint offsets +-0.02 rad,
latency 0-15 ms.  WIDE is the robust recipes', each range from a public source:
  friction U(0.2, 1.25): the TumblerNet authors' code (legged_gym's friction_range);
  payload U(-1, 3) kg at a random point of the trunk: Walk These Ways (Margolis & Agrawal 2022);
  link masses x U(0.8, 1.2), Kp x U(0.8, 1.2), Kd x U(0.5, 2.0): MuJoCo Playground's Go1 joystick
  task randomises masses 0.9-1.1 and Kp/Kd; the robot issue asks for the wider span;
  joint damping U(0, 1.0) Nms/rad, friction loss U(0, 0.3) Nm, armature x U(1.0, 1.5): Playground's
  Go1 randomize (frictionloss, armature), widened to cover other published Go1 models;
  motor strength U(0.8, 1.2): Walk These Ways; latency 0-20 ms: the Go1 loop's ~12 ms plus margin.
WIDE_UNDAMPED is WIDE with a quarter of the envs drawn without the added joint damping;
WIDE_ROBOT_GAINS is WIDE with the Kp and Kd factors drawn per robot, as Walk These Ways draws them;
WIDE_SLIPPERY is WIDE with a share of the floors drawn from the bottom of its friction range;
WIDE_STURDY is both of those; WIDE_SOFT is WIDE with a share of robots whose every Kd is low;
WIDE_FOOTING is WIDE_SOFT on WIDE_SLIPPERY's floors.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from ..robot import names


@dataclass(frozen=True)
class RandomizationRanges:
    friction: tuple = (0.3, 1.25)
    trunk_mass_kg: tuple = (-1.0, 1.0)
    trunk_com_m: float = 0.03
    link_mass_scale: tuple = (0.9, 1.1)
    motor_strength: tuple = (0.9, 1.1)
    kp_factor: tuple = (0.9, 1.1)
    kd_factor: tuple = (0.9, 1.1)
    joint_offset_rad: float = 0.02
    latency_substeps: tuple = (0, 3)   # inclusive
    payload_at_point: bool = False     # the CoM shift follows from the mass put at a trunk point
    joint_damping: tuple = (0.0, 0.0)  # Nms/rad, added to the model's
    joint_frictionloss: tuple = (0.0, 0.0)   # Nm
    armature_scale: tuple = (1.0, 1.0)
    undamped_share: float = 0.0        # envs that keep the model's own joint damping
    gains_per_robot: bool = False      # one Kp and one Kd factor for all twelve joints of a robot
    slippery_share: float = 0.0        # floors drawn from SLIPPERY_FRICTION instead of `friction`
    soft_share: float = 0.0            # robots with one Kd factor from SOFT_KD for all twelve joints


NARROW = RandomizationRanges()
WIDE = RandomizationRanges(friction=(0.2, 1.25), trunk_mass_kg=(-1.0, 3.0), payload_at_point=True,
                           link_mass_scale=(0.8, 1.2), motor_strength=(0.8, 1.2), kp_factor=(0.8, 1.2),
                           kd_factor=(0.5, 2.0), latency_substeps=(0, 4), joint_damping=(0.0, 1.0),
                           joint_frictionloss=(0.0, 0.3), armature_scale=(1.0, 1.5))
# the suites' and the app's robot has no added damping, and the quad's come-down from the front
# stance leaned on the damping it trained with (docs/decisions.md, "... fine-tunes in fp32")
WIDE_UNDAMPED = replace(WIDE, undamped_share=0.25)
# Twelve factors drawn per joint average out: a robot whose every Kd is halved, the robustness
# suite's condition, is never drawn.  Walk These Ways draws one Kp and one Kd factor per robot.
WIDE_ROBOT_GAINS = replace(WIDE, gains_per_robot=True)
# Drawn from U(0.2, 1.25), one floor in twenty is as slippery as the robustness suite's 0.25; a
# share drawn from the range's bottom practises it more.
SLIPPERY_FRICTION = (0.2, 0.35)
WIDE_SLIPPERY = replace(WIDE, slippery_share=0.3)
# both of the robustness suite's failing robots at once: soft gains per robot and slippery floors
WIDE_STURDY = replace(WIDE, gains_per_robot=True, slippery_share=0.3)
# Drawn per robot from U(0.5, 2.0), one robot in fifteen has every Kd as soft as the robustness
# suite's Kd x0.5; a share drawn around it practises the soft servos more.
SOFT_KD = (0.4, 0.6)
WIDE_SOFT = replace(WIDE, soft_share=0.3)
# the soft robots and the slippery floors at once, drawn independently
WIDE_FOOTING = replace(WIDE_SOFT, slippery_share=WIDE_SLIPPERY.slippery_share)
RANGES = {"narrow": NARROW, "wide": WIDE, "wide-undamped": WIDE_UNDAMPED, "wide-robot-gains": WIDE_ROBOT_GAINS,
          "wide-slippery": WIDE_SLIPPERY, "wide-sturdy": WIDE_STURDY, "wide-soft": WIDE_SOFT,
          "wide-footing": WIDE_FOOTING}
TRUNK_HALF_M = (0.125, 0.04, 0.057)   # the trunk box: where a payload can sit


class DomainRandomization:
    """Holds the sampled parameters of every env (for the critic's privileged input) and writes
    them into the per-env models."""

    def __init__(self, base: mujoco.MjModel, models: list, rng: np.random.Generator,
                 ranges: RandomizationRanges | None, actuator_ids: np.ndarray):
        self.base, self.models, self.rng, self.ranges = base, models, rng, ranges
        n = len(models)
        self.trunk = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, names.TRUNK)
        self.links = np.array([mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, b)
                               for b in (*names.HIPS, *names.THIGHS, *names.CALVES)])
        self.floor = np.array([g for g in range(base.ngeom)
                               if (mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(names.GROUND)])
        self.act = actuator_ids
        self.kp0 = base.actuator_gainprm[actuator_ids, 0].copy()
        self.kd0 = -base.actuator_biasprm[actuator_ids, 2].copy()
        # nominal values: what an un-randomised env carries
        self.friction = np.full(n, float(base.geom_friction[self.floor[0], 0]))
        self.trunk_mass_offset = np.zeros(n)
        self.trunk_com_offset = np.zeros((n, 3))
        self.motor_strength = np.ones((n, 12))
        self.kp_factor = np.ones((n, 12))
        self.kd_factor = np.ones((n, 12))
        self.joint_offset = np.zeros((n, 12))
        self.latency = np.zeros(n, dtype=int)
        joints = base.actuator_trnid[actuator_ids, 0]
        self.dofs = base.jnt_dofadr[joints]
        self.damping0 = base.dof_damping[self.dofs].copy()
        self.frictionloss0 = base.dof_frictionloss[self.dofs].copy()
        self.armature0 = base.dof_armature[self.dofs].copy()
        self.joint_damping = np.zeros(n)
        self.joint_frictionloss = np.zeros(n)
        self.armature_scale = np.ones(n)
        # below[i, j]: body j is body i or one of its descendants
        self.below = np.eye(base.nbody)
        for b in range(1, base.nbody):
            a = b
            while a:
                a = base.body_parentid[a]
                self.below[a, b] = 1.0

    def update_subtree_masses(self, model: mujoco.MjModel) -> None:
        """Call after changing a body's mass: MuJoCo computes the subtree masses, which the CoM
        sensor divides by, only when compiling.  The inverse weights it derives from masses then
        too (mj_setConst) stay the nominal robot's, as every shipped figure was measured."""
        model.body_subtreemass[:] = self.below @ model.body_mass

    def resample(self, rows: np.ndarray) -> None:
        r = self.ranges
        if r is None or len(rows) == 0:
            return
        u = self.rng.uniform
        k = len(rows)
        self.friction[rows] = u(*r.friction, k)
        if r.slippery_share > 0:       # drawn only when asked for, so the other ranges keep their stream
            slippery = rows[self.rng.random(k) < r.slippery_share]
            self.friction[slippery] = u(*SLIPPERY_FRICTION, len(slippery))
        self.trunk_mass_offset[rows] = u(*r.trunk_mass_kg, k)
        self.trunk_com_offset[rows] = u(-r.trunk_com_m, r.trunk_com_m, (k, 3))
        self.motor_strength[rows] = u(*r.motor_strength, (k, 12))
        gains = (k, 1) if r.gains_per_robot else (k, 12)
        self.kp_factor[rows] = u(*r.kp_factor, gains)
        self.kd_factor[rows] = u(*r.kd_factor, gains)
        if r.soft_share > 0:           # drawn only when asked for, as the slippery share
            soft = rows[self.rng.random(k) < r.soft_share]
            self.kd_factor[soft] = u(*SOFT_KD, (len(soft), 1))
        self.joint_offset[rows] = u(-r.joint_offset_rad, r.joint_offset_rad, (k, 12))
        self.latency[rows] = self.rng.integers(r.latency_substeps[0], r.latency_substeps[1] + 1, k)
        link_scale = u(*r.link_mass_scale, (k, len(self.links)))
        b = self.base
        if r.payload_at_point:
            # a point mass p at r moves the trunk's CoM by p (r - c) / (M + p)
            point = u(-1.0, 1.0, (k, 3)) * np.array(TRUNK_HALF_M)
            mass = b.body_mass[self.trunk]
            p = self.trunk_mass_offset[rows]
            self.trunk_com_offset[rows] = p[:, None] * (point - b.body_ipos[self.trunk]) / (mass + p)[:, None]
        if r.joint_damping != (0.0, 0.0) or r.joint_frictionloss != (0.0, 0.0) or r.armature_scale != (1.0, 1.0):
            # drawn only when asked for, so the narrow ranges keep their random stream
            self.joint_damping[rows] = u(*r.joint_damping, k)
            if r.undamped_share > 0:
                self.joint_damping[rows[self.rng.random(k) < r.undamped_share]] = 0.0
            self.joint_frictionloss[rows] = u(*r.joint_frictionloss, k)
            self.armature_scale[rows] = u(*r.armature_scale, k)
        for j, i in enumerate(rows):
            m = self.models[i]
            m.geom_friction[self.floor, 0] = self.friction[i]
            m.body_mass[self.trunk] = b.body_mass[self.trunk] + self.trunk_mass_offset[i]
            m.body_ipos[self.trunk] = b.body_ipos[self.trunk] + self.trunk_com_offset[i]
            m.body_mass[self.links] = b.body_mass[self.links] * link_scale[j]
            kp = self.kp0 * self.kp_factor[i] * self.motor_strength[i]
            kd = self.kd0 * self.kd_factor[i] * self.motor_strength[i]
            m.actuator_gainprm[self.act, 0] = kp
            m.actuator_biasprm[self.act, 1] = -kp
            m.actuator_biasprm[self.act, 2] = -kd
            m.dof_damping[self.dofs] = self.damping0 + self.joint_damping[i]
            m.dof_frictionloss[self.dofs] = self.frictionloss0 + self.joint_frictionloss[i]
            m.dof_armature[self.dofs] = self.armature0 * self.armature_scale[i]
            self.update_subtree_masses(m)

    def fix_floor_friction(self, mu: float) -> None:
        """Every env's floor friction mu, on an un-randomised env (a randomised one draws it at
        each reset: narrow its range instead)."""
        self.friction[:] = mu
        for m in self.models:
            m.geom_friction[self.floor, 0] = mu

    def privileged(self) -> np.ndarray:
        """(N, 24) for the critic: friction, trunk mass offset, trunk CoM offset (3), motor
        strengths (12), mean Kp and Kd factors, mean |joint offset|, latency, joint damping,
        friction loss, armature scale; scaled to ~unit size."""
        return np.concatenate([
            self.friction[:, None], self.trunk_mass_offset[:, None], self.trunk_com_offset * 10.0,
            self.motor_strength, self.kp_factor.mean(1, keepdims=True), self.kd_factor.mean(1, keepdims=True),
            np.abs(self.joint_offset).mean(1, keepdims=True) * 10.0, self.latency[:, None] * 0.005 * 10.0,
            self.joint_damping[:, None], self.joint_frictionloss[:, None] * 3.0, self.armature_scale[:, None],
        ], axis=1)


PRIVILEGED_DR_DIM = 1 + 1 + 3 + 12 + 2 + 1 + 1 + 3
