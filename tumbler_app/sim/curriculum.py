"""The terrain curriculum on the mixed training ground (robot/terrain.py MixedLayout), after
legged_gym's: each env keeps a tile type for the run and a difficulty level; an env whose episode
ran to its timeout moves one level up, one that fell moves one level down, and an env that passes
the top level is sent to a random level so the hardest tiles never empty out (Rudin et al. 2022,
"Learning to Walk in Minutes Using Massively Parallel Deep RL", sec. 3.1).

Soft tiles are flat: their softness is the contact of that env's own model (one MjModel per env),
set here from the level, since a heightfield has one contact setting for all its cells."""
from __future__ import annotations

import numpy as np

from ..robot import names
from ..robot.terrain import MIXED, SOFT_SOLIMP, MixedLayout

SOFT_TIMECONST = (0.02, 0.05)     # contact time constant at the lowest and highest soft level (s)
START_SPREAD_M = 0.5              # starts land within +-0.5 m of the tile centre (the slope tiles' platform)


class TerrainCurriculum:
    def __init__(self, num_envs: int, rng: np.random.Generator, max_init_level: int,
                 layout: MixedLayout = MIXED):
        self.layout, self.rng = layout, rng
        # uneven tiles twice as often as the others: the paper's comparison is on uneven ground
        pattern = np.repeat(np.arange(len(layout.types)), [2 if t == "uneven" else 1 for t in layout.types])
        self.kind = pattern[np.arange(num_envs) % len(pattern)]
        self.level = rng.integers(0, min(max_init_level, layout.levels - 1) + 1, num_envs)
        self.soft = self.kind == layout.types.index("soft")

    def update(self, rows: np.ndarray, survived: np.ndarray, fell: np.ndarray) -> None:
        """One level up for rows that survived their episode, one down for rows that fell."""
        level = self.level[rows] + survived.astype(int) - fell.astype(int)
        top = level >= self.layout.levels
        level[top] = self.rng.integers(0, self.layout.levels, int(top.sum()))
        self.level[rows] = np.clip(level, 0, self.layout.levels - 1)

    def start_xy(self, rows: np.ndarray) -> np.ndarray:
        centre = self.layout.tile_centre(self.level[rows], self.kind[rows]).reshape(-1, 2)
        return centre + self.rng.uniform(-START_SPREAD_M, START_SPREAD_M, (len(rows), 2))

    def timeconst(self, rows: np.ndarray) -> np.ndarray:
        """Ground contact time constant of rows: MuJoCo's default off soft tiles."""
        f = self.layout.fraction(self.level[rows])
        soft = SOFT_TIMECONST[0] + f * (SOFT_TIMECONST[1] - SOFT_TIMECONST[0])
        return np.where(self.soft[rows], soft, SOFT_TIMECONST[0])

    def apply(self, models: list, rows: np.ndarray) -> None:
        """Write the soft tiles' contact into the models of rows (called at their reset)."""
        floor = None
        for i, tc in zip(rows, self.timeconst(rows)):
            if not self.soft[i]:
                continue
            m = models[i]
            if floor is None:
                floor = [g for g in range(m.ngeom) if m.geom(g).name.startswith(names.GROUND)]
            m.geom_solref[floor] = (tc, 0.7)
            m.geom_solimp[floor] = SOFT_SOLIMP

    def privileged(self) -> np.ndarray:
        """(N, 2) for the critic: level fraction, contact time constant in units of 20 ms."""
        rows = np.arange(len(self.level))
        return np.stack([self.layout.fraction(self.level), self.timeconst(rows) / 0.02], axis=1)

    def mean_level(self) -> float:
        return float(self.level.mean())

    def state(self) -> dict:
        return {"level": self.level.copy(), "kind": self.kind.copy()}

    def load(self, state: dict) -> None:
        level, kind = np.asarray(state["level"]), np.asarray(state["kind"])
        if level.shape != self.level.shape:
            raise ValueError(f"curriculum state is for {level.shape[0]} envs, this run has {self.level.shape[0]}")
        self.level[:], self.kind[:] = level, kind
        self.soft = self.kind == self.layout.types.index("soft")
