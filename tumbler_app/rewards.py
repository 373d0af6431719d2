"""Reward terms, one small function each, grouped r1..r5 as in the paper (Table S2), and one
scale table per mode.  The total is sum(scale * term) * dt, clipped at 0 (the authors' code).

Every term reads a `RewardInputs` batch and returns a (B,) array; sign and weight live in the
tables, so a term reads like its equation.  Departures from the scales of the TumblerNet authors'
code are commented where they are made; their history is in docs/decisions.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .balance import GRAVITY
from .sim.modes import STAND_COS

# Tracking widths: the authors' 0.25 on four legs; sharper on two, so that stepping pays
# (docs/decisions.md, "Making bipedal stepping pay").
TRACKING_SIGMA = {"quad": 0.25, "hind": 0.1, "front": 0.1}
AIR_TIME_TARGET = {"quad": 0.25, "hind": 0.3, "front": 0.3}
# a shin closer than this to the ground is penalised (it is 3.8 cm on a vertical shin over flat ground)
SHIN_CLEARANCE_M = 0.03
# a stance foot's swing should lift its centre this high above the ground beneath (MuJoCo
# Playground's Go1 joystick, `max_foot_height`); the foot sphere's radius is 2.3 cm
SWING_HEIGHT_M = 0.10
# a loaded foot may lean its force this far from the contact normal (tangential / normal) for free:
# below the robustness suite's slippery floor (0.25), so a gait inside it does not slip there
FRICTION_MARGIN = 0.15
# a foot carries weight above this normal force (N); a grazing touch's ratio is noise
LOADED_FOOT_N = 10.0


@dataclass
class RewardInputs:
    mode: str
    command: np.ndarray        # (B, 3) vx, vy (heading frame, m/s), yaw rate (rad/s)
    vel_heading: np.ndarray    # (B, 3) base linear velocity in the heading frame
    yaw_rate: np.ndarray       # (B,) world-z angular velocity
    vel_up: np.ndarray         # (B,) base linear velocity along the mode's up body axis
    ang_vel_tilt: np.ndarray   # (B, 2) world x, y angular velocity (tipping rates)
    action: np.ndarray         # (B, 12)
    prev_action: np.ndarray    # (B, 12)
    q_dev: np.ndarray          # (B, 12) q - q_default
    up_cos: np.ndarray         # (B,) cos(mode up axis, world z)
    base_height: np.ndarray    # (B,) above the ground
    target_height: float
    feet_force: np.ndarray     # (B, 4) normal force (N)
    feet_contact: np.ndarray   # (B, 4) bool
    first_contact: np.ndarray  # (B, 4) bool, touched down this step
    air_time: np.ndarray       # (B, 4) seconds in the air before this step's touchdown
    swing_peak: np.ndarray | None  # (B, 4) highest foot centre above the ground in the swing before this step
    touchdown_speed: np.ndarray | None  # (B, 4) each foot's horizontal speed over the last control step (m/s)
    lifted: np.ndarray         # (4,) feet that must stay up in this mode
    collisions: np.ndarray     # (B,) thigh / calf ground contacts
    shin_clearance: np.ndarray | None  # (B, 4) least height of each calf capsule above the ground (m)
    friction_ratio: np.ndarray | None  # (B, 4) |tangential| / normal force of each loaded foot in the
                                       # mode's stance, else 0
    theta: np.ndarray          # (B,) VHIP angle (eq. 10)
    pendulum_length: np.ndarray  # (B,) |CoM - CoP|
    handle: np.ndarray         # (B,) cart-table handle |c_xy| (eq. 12)
    gravity_body: np.ndarray   # (B, 3) unit gravity direction in the base frame
    prev_roll_potential: np.ndarray  # (B,) roll_potential one control step earlier
    fell: np.ndarray           # (B,) bool, the episode ends in a fall this step (not a timeout)
    tracking_sigma: float | None = None  # the linear tracking width; None: the mode's (TRACKING_SIGMA)


def _moving(s: RewardInputs) -> np.ndarray:
    return np.linalg.norm(s.command[:, :2], axis=1) > 0.1


# r1: command tracking -------------------------------------------------------------------
# Gated by the orientation term, or walking on four legs collects the tracking reward in a
# bipedal mode and the policy never rears up (docs/decisions.md, "Tracking gated on standing").
def tracking_lin_vel(s):
    err = ((s.command[:, :2] - s.vel_heading[:, :2]) ** 2).sum(axis=1)
    sigma = s.tracking_sigma if s.tracking_sigma is not None else TRACKING_SIGMA[s.mode]
    return np.exp(-err / sigma) * orientation(s)


def tracking_ang_vel(s):
    return np.exp(-((s.command[:, 2] - s.yaw_rate) ** 2) / 0.25) * orientation(s)


# r2: collision avoidance ------------------------------------------------------------------
def collision(s):
    return s.collisions.astype(float)


def shin_clearance(s):
    """Squared hinge on each shin's nearness to the ground: a blind robot cannot see the bump
    beside a planted foot, so it pays to keep its shins high (docs/decisions.md, "Shin clearance")."""
    near = np.clip(1.0 - s.shin_clearance / SHIN_CLEARANCE_M, 0.0, 1.0)
    return (near ** 2).sum(axis=1)


def friction_demand(s):
    """Hinge on each loaded foot's tangential-to-normal force ratio above FRICTION_MARGIN, standing
    in the mode's stance: two legs can hold the same weight without pushing apart, and a push that
    needs friction of 0.3 slips on a floor of 0.25, which a blind robot cannot see
    (docs/decisions.md, "The cone stage")."""
    return np.clip(s.friction_ratio - FRICTION_MARGIN, 0.0, None).sum(axis=1)


# r3: smoothness -----------------------------------------------------------------------------
def lin_vel_up(s):
    """v_x^2 of the paper: velocity along the vertical body axis (bouncing)."""
    return s.vel_up ** 2


def ang_vel_tilt(s):
    """|w_yz|^2 of the paper: angular velocity that tips the up axis."""
    return (s.ang_vel_tilt ** 2).sum(axis=1)


def action_rate(s):
    return ((s.action - s.prev_action) ** 2).sum(axis=1)


# Authors: front hips 0.05, rear hips 0.15, thighs and calves 0.05 (relative to 0.05 -> 1, 3, 1).
_POSE_WEIGHTS = np.array([1, 1, 1, 1, 1, 1, 3, 1, 1, 3, 1, 1], dtype=float)


def joint_deviation(s):
    """sum_j |q_j - q_default_j|, rear hips weighted x3 as in the authors' code."""
    return (np.abs(s.q_dev) * _POSE_WEIGHTS).sum(axis=1)


# r4: bipedal encouragement ------------------------------------------------------------------
def orientation(s):
    """|G_xy|^2 of the paper made one-sided: ((1 + cos)/2)^2 is 1 with the mode's up axis
    vertical and 0 upside down.  The authors' 1 - g_z^2 also rewards lying on the side."""
    return (0.5 * (1.0 + s.up_cos)) ** 2


def lifted_foot_force(s):
    """Normal force on feet that must stay up (N): ||F_FR|| + ||F_FL|| in hind mode."""
    return (s.feet_force * s.lifted).sum(axis=1)


def feet_air_time(s):
    """sum_f (t_air,f - target) at touchdown of the stance feet, only while a speed is commanded."""
    stance = ~s.lifted
    gain = ((s.air_time - AIR_TIME_TARGET[s.mode]) * s.first_contact * stance).sum(axis=1)
    return gain * _moving(s)


def swing_height(s):
    """Squared shortfall of each swing's peak below SWING_HEIGHT_M, at the stance feet's
    touchdown while a speed is commanded: one-sided, unlike Playground's `feet_height`, so a
    higher step over a bump costs nothing."""
    short = np.clip(1.0 - s.swing_peak / SWING_HEIGHT_M, 0.0, 1.0)
    return ((short ** 2) * s.first_contact * ~s.lifted).sum(axis=1) * _moving(s)


def touchdown_speed(s):
    """Each stance foot's squared horizontal speed as it touches down, while a speed is commanded:
    a foot still swinging forward as it comes down meets a bump's face, and the calf just above it
    touches (docs/decisions.md, "The quad touchdown stage")."""
    return ((s.touchdown_speed ** 2) * s.first_contact * ~s.lifted).sum(axis=1) * _moving(s)


def base_height(s):
    return (s.base_height - s.target_height) ** 2


def standing_tall(s):
    """exp(-((h - h*) / 0.1)^2): a positive pull to the target height, where the authors' squared
    penalty is too small to make a kneeling Go1 stand (docs/decisions.md, "Standing tall")."""
    return np.exp(-(((s.base_height - s.target_height) / 0.1) ** 2))


def single_support(s):
    """Bipedal stepping bonus, since walking on two legs has to pay (docs/decisions.md, "Making
    bipedal stepping pay"): exactly one stance foot on the ground while a speed is commanded and
    the robot is upright."""
    stance = ~s.lifted
    on_ground = (s.feet_contact & stance).sum(axis=1)
    return ((on_ground == 1) & _moving(s) & (s.up_cos > STAND_COS)).astype(float)


# r5: stability (CoM-CoP) ---------------------------------------------------------------------
def vhip_angle(s):
    """|theta|^2 (eq. 10)."""
    return s.theta ** 2


def vhip_acceleration(s):
    """theta_ddot^2 / g^2 from eq. 11: sin^2(theta) / L^2 (authors' form, g folded into the scale)."""
    return np.sin(s.theta) ** 2 / np.maximum(s.pendulum_length, 0.05) ** 2


def cart_table_handle(s):
    """|c_xy| (eq. 12)."""
    return s.handle


# Shaping (not clipped, not scaled by dt) ------------------------------------------------------
# Getting up from a side or the back earns nothing in the terms above (the roll is clipped to 0),
# so a potential-based term (Ng et al. 1999) pays the roll itself; opt-in, tumbler train
# --righting W (docs/decisions.md, "Righting shaping").
def roll_potential(gravity_body: np.ndarray) -> np.ndarray:
    """phi in [-1, 0], from the gravity direction g in the base frame: -(1 - cos roll) / 2 scaled
    by |g_yz|, i.e. (-g_z - |g_yz|) / 2.  0 belly-down at any pitch (on four feet or reared up on
    two), -1/2 on a side, -1 on the back."""
    gy, gz = gravity_body[:, 1], gravity_body[:, 2]
    return 0.5 * (-gz - np.hypot(gy, gz))


def righting(s):
    """phi(s') - phi(s): the roll back towards belly-down made this step."""
    return roll_potential(s.gravity_body) - s.prev_roll_potential


def termination(s):
    """1 on the step an episode ends in a fall; a timeout is not one."""
    return s.fell.astype(float)


# added after the positive-only clip and not scaled by dt: a potential difference is already per
# step, and a penalty on the last step would be clipped away (legged_gym adds its termination
# term after the clip too)
SHAPING = ("righting", "termination")

TERMS = {f.__name__: f for f in (
    tracking_lin_vel, tracking_ang_vel, collision, shin_clearance, friction_demand, lin_vel_up, ang_vel_tilt,
    action_rate, joint_deviation, orientation, lifted_foot_force, feet_air_time, swing_height, touchdown_speed,
    base_height, standing_tall, single_support, vhip_angle, vhip_acceleration, cart_table_handle, righting,
    termination)}

GROUPS = {
    "r1": ("tracking_lin_vel", "tracking_ang_vel"),
    "r2": ("collision", "shin_clearance", "friction_demand"),
    "r3": ("lin_vel_up", "ang_vel_tilt", "action_rate", "joint_deviation"),
    "r4": ("orientation", "lifted_foot_force", "feet_air_time", "swing_height", "touchdown_speed", "base_height",
           "standing_tall", "single_support", "righting", "termination"),
    "r5": ("vhip_angle", "vhip_acceleration", "cart_table_handle"),
}

# The rear-leg scales of the TumblerNet authors' code (theirs in brackets), with these departures:
#  - tracking_lin_vel 2.0 (1.0), single_support 0.3 (new): bipedal walking must outweigh the risk
#    of stepping (docs/decisions.md, "Making bipedal stepping pay").
#  - orientation 2.0 (0.8), one-sided, the authors' extra g_z^2 term folded in, and
#    lifted_foot_force -0.01 per N (-0.03 each + -0.03 sum): at the authors' weights standing on
#    four legs clipped the reward to 0 (docs/decisions.md, "Orientation and lifted-foot force").
#  - collision -2.0 (-1.0): kneeling on the shins must cost more than it steadies.
#  - standing_tall 1.0: new (see the function; docs/decisions.md, "Standing tall").
#  - base_height -2.0 (-0.5): in metres the authors' weight barely pulls, and a stronger pull helps
#    the robot rear up in fewer samples (docs/decisions.md, "Base-height scale").
_BIPED = {
    "tracking_lin_vel": 2.0, "tracking_ang_vel": 0.6,
    "collision": -2.0,
    "lin_vel_up": -2.0, "ang_vel_tilt": -0.05, "action_rate": -0.02, "joint_deviation": -0.05,
    "orientation": 2.0, "lifted_foot_force": -0.01, "feet_air_time": 1.0, "base_height": -2.0,
    "single_support": 0.3, "standing_tall": 1.0,
    "vhip_angle": -0.1, "vhip_acceleration": -1e-4, "cart_table_handle": -0.1,
}
# Quadrupedal: the same rewards without the lifting terms (paper, "Transition between ...").
_QUAD = {**{k: v for k, v in _BIPED.items() if k not in ("lifted_foot_force", "single_support", "standing_tall")},
         "tracking_lin_vel": 1.0, "tracking_ang_vel": 0.5, "base_height": -2.0, "lin_vel_up": -2.0}

SCALES = {"hind": dict(_BIPED), "front": dict(_BIPED), "quad": _QUAD}


def scales_for(mode: str, ablation: str = "none", righting_weight: float = 0.0, shin_weight: float = 0.0,
               swing_weight: float = 0.0, fall_weight: float = 0.0, friction_weight: float = 0.0,
               touchdown_weight: float = 0.0) -> dict:
    """The mode's table, with a reward group dropped for the ablations no-r3 / no-r5, and the
    righting shaping and the shin-clearance, swing-height, touchdown-speed, fall and friction-demand
    penalties added at their weights (opt-in, so the tables stay the ones the recipes' earlier stages
    trained with)."""
    table = dict(SCALES[mode])
    for name, weight in (("righting", righting_weight), ("shin clearance", shin_weight),
                         ("swing height", swing_weight), ("fall", fall_weight), ("friction demand", friction_weight),
                         ("touchdown speed", touchdown_weight)):
        if weight < 0:
            raise ValueError(f"{name} weight must be >= 0, got {weight}")
    if righting_weight > 0:
        table["righting"] = righting_weight
    if shin_weight > 0:
        table["shin_clearance"] = -shin_weight
    if swing_weight > 0:
        table["swing_height"] = -swing_weight
    if fall_weight > 0:
        table["termination"] = -fall_weight
    if friction_weight > 0:
        table["friction_demand"] = -friction_weight
    if touchdown_weight > 0:
        table["touchdown_speed"] = -touchdown_weight
    if ablation in ("no-r3", "no-r5"):
        for term in GROUPS[ablation[3:]]:
            table.pop(term, None)
    elif ablation not in ("none", "vanilla"):
        raise ValueError(f"unknown ablation {ablation!r}; choose none, vanilla, no-r3, no-r5")
    return table


def total_reward(s: RewardInputs, scales: dict, dt: float) -> tuple[np.ndarray, dict]:
    """sum_i w_i r_i * dt, clipped at 0, plus the SHAPING terms w_k F_k, per step and unclipped;
    also each term's mean contribution for logging."""
    total = np.zeros(s.command.shape[0])
    shaping = np.zeros_like(total)
    parts = {}
    for name, w in scales.items():
        if name in SHAPING:
            r = w * TERMS[name](s)
            shaping += r
        else:
            r = w * TERMS[name](s) * dt
            total += r
        parts[name] = float(r.mean())
    return np.clip(total, 0.0, None) + shaping, parts
