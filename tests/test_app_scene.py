"""The browser scene is built from the MjModel itself: every visible robot geom becomes a mesh,
every terrain gets a ground, and a frame poses without errors (constant default-pose control)."""
import mujoco
import numpy as np
import pytest

from tumbler_app.app.geometry import heightfield_mesh, robot_meshes
from tumbler_app.robot import RobotIndex, TERRAINS, build_model, names


def test_every_visible_robot_geom_has_a_mesh():
    model = build_model("plane")
    meshes = robot_meshes(model)
    robot_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    assert len(meshes) == len(robot_geoms)
    for mesh in meshes:
        assert mesh.vertices.ndim == 2 and mesh.vertices.shape[1] == 3 and len(mesh.faces) > 0
        assert mesh.faces.max() < len(mesh.vertices)


def test_capsule_mesh_spans_the_geom():
    model = build_model("plane")
    thigh = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "FL_thigh")
    mesh = next(m for m in robot_meshes(model) if m.name.startswith("FL_thigh"))
    radius, half = model.geom_size[thigh][:2]
    extent = mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)
    np.testing.assert_allclose(extent, [2 * radius, 2 * radius, 2 * (half + radius)], rtol=0.05)


def test_heightfield_mesh_matches_mujoco_heights():
    model = build_model("uneven8")
    hid = 0
    vertices, faces = heightfield_mesh(model, hid)
    nrow, ncol = model.hfield_nrow[hid], model.hfield_ncol[hid]
    assert vertices.shape == (nrow * ncol, 3) and faces.shape == (2 * (nrow - 1) * (ncol - 1), 3)
    top = model.hfield_size[hid, 2]
    assert vertices[:, 2].min() >= -1e-6 and vertices[:, 2].max() <= top + 1e-6


@pytest.fixture(scope="module")
def server():
    import viser

    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


@pytest.mark.parametrize("terrain", TERRAINS)
def test_scene_builds_and_poses_on_every_terrain(server, terrain):
    from tumbler_app.app.scene import BalanceMarkers, RobotScene

    model = build_model(terrain)
    data = mujoco.MjData(model)
    index = RobotIndex.of(model)
    data.qpos[index.qpos_adr] = names.DEFAULT_POSE
    data.ctrl[index.actuator_ids] = names.DEFAULT_POSE
    scene = RobotScene(server, model)
    mujoco.mj_step(model, data, 20)
    com = data.subtree_com[1].copy()
    nan = np.full(3, np.nan)
    with server.atomic():
        scene.update(data, BalanceMarkers(True, com, com - [0, 0, 0.3], [0, 0, 0.3], [0.01, 0, 0.3],
                                          np.zeros(3), np.zeros(3)))
        scene.update(data, BalanceMarkers(True, com, com - [0, 0, 0.3], [0, 0, 0.3], nan, np.zeros(3), nan))
        scene.update(data, BalanceMarkers(False, com, nan, nan, nan, nan, nan))   # airborne: markers hide
        scene.center_on(data.xpos[1][:2], 0.0)
    scene.set_see_through(False)
    scene.rebuild(build_model("plane"))
