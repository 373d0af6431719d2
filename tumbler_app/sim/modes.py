"""Locomotion modes as data, not subclasses: which feet must stay off the ground, which body
axis must point up, which body axis is "forward", and the target base height.

Heading-frame convention (all three modes): the heading frame is the yaw-only frame whose x axis
is the ground projection of the mode's *forward body axis* and whose z axis is world up.  The
forward axis is the body axis that points along the walking direction in the mode's nominal
stance: +x (nose) on four legs; -z (belly) when standing nose-up on the hind legs; +z (back) when
standing nose-down on the front legs.  Rearing up or tipping onto the front legs rotates the body
about its y axis, which maps the quadruped's forward onto exactly these axes, so "forward" does
not jump during a transition.  Commands (vx, vy, yaw rate) are given in this frame: vx along the
heading, vy to its left, yaw rate about world z.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import names

STAND_COS = 0.8      # up axis within ~37 deg of vertical counts as standing in that mode


@dataclass(frozen=True)
class Mode:
    name: str
    lifted_feet: tuple          # (4,) bool, FL FR RL RR: feet that must stay off the ground
    up_axis: tuple              # body axis that should point to world +z
    forward_axis: tuple         # body axis whose ground projection is the heading
    target_height: float        # base height above the ground (m)
    stance_pitch: float         # base pitch of the nominal stance (rad, about body y)
    stance_pose: tuple          # (12,) joint angles of the nominal stance

    @property
    def lifted(self) -> np.ndarray:
        return np.array(self.lifted_feet, dtype=bool)

    @property
    def stance_feet(self) -> np.ndarray:
        return ~self.lifted


QUAD = Mode("quad", (False, False, False, False), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 0.30, 0.0,
            names.DEFAULT_POSE)
# Nose up: rear feet under the hips with the knees bent to mid-range (thigh 2.4, calf -1.65: base
# 0.50 m up); front legs folded.  Departure: the authors' 0.55 m target leaves the Go1's knee
# ~0.4 rad from its extension limit (base 0.60 m with a straight leg).  Our policies trained
# against 0.55 stood on knees locked at the limit, with no slack left to step (docs/decisions.md,
# "Hind stance height").
HIND = Mode("hind", (True, True, False, False), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.50, -np.pi / 2,
            (0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 2.4, -1.65, -0.1, 2.4, -1.65))
# Nose down: the thigh's lower limit (-0.686) lets the front feet reach only ~0.24 m below the
# shoulders (thigh -0.6, calf -1.94), so the base stands lower, ~0.45 m.
FRONT = Mode("front", (False, False, True, True), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.45, np.pi / 2,
             (0.1, -0.6, -1.94, -0.1, -0.6, -1.94, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5))

MODES = {m.name: m for m in (QUAD, HIND, FRONT)}
MODE_NAMES = tuple(MODES)      # the one list of mode names, in the order the UI shows them
# Hind <-> front goes through the quad policy for this long: neither bipedal policy learned to
# take over from the other (docs/decisions.md, "Hind <-> front via quad").
VIA_QUAD_S = 1.0
# Command ranges (vx, vy m/s; yaw rate rad/s).  The authors use [-1, 1] for all three; on two
# legs we train the range the evaluation asks for plus a margin (the paper's 0.8 m/s forward).
COMMAND_RANGES = {
    "quad": ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)),
    "hind": ((-0.8, 0.8), (-0.5, 0.5), (-0.8, 0.8)),
    "front": ((-0.8, 0.8), (-0.5, 0.5), (-0.8, 0.8)),
}


def get_mode(name: str) -> Mode:
    try:
        return MODES[name]
    except KeyError:
        raise ValueError(f"unknown mode {name!r}; choose from {', '.join(MODES)}") from None


def heading_yaw(base_rot: np.ndarray, mode: Mode) -> np.ndarray:
    """Yaw (rad) of the heading frame, from (B, 3, 3) base rotations.  When the forward axis is
    near vertical (a fallen robot) its projection is tiny but still defines a direction; an exact
    zero gives yaw 0."""
    f = base_rot @ np.asarray(mode.forward_axis)
    return np.arctan2(f[..., 1], f[..., 0])


def world_to_heading(vec_world: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate world vectors (B, 3) by -yaw about z: components along heading x, left y, up z."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty_like(vec_world)
    out[..., 0] = c * vec_world[..., 0] + s * vec_world[..., 1]
    out[..., 1] = -s * vec_world[..., 0] + c * vec_world[..., 1]
    out[..., 2] = vec_world[..., 2]
    return out


def up_alignment(base_rot: np.ndarray, mode: Mode) -> np.ndarray:
    """Cosine between the mode's up axis (in world) and world z: 1 upright, -1 upside down."""
    return base_rot[..., 2, :] @ np.asarray(mode.up_axis)
