"""Where a reset puts the base: orientation quaternions (wxyz, MuJoCo's order) and placement on
sloped ground, so that on a 20 deg slope the robot starts square to the surface instead of level
with its uphill feet inside the ground."""
from __future__ import annotations

import numpy as np


def quat_yaw_pitch_roll(yaw, pitch, roll) -> np.ndarray:
    """(k, 4) quaternions of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.stack([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr], axis=1)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k, 4) Hamilton products a * b (rotate by b, then by a)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_from_up_to(normal: np.ndarray) -> np.ndarray:
    """(k, 4) shortest rotations taking world z onto the unit vectors `normal` (k, 3); normals
    here are never near -z (ground slopes stay within +-45 deg)."""
    n = np.asarray(normal, dtype=float)
    # q = (1 + z.n, z x n) normalised: half-angle form of the rotation between two unit vectors
    q = np.stack([1.0 + n[:, 2], -n[:, 1], n[:, 0], np.zeros(len(n))], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def place_on_ground(ground, x: np.ndarray, y: np.ndarray, height, quat: np.ndarray):
    """Base positions (k, 3) `height` above the ground along its normal at (x, y), and the
    orientations `quat` (given as if on flat ground) tilted with the surface."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = ground.normal(x, y)
    surface = np.stack([x, y, ground(x, y)], axis=1)
    position = surface + np.asarray(height, float).reshape(-1, 1) * n
    return position, quat_multiply(quat_from_up_to(n), quat)


FOOT_REACH_M = 0.04     # ground within this of a foot's centre can meet the foot or the end of its calf
STANDING_FOOT_M = 0.1   # feet higher than this above the plane are raised ones (a bipedal stance)


def lift_over_bumps(ground, base_xy: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """(k,) how far to move bases placed by place_on_ground up (negative: down) so that the
    standing foot over the highest ground, measured against the plane the base was placed on (its
    tangent at the base), starts as high above it as on that plane.  Zero on planes and slopes;
    on uneven ground no calf starts inside a bump and no robot starts a bump's height in the air."""
    bx, by = base_xy[:, 0], base_xy[:, 1]
    n = ground.normal(bx, by)
    gx, gy = -n[:, 0] / n[:, 2], -n[:, 1] / n[:, 2]

    def plane(x, y):
        return ground(bx, by)[:, None] + gx[:, None] * (x - bx[:, None]) + gy[:, None] * (y - by[:, None])
    standing = feet[:, :, 2] - plane(feet[:, :, 0], feet[:, :, 1]) < STANDING_FOOT_M
    excess = np.full(feet.shape[:2], -np.inf)
    for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
        x, y = feet[:, :, 0] + dx * FOOT_REACH_M, feet[:, :, 1] + dy * FOOT_REACH_M
        excess = np.maximum(excess, ground(x, y) - plane(x, y))
    lift = np.where(standing, excess, -np.inf).max(axis=1)
    return np.where(np.isfinite(lift), lift, 0.0)
