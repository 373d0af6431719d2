"""Triangle meshes for the geoms of a compiled MjModel, so the browser draws exactly what MuJoCo
simulates.  Meshes are in the geom's own frame (MuJoCo conventions: cylinders and capsules along
local z, sizes as half extents); the scene places them under their body's frame."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

G = mujoco.mjtGeom


@dataclass(frozen=True)
class GeomMesh:
    """One drawable geom: triangles in the geom frame, its pose in the body frame, its colour."""
    name: str
    body_id: int
    vertices: np.ndarray   # (V, 3) float32
    faces: np.ndarray      # (F, 3) uint32
    pos: np.ndarray        # (3,) in the body frame
    wxyz: np.ndarray       # (4,) in the body frame
    rgb: tuple             # 0-255
    opacity: float


def geom_rgba(model: mujoco.MjModel, geom_id: int) -> np.ndarray:
    """A geom's colour: its material's when it has one (that is what MuJoCo renders)."""
    mat = model.geom_matid[geom_id]
    return model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom_id]


def primitive_mesh(geom_type: int, size: np.ndarray) -> trimesh.Trimesh | None:
    """Sphere, capsule, cylinder, box or ellipsoid with MuJoCo's size semantics; None otherwise."""
    if geom_type == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if geom_type == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    if geom_type == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=20)
    if geom_type == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if geom_type == G.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size[:3])
        return sphere
    return None


def robot_meshes(model: mujoco.MjModel) -> list[GeomMesh]:
    """Every visible geom attached to a moving body (the world body holds the ground)."""
    out = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        rgba = geom_rgba(model, g)
        if body == 0 or rgba[3] <= 0.0:
            continue
        mesh = primitive_mesh(int(model.geom_type[g]), model.geom_size[g])
        if mesh is None:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        out.append(GeomMesh(name=f"{name}_{g}", body_id=body,
                            vertices=np.asarray(mesh.vertices, dtype=np.float32),
                            faces=np.asarray(mesh.faces, dtype=np.uint32),
                            pos=model.geom_pos[g].copy(), wxyz=model.geom_quat[g].copy(),
                            rgb=tuple(int(c) for c in np.clip(rgba[:3] * 255, 0, 255)), opacity=float(rgba[3])))
    return out


def heightfield_mesh(model: mujoco.MjModel, hfield_id: int) -> tuple[np.ndarray, np.ndarray]:
    """The heightfield's surface as a triangle grid in the geom frame (MuJoCo layout: rows run
    along y from -size_y to +size_y, columns along x, height = data * size_z)."""
    nrow, ncol = int(model.hfield_nrow[hfield_id]), int(model.hfield_ncol[hfield_id])
    sx, sy, sz, _ = model.hfield_size[hfield_id]
    adr = int(model.hfield_adr[hfield_id])
    z = model.hfield_data[adr: adr + nrow * ncol].reshape(nrow, ncol) * sz
    x, y = np.meshgrid(np.linspace(-sx, sx, ncol), np.linspace(-sy, sy, nrow))
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    r, c = np.meshgrid(np.arange(nrow - 1), np.arange(ncol - 1), indexing="ij")
    a = (r * ncol + c).ravel()
    b, d, e = a + 1, a + ncol, a + ncol + 1
    faces = np.concatenate([np.stack([a, b, e], 1), np.stack([a, e, d], 1)]).astype(np.uint32)
    return vertices, faces
