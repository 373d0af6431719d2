"""The balance quantities, computed one way for every caller: the training env (batched, from
sensors) and the deployment side's truth (one MjData, from contacts) both hand their raw readings
here, so the estimator is trained against and judged against the same numbers."""
from __future__ import annotations

import numpy as np

from .. import balance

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
