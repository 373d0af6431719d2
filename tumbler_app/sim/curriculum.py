"""The terrain curriculum on the mixed training ground (robot/terrain.py MixedLayout), after
legged_gym's: each env keeps a tile type for the run and a difficulty level; an env whose episode
ran to its timeout moves one level up, one that fell moves one level down (with keep_after, only
one that fell before that share of its episode), and an env that passes the top level is sent
to a random level so the hardest tiles never empty out (Rudin et al. 2022, "Learning to Walk in
Minutes Using Massively Parallel Deep RL", sec. 3.1).

Soft tiles are flat: their softness is the contact of that env's own model (one MjModel per env),
set here from the level, since a heightfield has one contact setting for all its cells.  It runs
from MuJoCo's default contact at the lowest level to the app's soft ground and a little past it at
the top, so the curriculum has an easy end to start from."""
from __future__ import annotations

import numpy as np

from ..robot import names
from ..robot.terrain import MIXED, SOFT_SOLIMP, MixedLayout

# contact at the lowest and highest soft level: MuJoCo's default, and a 50 ms under-damped contact
# with the soft ground's impedance (robot/terrain.py SOFT_SOLIMP)
SOFT_LEVEL_SOLREF = ((0.02, 1.0), (0.05, 0.7))
SOFT_LEVEL_SOLIMP = ((0.9, 0.95, 0.001, 0.5, 2), SOFT_SOLIMP)
START_SPREAD_M = 0.5              # starts land within +-0.5 m of the tile centre (the slope tiles' platform)
# on slope tiles most starts land on the slope itself: the paper suite's slope20 rears up on the
# incline, where hind-robust.pt had never started (docs/decisions.md, "Slope starts")
SLOPE_START_SPREAD_M = 1.5


# envs per tile type, in MIXED.types order: uneven tiles twice as often as the others, since the
# paper's comparison is on uneven ground
TILE_WEIGHTS = tuple(2 if t == "uneven" else 1 for t in MIXED.types)


class TerrainCurriculum:
    def __init__(self, num_envs: int, rng: np.random.Generator, max_init_level: int,
                 layout: MixedLayout = MIXED, keep_after: float | None = None,
                 tile_weights: tuple | None = None):
        self.layout, self.rng = layout, rng
        # a fall after this share of the episode keeps the level (None: every fall lowers it);
        # legged_gym lowers a level on distance walked, so a robot that falls late still rises
        self.keep_after = keep_after
        pattern = np.repeat(np.arange(len(layout.types)), tile_weights or TILE_WEIGHTS)
        self.kind = pattern[np.arange(num_envs) % len(pattern)]
        self.level = rng.integers(0, min(max_init_level, layout.levels - 1) + 1, num_envs)
        self.soft = self.kind == layout.types.index("soft")

    def update(self, rows: np.ndarray, survived: np.ndarray, fell: np.ndarray,
               progress: np.ndarray | None = None) -> None:
        """One level up for rows that survived their episode, one down for rows that fell (before
        keep_after of it, where set; progress: the share of the episode each row had run)."""
        if self.keep_after is not None and progress is not None:
            fell = fell & (progress < self.keep_after)
        level = self.level[rows] + survived.astype(int) - fell.astype(int)
        top = level >= self.layout.levels
        level[top] = self.rng.integers(0, self.layout.levels, int(top.sum()))
        self.level[rows] = np.clip(level, 0, self.layout.levels - 1)

    def start_xy(self, rows: np.ndarray) -> np.ndarray:
        centre = self.layout.tile_centre(self.level[rows], self.kind[rows]).reshape(-1, 2)
        sloped = np.isin(self.kind[rows], [self.layout.types.index(t) for t in ("slope_up", "slope_down")])
        spread = np.where(sloped, SLOPE_START_SPREAD_M, START_SPREAD_M)[:, None]
        return centre + self.rng.uniform(-1.0, 1.0, (len(rows), 2)) * spread

    def contact(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground (solref (k, 2), solimp (k, 5)) of rows: MuJoCo's default off soft tiles."""
        f = np.where(self.soft[rows], self.layout.fraction(self.level[rows]), 0.0)[:, None]
        (ref0, ref1), (imp0, imp1) = np.asarray(SOFT_LEVEL_SOLREF), np.asarray(SOFT_LEVEL_SOLIMP)
        return ref0 + f * (ref1 - ref0), imp0 + f * (imp1 - imp0)

    def timeconst(self, rows: np.ndarray) -> np.ndarray:
        return self.contact(rows)[0][:, 0]

    def apply(self, models: list, rows: np.ndarray) -> None:
        """Write the soft tiles' contact into the models of rows (called at their reset)."""
        floor = None
        for i, solref, solimp in zip(rows, *self.contact(rows)):
            if not self.soft[i]:
                continue
            m = models[i]
            if floor is None:
                floor = [g for g in range(m.ngeom) if m.geom(g).name.startswith(names.GROUND)]
            m.geom_solref[floor] = solref
            m.geom_solimp[floor] = solimp

    def privileged(self) -> np.ndarray:
        """(N, 2) for the critic: level fraction, contact time constant in units of 20 ms."""
        rows = np.arange(len(self.level))
        return np.stack([self.layout.fraction(self.level), self.timeconst(rows) / 0.02], axis=1)

    def mean_level(self) -> float:
        return float(self.level.mean())

    def mean_levels(self) -> dict:
        """Mean level per tile type: the overall mean hides a type whose level stalls."""
        return {t: float(self.level[self.kind == k].mean()) for k, t in enumerate(self.layout.types)
                if (self.kind == k).any()}

    def state(self) -> dict:
        return {"level": self.level.copy(), "kind": self.kind.copy()}

    def load(self, state: dict) -> None:
        level, kind = np.asarray(state["level"]), np.asarray(state["kind"])
        if level.shape != self.level.shape:
            raise ValueError(f"curriculum state is for {level.shape[0]} envs, this run has {self.level.shape[0]}")
        self.level[:], self.kind[:] = level, kind
        self.soft = self.kind == self.layout.types.index("soft")
