"""The balance quantities, computed one way for every caller: the training env (batched, from
sensors) and the deployment side's truth (one MjData, from contacts) both hand their raw readings
here, so the estimator is trained against and judged against the same numbers."""
from __future__ import annotations

import mujoco
import numpy as np

from .. import balance
from ..robot import names

CONTACT_N = 1.0           # a foot is in contact above 1 N


def balance_state(rot: np.ndarray, com: np.ndarray, feet_pos: np.ndarray, feet_force: np.ndarray,
                  ground_under_com: np.ndarray) -> dict:
    """(B, ...) CoP (eq. 9: the feet's normal-force-weighted position; the ground point under the
    CoM when no foot is loaded), CoM-CoP vector in world and base frame, its length, the VHIP
    angle (eq. 10) and the cart-table handle (eq. 12).  rot (B, 3, 3), com (B, 3), feet_pos
    (B, 4, 3), feet_force (B, 4), ground_under_com (B,)."""
    fallback = np.stack([com[:, 0], com[:, 1], ground_under_com], axis=1)
    cop = balance.center_of_pressure(feet_pos, feet_force, fallback=fallback)
    c_world = balance.com_cop_vector(com, cop)
    return dict(cop=cop, c_world=c_world, c_base=balance.world_to_base(c_world, rot),
                length=np.linalg.norm(c_world, axis=1), theta=balance.vhip_angle(c_world),
                handle=balance.cart_table_handle(c_world), feet_contact=feet_force > CONTACT_N)


def shin_points(model) -> tuple[np.ndarray, float]:
    """Where along a shin the ground can first meet it: fractions of the knee-to-foot segment
    over the calf capsule's lowest 5 cm, and the capsule's radius (the same on every leg)."""
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.CALVES[0])
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, names.FEET[0])
    radius, half = model.geom_size[g, :2]
    lowest = -model.geom_pos[g, 2] + half            # capsule end, below the knee
    foot = -model.site_pos[s, 2]
    return np.linspace(lowest - 0.05, lowest, 3) / foot, float(radius)


def shin_clearance(knees: np.ndarray, feet: np.ndarray, ground, fractions: np.ndarray, radius: float) -> np.ndarray:
    """(B, 4) the least height of each calf capsule's surface above the ground beneath it, over
    the points `fractions` of the way from knee (B, 4, 3) to foot (B, 4, 3)."""
    p = knees[:, :, None, :] + fractions[None, None, :, None] * (feet - knees)[:, :, None, :]
    return (p[..., 2] - ground(p[..., 0], p[..., 1])).min(axis=2) - radius
