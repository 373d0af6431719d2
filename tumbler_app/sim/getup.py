"""Getting up in a bipedal mode: a robot that lies fallen too long hands over to the quad policy,
which gets it onto four feet, and once it has stood there a moment the mode's own policy takes
back over and rears up again.  Vectorised over agents (the evaluator) and used with one agent
(the app), so both follow the same rule."""
from __future__ import annotations

import numpy as np

# Lying this long, the quad policy takes over.  hind.pt gets up by itself (docs/decisions.md), so
# it gets time to do so first; front.pt does not, so it hands over at once.
HANDOVER_AFTER_S = {"hind": 3.0, "front": 0.5}
ON_FOUR_FEET_S = 0.5       # the quad policy hands back after standing on four feet this long


class GetUpHandover:
    def __init__(self, n: int, mode: str, dt: float):
        self.after_s = HANDOVER_AFTER_S[mode]
        self.dt = dt
        self.helping = np.zeros(n, bool)        # the quad policy drives these agents
        self.lying_s = np.zeros(n)
        self.standing_s = np.zeros(n)

    def update(self, lying: np.ndarray, on_four_feet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance one control step.  lying: fallen and not on four feet; on_four_feet: upright on
        four loaded feet.  Returns (agents the quad policy takes now, agents handed back now)."""
        self.lying_s = np.where(lying & ~self.helping, self.lying_s + self.dt, 0.0)
        take = ~self.helping & (self.lying_s >= self.after_s)
        self.helping |= take
        self.standing_s = np.where(self.helping & on_four_feet, self.standing_s + self.dt, 0.0)
        give = self.helping & (self.standing_s >= ON_FOUR_FEET_S)
        self.helping &= ~give
        self.lying_s[take | give] = 0.0
        return take, give

    def reset(self, rows=slice(None)) -> None:
        self.helping[rows] = False
        self.lying_s[rows] = 0.0
        self.standing_s[rows] = 0.0
