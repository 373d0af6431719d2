"""Balance quantities of the paper (eqs. 8-12), as pure numpy functions on batches.

Shapes: a leading batch axis B (any number of leading axes works).  Positions in metres, world
frame unless a function says otherwise; z is up, g = 9.81 m/s^2.
"""
from __future__ import annotations

import numpy as np

GRAVITY = 9.81
_EPS = 1e-9


def center_of_mass(link_pos: np.ndarray, link_mass: np.ndarray) -> np.ndarray:
    """Eq. 8: p_CoM = sum_i m_i p_i / sum_i m_i.   link_pos (B, L, 3), link_mass (L,) or (B, L) -> (B, 3)."""
    m = np.broadcast_to(link_mass, link_pos.shape[:-1])[..., None]
    return (m * link_pos).sum(axis=-2) / m.sum(axis=-2)


def center_of_pressure(contact_pos: np.ndarray, normal_force: np.ndarray,
                       fallback: np.ndarray | None = None) -> np.ndarray:
    """Eq. 9: contact points weighted by their normal forces.

    contact_pos (B, C, 3), normal_force (B, C) >= 0.  Where no contact carries force (airborne),
    the CoP is undefined: return `fallback` (B, 3) there if given (the app and the rewards use the
    CoM's ground projection, i.e. a zero handle), else NaN, so callers must choose."""
    f = np.clip(normal_force, 0.0, None)
    total = f.sum(axis=-1, keepdims=True)
    cop = (f[..., None] * contact_pos).sum(axis=-2) / np.maximum(total, _EPS)
    airborne = total[..., 0] <= _EPS
    if fallback is None:
        return np.where(airborne[..., None], np.nan, cop)
    return np.where(airborne[..., None], fallback, cop)


def com_cop_vector(com: np.ndarray, cop: np.ndarray) -> np.ndarray:
    """The pendulum's body c = p_CoM - p_CoP (eq. 13's target), in the frame both are given in."""
    return com - cop


def world_to_base(vec_world: np.ndarray, base_rot: np.ndarray) -> np.ndarray:
    """Express world vectors (B, 3) in the base frame; base_rot (B, 3, 3) maps base -> world."""
    return np.einsum("...ji,...j->...i", base_rot, vec_world)


def base_to_world(vec_base: np.ndarray, base_rot: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", base_rot, vec_base)


def vhip_angle(c_world: np.ndarray) -> np.ndarray:
    """Eq. 10: theta = arccos(|c_z| / |c|), the lean of the CoM-CoP vector from world z (rad, >= 0)."""
    length = np.linalg.norm(c_world, axis=-1)
    return np.arccos(np.clip(np.abs(c_world[..., 2]) / np.maximum(length, _EPS), 0.0, 1.0))


def vhip_angular_acceleration(theta: np.ndarray, length: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Eq. 11: theta_ddot = -(g / L) sin(theta), L = |p_CoM - p_CoP| (base acceleration ignored)."""
    return -g / np.maximum(length, _EPS) * np.sin(theta)


def cart_table_handle(c_world: np.ndarray) -> np.ndarray:
    """Eq. 12: |c_xy| = sqrt(L^2 - h^2), h the vertical CoM-CoP distance: the CoM's horizontal
    offset from the CoP."""
    length_sq = (c_world ** 2).sum(axis=-1)
    h_sq = c_world[..., 2] ** 2
    return np.sqrt(np.clip(length_sq - h_sq, 0.0, None))
