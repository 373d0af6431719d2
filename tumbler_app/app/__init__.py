"""`tumbler serve`: the viser teleop server (see serve.py), the real-time loop (app.py), the
live simulation (simulation.py), the 3D scene (scene.py, geometry.py), the controls and readouts
(panel.py, readouts.py) and the Rerun recording (rerun_log.py)."""
from .serve import add_serve_args, run_serve

__all__ = ["add_serve_args", "run_serve"]
