"""Grounds the robot can stand on.  Every ground geom is named "floor" and has priority over the
robot's geoms, so its friction alone decides contact friction (domain randomisation sets it)."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

TERRAINS = ("plane", "slope", "uneven4", "uneven8", "soft")
HFIELD_SIZE_M = 12.0      # half extent of the uneven patch (m)
HFIELD_SPACING_M = 0.1    # one random height every 10 cm


@dataclass(frozen=True)
class TerrainSpec:
    """kind: plane | slope | uneven | soft; slope_deg for slopes, amplitude_m for uneven."""
    kind: str
    slope_deg: float = 0.0
    amplitude_m: float = 0.0
    seed: int = 0


def parse_terrain(name: str, seed: int = 0) -> TerrainSpec:
    """'plane', 'soft', 'slope' (20 deg), 'slopeN' (N deg), 'uneven4' / 'uneven8' / 'unevenN' (+-N cm)."""
    if name == "plane" or name == "soft":
        return TerrainSpec(name, seed=seed)
    if name.startswith("slope"):
        deg = float(name[5:] or 20.0)
        if not -45.0 <= deg <= 45.0:
            raise ValueError(f"slope angle {deg} deg is outside [-45, 45]")
        return TerrainSpec("slope", slope_deg=deg, seed=seed)
    if name.startswith("uneven") and name[6:].replace(".", "", 1).isdigit():
        cm = float(name[6:])
        if not 0.0 < cm <= 20.0:
            raise ValueError(f"uneven amplitude {cm} cm is outside (0, 20]")
        return TerrainSpec("uneven", amplitude_m=cm / 100.0, seed=seed)
    raise ValueError(f"unknown terrain {name!r}; choose from plane, slope, slopeN, uneven4, uneven8, unevenN, soft")


def add_ground(spec: mujoco.MjSpec, terrain: TerrainSpec) -> None:
    """Add the ground geom (and a heightfield asset for uneven ground) to an MjSpec."""
    world = spec.worldbody
    common = dict(name="floor", contype=1, conaffinity=2, priority=1, condim=3,
                  friction=[1.0, 0.005, 0.0001], rgba=[0.55, 0.6, 0.55, 1])
    if terrain.kind in ("plane", "soft"):
        g = world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **common)
        if terrain.kind == "soft":
            # Soft ground: a slow, under-damped contact (40 ms time constant, low impedance at
            # zero penetration) lets the feet sink ~1-2 cm like a mat or sand.
            g.solref = [0.04, 0.7]
            g.solimp = [0.5, 0.95, 0.03, 0.5, 2]
    elif terrain.kind == "slope":
        a = np.deg2rad(terrain.slope_deg)
        # Rotate the plane about y so that the ground rises along +x (uphill straight ahead).
        g = world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **common)
        g.quat = [np.cos(-a / 2), 0.0, np.sin(-a / 2), 0.0]
    elif terrain.kind == "uneven":
        n = int(2 * HFIELD_SIZE_M / HFIELD_SPACING_M) + 1
        rng = np.random.default_rng(terrain.seed)
        heights = rng.uniform(0.0, 1.0, size=(n, n))
        spec.add_hfield(name="uneven", size=[HFIELD_SIZE_M, HFIELD_SIZE_M, 2 * terrain.amplitude_m, 0.1],
                        nrow=n, ncol=n, userdata=heights.ravel().tolist())
        g = world.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="uneven",
                           pos=[0, 0, -terrain.amplitude_m], **common)
        # a flat apron beyond the patch so agents that walk off it do not fall into the void
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, -terrain.amplitude_m],
                       **{**common, "name": "floor_apron"})
    else:
        raise ValueError(f"unknown terrain kind {terrain.kind!r}")


class GroundHeight:
    """Vectorised ground height h(x, y) for resets and foot clearance (matches add_ground)."""

    def __init__(self, terrain: TerrainSpec, model: mujoco.MjModel | None = None):
        self.terrain = terrain
        self._grid = None
        if terrain.kind == "uneven":
            assert model is not None, "uneven ground needs the compiled model"
            hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "uneven")
            nrow, ncol = model.hfield_nrow[hid], model.hfield_ncol[hid]
            adr = model.hfield_adr[hid]
            data = model.hfield_data[adr: adr + nrow * ncol].reshape(nrow, ncol)
            self._grid = data * model.hfield_size[hid, 2] - terrain.amplitude_m
            self._n = nrow

    def normal(self, x: np.ndarray, y: np.ndarray, span: float = 0.15) -> np.ndarray:
        """(..., 3) unit ground normals, by central differences over +-span (about half the Go1's
        footprint, so bumps smaller than the robot do not tilt it); exact on slopes."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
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
        u = (np.clip(x, -HFIELD_SIZE_M, HFIELD_SIZE_M) + HFIELD_SIZE_M) / HFIELD_SPACING_M
        v = (np.clip(y, -HFIELD_SIZE_M, HFIELD_SIZE_M) + HFIELD_SIZE_M) / HFIELD_SPACING_M
        i0 = np.clip(np.floor(u).astype(int), 0, self._n - 2)
        j0 = np.clip(np.floor(v).astype(int), 0, self._n - 2)
        fu, fv = u - i0, v - j0
        g = self._grid
        h = (g[j0, i0] * (1 - fu) * (1 - fv) + g[j0, i0 + 1] * fu * (1 - fv)
             + g[j0 + 1, i0] * (1 - fu) * fv + g[j0 + 1, i0 + 1] * fu * fv)
        inside = (np.abs(x) <= HFIELD_SIZE_M) & (np.abs(y) <= HFIELD_SIZE_M)
        return np.where(inside, h, -self.terrain.amplitude_m)
