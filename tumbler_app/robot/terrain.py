"""Grounds the robot can stand on.  Every ground geom is named "floor..." and has priority over the
robot's geoms, so its friction and contact softness alone decide the contact (domain
randomisation sets them per env).

Heightfield grounds are one numpy grid of heights (metres, rows along y, columns along x, 10 cm
apart), built here from a seed, so the MuJoCo geom and `GroundHeight` read the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

TERRAINS = ("plane", "slope", "uneven4", "uneven8", "rough4", "rough8", "hills", "soft", "mixed")
# half extent of a square heightfield patch (m): the paper suite walks 20 s at 0.8 m/s (16 m)
# from starts up to 2 m off centre, in any direction, and must stay on the patch all the way
HFIELD_SIZE_M = 20.0
HFIELD_SPACING_M = 0.1    # the heightfield's horizontal resolution
HFIELD_NAME = "ground"
HILLS_AMPLITUDE_M = 0.10
SOFT_SOLREF = (0.04, 0.7)             # 40 ms time constant: feet sink ~1-2 cm like a mat or sand
SOFT_SOLIMP = (0.5, 0.95, 0.03, 0.5, 2)
HEIGHTFIELD_KINDS = ("uneven", "rough", "hills", "mixed")


@dataclass(frozen=True)
class TerrainSpec:
    """kind: plane | slope | uneven | rough | hills | soft | mixed; slope_deg for slopes,
    amplitude_m for uneven, rough and hills; uneven_cm for mixed (the uneven tiles' amplitude at
    the lowest and the top level; None: MixedLayout's)."""
    kind: str
    slope_deg: float = 0.0
    amplitude_m: float = 0.0
    seed: int = 0
    uneven_cm: tuple | None = None


def _amplitude(name: str, prefix: str) -> float | None:
    rest = name[len(prefix):]
    if not name.startswith(prefix) or not rest.replace(".", "", 1).isdigit():
        return None
    cm = float(rest)
    if not 0.0 < cm <= 20.0:
        raise ValueError(f"{prefix} amplitude {cm} cm is outside (0, 20]")
    return cm / 100.0


def parse_terrain(name: str, seed: int = 0) -> TerrainSpec:
    """'plane', 'soft', 'slope' (20 deg), 'slopeN' (N deg), 'unevenN' (paper's uneven, +-N cm),
    'roughN' (a fresh height every 10 cm, +-N cm), 'hills' (+-10 cm), 'mixed' (training tiles)."""
    if name in ("plane", "soft", "mixed"):
        return TerrainSpec(name, seed=seed)
    if name == "hills":
        return TerrainSpec("hills", amplitude_m=HILLS_AMPLITUDE_M, seed=seed)
    if name.startswith("slope"):
        deg = float(name[5:] or 20.0)
        if not -45.0 <= deg <= 45.0:
            raise ValueError(f"slope angle {deg} deg is outside [-45, 45]")
        return TerrainSpec("slope", slope_deg=deg, seed=seed)
    for kind in ("uneven", "rough"):
        amplitude = _amplitude(name, kind)
        if amplitude is not None:
            return TerrainSpec(kind, amplitude_m=amplitude, seed=seed)
    raise ValueError(f"unknown terrain {name!r}; choose from plane, slope, slopeN, uneven4, uneven8, unevenN, "
                     f"rough4, rough8, roughN, hills, soft, mixed")


# ---------------------------------------------------------------- height grids
def paper_uneven(shape: tuple, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """legged_gym's random_uniform_terrain, as the TumblerNet authors' code calls it for its
    "uneven trimesh": heights drawn uniformly from [-A, A] in 5 mm steps on a 0.2 m grid, then
    linearly interpolated onto the 0.1 m heightfield."""
    levels = np.arange(-amplitude, amplitude + 1e-9, 0.005)
    coarse = rng.choice(levels, size=((shape[0] + 1) // 2 + 1, (shape[1] + 1) // 2 + 1))
    return _upsample(coarse, 2, shape)


def rough(shape: tuple, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """A fresh height U(-A, A) every 10 cm, no smoothing (this project's first "uneven")."""
    return rng.uniform(-amplitude, amplitude, size=shape)


def hills(shape: tuple, amplitude: float, rng: np.random.Generator, spacing_m: float = HFIELD_SPACING_M) -> np.ndarray:
    """Smooth value noise: two octaves of random lattice heights 2 m and 1 m apart, blended with
    smoothstep, scaled so the largest height is +-amplitude."""
    total = np.zeros(shape)
    for lattice_m, weight in ((2.0, 1.0), (1.0, 0.4)):
        step = int(round(lattice_m / spacing_m))
        coarse = rng.uniform(-1.0, 1.0, size=(shape[0] // step + 2, shape[1] // step + 2))
        total += weight * _upsample(coarse, step, shape, smooth=True)
    return total * amplitude / max(np.abs(total).max(), 1e-9)


def _upsample(coarse: np.ndarray, factor: int, shape: tuple, smooth: bool = False) -> np.ndarray:
    """Bilinear (or smoothstep) interpolation of a coarse grid onto one `factor` times finer."""
    v = np.arange(shape[0]) / factor
    u = np.arange(shape[1]) / factor
    i0, j0 = np.floor(v).astype(int), np.floor(u).astype(int)
    fv, fu = v - i0, u - j0
    if smooth:
        fv, fu = fv * fv * (3 - 2 * fv), fu * fu * (3 - 2 * fu)
    fv, fu = fv[:, None], fu[None, :]
    c = coarse
    return (c[i0][:, j0] * (1 - fv) * (1 - fu) + c[i0][:, j0 + 1] * (1 - fv) * fu
            + c[i0 + 1][:, j0] * fv * (1 - fu) + c[i0 + 1][:, j0 + 1] * fv * fu)


# ---------------------------------------------------------------- the training ground
@dataclass(frozen=True)
class MixedLayout:
    """legged_gym-style tiles: one row of tiles per difficulty level (along x), one column per
    tile type (along y).  Every tile is `tile_m` square; the robot starts on its centre."""
    levels: int = 10
    tile_m: float = 5.0
    types: tuple = ("flat", "soft", "uneven", "slope_up", "slope_down", "hills")
    uneven_cm: tuple = (1.0, 8.0)       # amplitude at the lowest and the highest level
    slope_deg: tuple = (0.0, 20.0)
    hills_cm: tuple = (2.0, 10.0)
    platform_m: float = 1.0             # the flat top (or bottom) of a slope tile

    @property
    def half_extent(self) -> tuple:
        """(x, y) half sizes of the whole ground."""
        return self.levels * self.tile_m / 2, len(self.types) * self.tile_m / 2

    def fraction(self, level) -> np.ndarray:
        return np.asarray(level, float) / max(self.levels - 1, 1)

    def tile_centre(self, level, kind) -> np.ndarray:
        """(k, 2) world xy of tile (level, type index)."""
        hx, hy = self.half_extent
        x = -hx + (np.asarray(level) + 0.5) * self.tile_m
        y = -hy + (np.asarray(kind) + 0.5) * self.tile_m
        return np.stack(np.broadcast_arrays(x, y), axis=-1)

    def heights(self, rng: np.random.Generator, spacing_m: float = HFIELD_SPACING_M) -> np.ndarray:
        n = int(round(self.tile_m / spacing_m))
        hx, hy = self.half_extent
        grid = np.zeros((int(round(2 * hy / spacing_m)) + 1, int(round(2 * hx / spacing_m)) + 1))
        c = (np.arange(n + 1) - n / 2) * spacing_m
        # distance to the tile's edge along the nearer axis (0 at the border, tile_m/2 at the centre)
        inset = self.tile_m / 2 - np.maximum(np.abs(c)[:, None], np.abs(c)[None, :])
        for level in range(self.levels):
            f = float(self.fraction(level))
            for k, kind in enumerate(self.types):
                tile = np.zeros((n + 1, n + 1))
                if kind == "uneven":
                    amplitude = (self.uneven_cm[0] + f * (self.uneven_cm[1] - self.uneven_cm[0])) / 100
                    tile = paper_uneven(tile.shape, amplitude, rng)
                elif kind in ("slope_up", "slope_down"):
                    rise = np.tan(np.deg2rad(self.slope_deg[0] + f * (self.slope_deg[1] - self.slope_deg[0])))
                    # a pyramid (the start walks downhill) or a pit (uphill), 0 at the tile border
                    tile = rise * np.minimum(inset, self.tile_m / 2 - self.platform_m / 2)
                    tile *= 1.0 if kind == "slope_up" else -1.0
                elif kind == "hills":
                    amplitude = (self.hills_cm[0] + f * (self.hills_cm[1] - self.hills_cm[0])) / 100
                    tile = hills(tile.shape, amplitude, rng, spacing_m)
                r0, c0 = k * n, level * n
                grid[r0:r0 + n + 1, c0:c0 + n + 1] = tile
        return grid


MIXED = MixedLayout()


def ground_grid(terrain: TerrainSpec) -> tuple[np.ndarray, float, float] | None:
    """(heights, half extent x, half extent y) of a heightfield ground; None for analytic ones."""
    rng = np.random.default_rng(terrain.seed)
    if terrain.kind == "mixed":
        layout = MIXED if terrain.uneven_cm is None else replace(MIXED, uneven_cm=tuple(terrain.uneven_cm))
        hx, hy = layout.half_extent
        return layout.heights(rng), hx, hy
    n = int(round(2 * HFIELD_SIZE_M / HFIELD_SPACING_M)) + 1
    if terrain.kind == "uneven":
        return paper_uneven((n, n), terrain.amplitude_m, rng), HFIELD_SIZE_M, HFIELD_SIZE_M
    if terrain.kind == "rough":
        return rough((n, n), terrain.amplitude_m, rng), HFIELD_SIZE_M, HFIELD_SIZE_M
    if terrain.kind == "hills":
        return hills((n, n), terrain.amplitude_m, rng), HFIELD_SIZE_M, HFIELD_SIZE_M
    return None


def apron_height(heights: np.ndarray) -> float:
    """The apron's top: the lowest height on the patch's border."""
    return float(min(heights[0].min(), heights[-1].min(), heights[:, 0].min(), heights[:, -1].min()))


def add_ground(spec: mujoco.MjSpec, terrain: TerrainSpec) -> None:
    """Add the ground geom (and the heightfield asset for heightfield grounds) to an MjSpec."""
    world = spec.worldbody
    common = dict(name="floor", contype=1, conaffinity=2, priority=1, condim=3,
                  friction=[1.0, 0.005, 0.0001], rgba=[0.55, 0.6, 0.55, 1])
    if terrain.kind in ("plane", "soft"):
        g = world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **common)
        if terrain.kind == "soft":
            # a slow, under-damped contact, low impedance at zero penetration
            g.solref, g.solimp = list(SOFT_SOLREF), list(SOFT_SOLIMP)
    elif terrain.kind == "slope":
        a = np.deg2rad(terrain.slope_deg)
        # Rotate the plane about y so that the ground rises along +x (uphill straight ahead).
        g = world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **common)
        g.quat = [np.cos(-a / 2), 0.0, np.sin(-a / 2), 0.0]
    elif terrain.kind in HEIGHTFIELD_KINDS:
        heights, hx, hy = ground_grid(terrain)
        low, span = float(heights.min()), max(float(np.ptp(heights)), 1e-3)
        nrow, ncol = heights.shape
        spec.add_hfield(name=HFIELD_NAME, size=[hx, hy, span, 0.1], nrow=nrow, ncol=ncol,
                        userdata=((heights - low) / span).ravel().tolist())
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=HFIELD_NAME, pos=[0, 0, low], **common)
        # a flat apron around the patch (four boxes, not a plane, which would cut through pits)
        # so agents that walk off it do not fall into the void
        top = apron_height(heights)
        for i, (x, y, sx, sy) in enumerate(((hx + 50, 0, 50, hy + 100), (-hx - 50, 0, 50, hy + 100),
                                            (0, hy + 50, hx, 50), (0, -hy - 50, hx, 50))):
            world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, 1.0], pos=[x, y, top - 1.0],
                           **{**common, "name": f"floor_apron{i}"})
    else:
        raise ValueError(f"unknown terrain kind {terrain.kind!r}")


# the ground-plane fit under a start: the Go1's footprint (feet at +-0.19 m, +-0.13 m) and a bump
# cell either side, on a 5 x 5 grid
FIT_SPAN = 0.4
_FIT_X, _FIT_Y = (a.ravel() for a in np.meshgrid(np.linspace(-1.0, 1.0, 5), np.linspace(-1.0, 1.0, 5)))


class GroundHeight:
    """Vectorised ground height h(x, y) for resets and foot clearance, read from the compiled
    heightfield itself so it is what MuJoCo collides with."""

    def __init__(self, terrain: TerrainSpec, model: mujoco.MjModel | None = None):
        self.terrain = terrain
        self._grid = None
        if terrain.kind in HEIGHTFIELD_KINDS:
            assert model is not None, "heightfield ground needs the compiled model"
            hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, HFIELD_NAME)
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
            nrow, ncol = model.hfield_nrow[hid], model.hfield_ncol[hid]
            adr = model.hfield_adr[hid]
            data = model.hfield_data[adr: adr + nrow * ncol].reshape(nrow, ncol)
            self._grid = data * model.hfield_size[hid, 2] + model.geom_pos[gid, 2]
            self._half = np.array(model.hfield_size[hid, :2], float)
            self._step = 2 * self._half / (np.array([ncol, nrow]) - 1)
            self._apron = apron_height(self._grid)

    def normal(self, x: np.ndarray, y: np.ndarray, span: float = 0.15) -> np.ndarray:
        """(..., 3) unit ground normals where a robot starts: on planes and slopes by central
        differences over +-span, exact; on heightfields the least-squares plane over a grid of
        FIT_SPAN either side, so bumps smaller than the robot do not tilt it (docs/decisions.md,
        "Starts on bumps stood tilted")."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self._grid is not None:
            h = self(x[..., None] + FIT_SPAN * _FIT_X, y[..., None] + FIT_SPAN * _FIT_Y)
            dhdx = (h * _FIT_X).sum(axis=-1) / (FIT_SPAN * (_FIT_X ** 2).sum())
            dhdy = (h * _FIT_Y).sum(axis=-1) / (FIT_SPAN * (_FIT_Y ** 2).sum())
        else:
            dhdx = (self(x + span, y) - self(x - span, y)) / (2 * span)
            dhdy = (self(x, y + span) - self(x, y - span)) / (2 * span)
        n = np.stack([-dhdx, -dhdy, np.ones_like(dhdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.terrain.kind == "slope":
            return np.tan(np.deg2rad(self.terrain.slope_deg)) * x
        if self._grid is None:
            return np.zeros(np.broadcast(x, y).shape)
        # bilinear interpolation on the heightfield grid (rows run along y, columns along x)
        hx, hy = self._half
        u = (np.clip(x, -hx, hx) + hx) / self._step[0]
        v = (np.clip(y, -hy, hy) + hy) / self._step[1]
        nrow, ncol = self._grid.shape
        i0 = np.clip(np.floor(u).astype(int), 0, ncol - 2)
        j0 = np.clip(np.floor(v).astype(int), 0, nrow - 2)
        fu, fv = u - i0, v - j0
        g = self._grid
        h = (g[j0, i0] * (1 - fu) * (1 - fv) + g[j0, i0 + 1] * fu * (1 - fv)
             + g[j0 + 1, i0] * (1 - fu) * fv + g[j0 + 1, i0 + 1] * fu * fv)
        inside = (np.abs(x) <= hx) & (np.abs(y) <= hy)
        return np.where(inside, h, self._apron)
