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


@pytest.fixture
def server():
    """A fresh server per test: the scene checks below read every node under /world/ground."""
    import viser

    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def _ground_nodes(server) -> dict:
    """The nodes under /world/ground, by name (viser 1.1.1 keeps every live node in the scene API's
    name table; removing a group removes its descendants from it)."""
    return {name.rsplit("/", 1)[1]: handle for name, handle in server.scene._handle_from_node_name.items()
            if name.startswith("/world/ground/")}


@pytest.mark.parametrize("terrain", TERRAINS)
def test_scene_builds_and_poses_on_every_terrain(server, terrain):
    from tumbler_app.app.scene import VELOCITY_ARROW_SECONDS, BalanceMarkers, RobotScene

    model = build_model(terrain)
    data = mujoco.MjData(model)
    index = RobotIndex.of(model)
    data.qpos[index.qpos_adr] = names.DEFAULT_POSE
    data.ctrl[index.actuator_ids] = names.DEFAULT_POSE
    scene = RobotScene(server, model)
    # the ground: a grid on the flat terrains (sandy on soft ground), the heightfield elsewhere
    ground = _ground_nodes(server)
    if model.nhfield:
        assert set(ground) == {"hfield0"}
        assert len(ground["hfield0"].vertices) == model.hfield_nrow[0] * model.hfield_ncol[0]
    else:
        assert set(ground) == {"plane0"}
        assert tuple(ground["plane0"].plane_color) == ((196, 170, 120) if terrain == "soft" else
                                                        tuple(int(c * 255) for c in model.geom_rgba[0][:3]))
        np.testing.assert_allclose(ground["plane0"].wxyz, model.geom_quat[0])   # tilted with the slope
    mujoco.mj_step(model, data, 20)
    com = data.subtree_com[1].copy()
    nan = np.full(3, np.nan)
    cop, true, estimate, velocity = com - [0, 0, 0.3], np.array([0, 0, 0.3]), np.array([0.01, 0, 0.3]), \
        np.array([0.2, -0.1, 0.0])
    with server.atomic():
        scene.update(data, BalanceMarkers(True, com, cop, true, estimate, velocity, velocity * 2))
    # every body posed from MjData
    assert len(scene._body_frames) == model.nbody - 1
    for body, frame in scene._body_frames.items():
        np.testing.assert_allclose(frame.position, data.xpos[body], atol=1e-12)
        np.testing.assert_allclose(frame.wxyz, data.xquat[body], atol=1e-12)
    # all markers shown: CoP disc, truth and estimate arrows from the CoP, velocity arrows from the CoM
    assert scene._com.visible and scene._cop.visible and scene._com_estimate.visible
    np.testing.assert_allclose(scene._com.position, com)
    np.testing.assert_allclose(scene._cop.position, cop)
    np.testing.assert_allclose(scene._com_estimate.position, cop + estimate)
    np.testing.assert_allclose(scene._com_cop_arrows.points, [[cop, cop + true], [cop, cop + estimate]], atol=1e-6)
    s = VELOCITY_ARROW_SECONDS
    np.testing.assert_allclose(scene._velocity_arrows.points,
                               [[com, com + s * velocity], [com, com + 2 * s * velocity]], atol=1e-6)
    # no estimator: the truth arrows alone, no estimate marker
    with server.atomic():
        scene.update(data, BalanceMarkers(True, com, cop, true, nan, velocity, nan))
    assert not scene._com_estimate.visible and scene._cop.visible
    np.testing.assert_allclose(scene._com_cop_arrows.points, [[cop, cop + true]], atol=1e-6)
    np.testing.assert_allclose(scene._velocity_arrows.points, [[com, com + s * velocity]], atol=1e-6)
    # airborne (no CoP) and no velocity: only the CoM stays
    with server.atomic():
        scene.update(data, BalanceMarkers(False, com, nan, nan, nan, nan, nan))
    assert scene._com.visible
    assert not (scene._cop.visible or scene._com_cop_arrows.visible or scene._com_estimate.visible
                or scene._velocity_arrows.visible)
    # the world shifts so the robot stays at the origin (ground height, not the trunk's)
    scene.center_on(data.xpos[1][:2], 0.05)
    np.testing.assert_allclose(scene._world.position, [-data.xpos[1][0], -data.xpos[1][1], -0.05])
    # see-through bodies at 0.55 of their opacity; opaque again when switched off
    opaque = [(h, base) for h, base in scene._meshes if base >= 1.0]
    assert opaque and all(h.opacity == pytest.approx(0.55 * base) for h, base in opaque)
    scene.set_see_through(False)
    assert all(h.opacity is None for h, _ in opaque)
    # a terrain change swaps the ground and keeps one frame per body
    scene.rebuild(build_model("plane"))
    assert set(_ground_nodes(server)) == {"plane0"}
    assert len(scene._body_frames) == model.nbody - 1


def test_convex_hull_of_the_loaded_feet():
    from tumbler_app.app.scene import convex_hull_2d

    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.4]])          # one point inside
    assert sorted(convex_hull_2d(square).tolist()) == [0, 1, 2, 3]
    hull = convex_hull_2d(square)
    x, y = square[hull, 0], square[hull, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    assert area == pytest.approx(1.0)                                          # counter-clockwise
    assert convex_hull_2d(np.array([[0, 0], [1, 1], [2, 2]])).tolist() in ([0, 2], [2, 0])   # collinear: a segment
    assert convex_hull_2d(np.array([[3, 1], [0, 0]])).tolist() == [1, 0]
    assert convex_hull_2d(np.array([[3, 1]])).tolist() == [0]


def test_foot_force_arrows_support_polygon_and_cop_overlays(server):
    from tumbler_app.app.scene import FOOT_FORCE_M_PER_N, SUPPORT_RGB, BalanceMarkers, RobotScene

    model = build_model("plane")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = RobotScene(server, model)
    feet = np.array([[0.2, 0.15, 0.0], [0.2, -0.15, 0.0], [-0.2, 0.15, 0.01], [-0.2, -0.15, 0.0]])
    force = np.array([30.0, 45.0, 0.2, 40.0])                 # the third foot is barely touching: not loaded
    com, cop = np.array([0.0, 0.0, 0.3]), np.array([0.05, -0.02, 0.0])
    markers = BalanceMarkers(True, com, cop, com - cop, np.full(3, np.nan), np.zeros(3), np.full(3, np.nan),
                             feet_pos=feet, feet_force=force)
    scene.update(data, markers)
    assert not scene._foot_arrows.visible and not scene._support.visible and scene._cop.visible   # the defaults
    scene.show_foot_forces = scene.show_support = True
    scene.show_cop = False
    scene.update(data, markers)
    assert scene._foot_arrows.visible and scene._support.visible and not scene._cop.visible
    loaded = [0, 1, 3]
    expected = [[feet[i], feet[i] + [0.0, 0.0, FOOT_FORCE_M_PER_N * force[i]]] for i in loaded]
    np.testing.assert_allclose(scene._foot_arrows.points, expected, atol=1e-6)
    segments = np.asarray(scene._support.points)
    assert segments.shape == (3, 2, 3)                       # a triangle: three loaded feet
    assert np.asarray(scene._support.colors).tolist() == list(SUPPORT_RGB)   # one uniform colour
    corners = {tuple(np.round(p[:2].astype(float), 4)) for p in segments.reshape(-1, 3)}
    assert corners == {tuple(np.round(feet[i, :2], 4)) for i in loaded}
    np.testing.assert_allclose(segments[1:, 0], segments[:-1, 1])            # a closed loop
    np.testing.assert_allclose(segments[0, 0], segments[-1, 1])
    # two feet loaded: a segment; one or none: no polygon; no feet data: nothing drawn
    force2 = np.array([30.0, 0.0, 0.0, 40.0])
    scene.update(data, BalanceMarkers(True, com, cop, com - cop, np.full(3, np.nan), np.zeros(3),
                                      np.full(3, np.nan), feet_pos=feet, feet_force=force2))
    assert np.asarray(scene._support.points).shape == (1, 2, 3) and len(scene._foot_arrows.points) == 2
    scene.update(data, BalanceMarkers(True, com, cop, com - cop, np.full(3, np.nan), np.zeros(3), np.full(3, np.nan)))
    assert not scene._support.visible and not scene._foot_arrows.visible
