"""The policy's observation o_t (paper eq. 2) and the estimator's targets, built from batched
sensor arrays.  The training environment and the deployment controller both call these
functions, so a policy sees the same numbers in training and in the browser.

o_t (45) = [omega * 0.25 (3), projected gravity (3), command * (2, 2, 0.25) (3),
            q - q_default (12), qdot * 0.05 (12), previous action (12)]   (authors' scales)
"""
from __future__ import annotations

import numpy as np

OBS_DIM = 45
HISTORY_LEN = 4            # estimator input: the last 4 observation frames (authors' choice)
HISTORY_DIM = OBS_DIM * HISTORY_LEN
ESTIMATE_DIM = 6           # body velocity (3, m/s, base frame) + CoM-CoP vector (3, m, base frame)
# An estimator may also guess the floor's friction coefficient, as a 7th output (EnvConfig.estimate_friction)
FRICTION_INDEX = ESTIMATE_DIM
ESTIMATE_DIMS = (ESTIMATE_DIM, ESTIMATE_DIM + 1)
ANG_VEL_SCALE = 0.25
DOF_VEL_SCALE = 0.05
COMMAND_SCALE = np.array([2.0, 2.0, 0.25])
COMMAND_SLOT = slice(6, 9)    # where o_t holds the command
ACTION_SLOT = slice(33, 45)   # where o_t holds the previous action
ACTION_SCALE = 0.25        # joint target = default + 0.25 * action (authors)
# |action| <= 10: targets within 2.5 rad of the default pose.  With 4 (1 rad) the rear thighs of
# a robot standing on its hind legs (q ~1.8-2.2 vs default 1.0) sat at the clip half the time.
ACTION_CLIP = 10.0

# Uniform observation noise half-widths (authors), applied in training only, in the units above
# before scaling: ang_vel rad/s, gravity, joint pos rad, joint vel rad/s.
NOISE = {"ang_vel": 0.2, "gravity": 0.05, "dof_pos": 0.01, "dof_vel": 1.5}


def quat_to_rot(quat_wxyz: np.ndarray) -> np.ndarray:
    """(B, 4) unit quaternions (w, x, y, z) -> (B, 3, 3) rotation matrices (body -> world)."""
    w, x, y, z = np.moveaxis(quat_wxyz, -1, 0)
    r = np.empty(quat_wxyz.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def projected_gravity(base_rot: np.ndarray) -> np.ndarray:
    """Unit gravity direction in the base frame: R^T (0, 0, -1) = minus the third row of R."""
    return -base_rot[..., 2, :]


def build_observation(ang_vel: np.ndarray, gravity_b: np.ndarray, command: np.ndarray, q: np.ndarray,
                      qdot: np.ndarray, prev_action: np.ndarray, q_default: np.ndarray,
                      out: np.ndarray | None = None) -> np.ndarray:
    """Assemble o_t (B, 45) from its parts (all batched, SI units)."""
    if out is None:
        out = np.empty(ang_vel.shape[:-1] + (OBS_DIM,), dtype=np.float32)
    out[..., 0:3] = ang_vel * ANG_VEL_SCALE
    out[..., 3:6] = gravity_b
    out[..., COMMAND_SLOT] = command * COMMAND_SCALE
    out[..., 9:21] = q - q_default
    out[..., 21:33] = qdot * DOF_VEL_SCALE
    out[..., ACTION_SLOT] = prev_action
    return out


def push_history(history: np.ndarray, obs: np.ndarray) -> None:
    """Shift (B, HISTORY_LEN * 45) history left by one frame and append obs; oldest frame first."""
    history[:, :-OBS_DIM] = history[:, OBS_DIM:]
    history[:, -OBS_DIM:] = obs


def fill_history(history: np.ndarray, obs: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
    """After a reset, the history of those rows is the first observation repeated."""
    history[rows] = np.tile(obs[rows], (1, HISTORY_LEN))


def actions_to_targets(action: np.ndarray, q_default: np.ndarray) -> np.ndarray:
    """Eq. 5 inverted: q_d = q_0 + 0.25 * clip(a)."""
    return q_default + ACTION_SCALE * np.clip(action, -ACTION_CLIP, ACTION_CLIP)
