"""Domain randomisation: per-env physical parameters, sampled at every reset and written into
that env's own MjModel copy (MuJoCo rollouts accept one model per env).

Ranges (departures from the authors, facts.md §2-3, noted):
  ground friction U(0.3, 1.25) (authors 0.2: below 0.3 bipedal stepping mostly slips);
  trunk mass +U(-1, 1) kg (authors +-2 kg on a 5.2 kg trunk; Playground +-1 kg);
  trunk CoM offset +-3 cm per axis (Playground +-5 cm: too much for a two-legged stance);
  other link masses x U(0.9, 1.1); motor strength alpha U(0.9, 1.1) per joint;
  Kp and Kd factors U(0.9, 1.1) per joint; joint (encoder) offsets +-0.02 rad;
  action latency 0-3 physics steps (0-15 ms; the real Go1 loop has ~12 ms), configurable up to
  8 steps (two control steps).
"""
from __future__ import annotations

from dataclasses import dataclass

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

    def resample(self, rows: np.ndarray) -> None:
        r = self.ranges
        if r is None or len(rows) == 0:
            return
        u = self.rng.uniform
        k = len(rows)
        self.friction[rows] = u(*r.friction, k)
        self.trunk_mass_offset[rows] = u(*r.trunk_mass_kg, k)
        self.trunk_com_offset[rows] = u(-r.trunk_com_m, r.trunk_com_m, (k, 3))
        self.motor_strength[rows] = u(*r.motor_strength, (k, 12))
        self.kp_factor[rows] = u(*r.kp_factor, (k, 12))
        self.kd_factor[rows] = u(*r.kd_factor, (k, 12))
        self.joint_offset[rows] = u(-r.joint_offset_rad, r.joint_offset_rad, (k, 12))
        self.latency[rows] = self.rng.integers(r.latency_substeps[0], r.latency_substeps[1] + 1, k)
        link_scale = u(*r.link_mass_scale, (k, len(self.links)))
        b = self.base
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

    def privileged(self) -> np.ndarray:
        """(N, 21) for the critic: friction, trunk mass offset, trunk CoM offset (3), motor
        strengths (12), mean Kp and Kd factors, mean |joint offset|, latency; scaled to ~unit size."""
        return np.concatenate([
            self.friction[:, None], self.trunk_mass_offset[:, None], self.trunk_com_offset * 10.0,
            self.motor_strength, self.kp_factor.mean(1, keepdims=True), self.kd_factor.mean(1, keepdims=True),
            np.abs(self.joint_offset).mean(1, keepdims=True) * 10.0, self.latency[:, None] * 0.005 * 10.0,
        ], axis=1)


PRIVILEGED_DR_DIM = 1 + 1 + 3 + 12 + 2 + 1 + 1
