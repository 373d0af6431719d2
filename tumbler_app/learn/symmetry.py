"""The Go1's left-right mirror (reflection y -> -y in the base frame) on observations, histories
and actions, and the mirror loss that asks the policy to respect it (Yu et al. 2018, "Learning
symmetric and low-energy locomotion", eq. 3):

    L_mirror = mean || mu(M_o s) - M_a mu(s) ||^2

Why: a hind policy trained with fallen starts learned to get up from one side but not from the
other, a skill the robot's symmetry hands over for free (docs/decisions.md, "Mirror loss").  The
loss pulls each state's action towards the mirror image of what the policy does in the mirrored
state.

The maps, for a reflection S = diag(1, -1, 1):
  polar vectors (gravity, velocity, CoM-CoP):  (x, y, z) -> (x, -y, z)
  angular velocity (a pseudo-vector, det S = -1): (x, y, z) -> (-x, y, -z)
  command (vx, vy, yaw rate):                  -> (vx, -vy, -yaw rate)
  joints: left and right legs swap (FL <-> FR, RL <-> RR); hip abduction (axis x) changes sign,
  thigh and knee (axis y, the mirror plane's normal) keep theirs.  The default pose is itself
  symmetric (hips +-0.1), so q - q_default maps the same way as q.
"""
from __future__ import annotations

import torch

from tumbler_app.robot.names import LEG_PARTS, LEGS
from tumbler_app.sim.observations import HISTORY_LEN, OBS_DIM

_SWAP = {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL"}


def joint_mirror() -> tuple[list[int], list[float]]:
    """(source index, sign) per joint: mirrored[j] = sign[j] * q[source[j]]."""
    order = [(leg, part) for leg in LEGS for part in LEG_PARTS]
    source = [order.index((_SWAP[leg], part)) for leg, part in order]
    sign = [-1.0 if part == "hip" else 1.0 for _, part in order]
    return source, sign


def observation_mirror() -> tuple[list[int], list[float]]:
    """(source index, sign) for o_t's 45 entries (layout in sim.observations)."""
    source = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    sign = [-1.0, 1.0, -1.0,      # angular velocity
            1.0, -1.0, 1.0,       # projected gravity
            1.0, -1.0, -1.0]      # command
    joints, joint_sign = joint_mirror()
    for start in (9, 21, 33):     # q - q_default, qdot, previous action
        source += [start + j for j in joints]
        sign += joint_sign
    return source, sign


def estimate_mirror() -> tuple[list[int], list[float]]:
    """Body velocity and CoM-CoP vector, both polar: y changes sign."""
    return list(range(6)), [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]


class Mirror:
    """The maps as index/sign tensors, applied along the last axis."""

    def __init__(self, device="cpu") -> None:
        obs_src, obs_sign = observation_mirror()
        act_src, act_sign = joint_mirror()
        hist_src = [frame * OBS_DIM + i for frame in range(HISTORY_LEN) for i in obs_src]
        self._maps = {
            "obs": (obs_src, obs_sign),
            "history": (hist_src, obs_sign * HISTORY_LEN),
            "action": (act_src, act_sign),
            "estimate": estimate_mirror(),
        }
        self._maps = {k: (torch.tensor(s, device=device), torch.tensor(g, device=device))
                      for k, (s, g) in self._maps.items()}

    def __call__(self, kind: str, x: torch.Tensor) -> torch.Tensor:
        source, sign = self._maps[kind]
        return x[..., source] * sign.to(x.dtype)


def mirror_loss(mean: torch.Tensor, mirrored_mean: torch.Tensor, mirror: Mirror) -> torch.Tensor:
    """Yu et al.'s eq. 3: mu(M_o s) against M_a mu(s), mean over batch and joints."""
    return (mirrored_mean - mirror("action", mean)).square().mean()
