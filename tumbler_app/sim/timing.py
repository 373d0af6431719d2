"""The simulation's clock and its sanity limit, in a module without torch so the app can read
them cheaply: one control step (50 Hz) is SUBSTEPS physics steps of 5 ms, as the authors run."""
CONTROL_DT = 0.02
SUBSTEPS = 4
MAX_QVEL = 100.0          # beyond this (rad/s or m/s) the physics has gone unstable
