"""Name tables for the Go1, in the one order used everywhere: legs FL, FR, RL, RR; per leg hip,
thigh, calf.  Any MJCF whose joints follow Unitree naming can be driven by the controller."""

LEGS = ("FL", "FR", "RL", "RR")
LEG_PARTS = ("hip", "thigh", "calf")
JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in LEG_PARTS)
FEET = tuple(f"{leg}_foot" for leg in LEGS)
HIPS = tuple(f"{leg}_hip" for leg in LEGS)
THIGHS = tuple(f"{leg}_thigh" for leg in LEGS)
CALVES = tuple(f"{leg}_calf" for leg in LEGS)
TRUNK = "trunk"
GROUND = "floor"

# Authors' default pose (rad): hips +0.1 left / -0.1 right, thighs 0.8 front / 1.0 rear, calves -1.5.
DEFAULT_POSE = (
    0.1, 0.8, -1.5,
    -0.1, 0.8, -1.5,
    0.1, 1.0, -1.5,
    -0.1, 1.0, -1.5,
)
# the bodies whose ground contact the model senses, in its sensor order (robot/model.py)
CONTACT_BODIES = (TRUNK, *HIPS, *THIGHS, *CALVES)
