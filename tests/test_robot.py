"""The Go1 model: mass, standing height under nominal PD, limits, sensors, terrains."""
import mujoco
import numpy as np
import pytest

from tumbler_app.robot import GroundHeight, RobotIndex, SensorLayout, build_model, names, parse_terrain


@pytest.fixture(scope="module")
def model():
    return build_model("plane")


def test_total_mass_matches_published_figures(model):
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    # 5.204 + 4 x (0.68 + 1.009 + 0.196) = 12.744 kg
    assert model.body_subtreemass[trunk] == pytest.approx(12.744, abs=1e-6)


def test_joint_and_torque_limits(model):
    ix = RobotIndex.of(model)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in names.JOINTS]
    ranges = model.jnt_range[jids]
    expected = {"hip": (-0.863, 0.863), "thigh": (-0.686, 4.501), "calf": (-2.818, -0.888)}
    torque = {"hip": 23.7, "thigh": 23.7, "calf": 35.55}
    for j, r, a in zip(names.JOINTS, ranges, ix.actuator_ids):
        part = j.split("_")[1]
        np.testing.assert_allclose(r, expected[part])
        np.testing.assert_allclose(model.actuator_forcerange[a], [-torque[part], torque[part]])
        assert model.actuator_gainprm[a, 0] == 30.0 and model.actuator_biasprm[a, 2] == -0.8
        # targets reach past each joint limit by the offset that saturates the servo's torque, so
        # a joint near its limit can still be pushed with the full torque
        np.testing.assert_allclose(model.actuator_ctrlrange[a], [r[0] - torque[part] / 30, r[1] + torque[part] / 30],
                                   atol=2e-3)


def test_stands_at_published_height_under_nominal_pd(model):
    d = mujoco.MjData(model)
    ix = RobotIndex.of(model)
    d.qpos[2] = 0.34
    d.qpos[ix.qpos_adr] = names.DEFAULT_POSE
    d.ctrl[ix.actuator_ids] = names.DEFAULT_POSE
    mujoco.mj_step(model, d, nstep=600)
    L = SensorLayout.of(model)
    # published: the base settles near 0.28 m at the authors' default pose under Kp 30 / Kd 0.8
    assert 0.26 < d.qpos[2] < 0.30
    # all four feet carry the weight, nothing else touches the ground
    forces = d.sensordata[L["feet_force"]]
    assert forces.sum() == pytest.approx(12.744 * 9.81, rel=0.03)
    assert (forces > 15).all()
    assert not d.sensordata[L["ground_contacts"]].any()
    assert np.abs(d.qvel).max() < 0.05   # settled


def test_fall_on_the_side_is_a_trunk_contact(model):
    d = mujoco.MjData(model)
    d.qpos[2] = 0.2
    d.qpos[3:7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    d.qpos[7:] = names.DEFAULT_POSE
    mujoco.mj_step(model, d, nstep=400)
    L = SensorLayout.of(model)
    assert d.sensordata[L["trunk_ground"]][0] > 0


def test_knee_contact_is_detected(model):
    """Kneeling: thighs straight down, calves folded forward and up, so the knees land first."""
    d = mujoco.MjData(model)
    d.qpos[2] = 0.25
    pose = np.array(names.DEFAULT_POSE)
    pose[[1, 4, 7, 10]] = 0.0
    pose[[2, 5, 8, 11]] = -2.0
    d.qpos[7:] = pose
    d.ctrl[:] = pose
    mujoco.mj_step(model, d, nstep=400)
    L = SensorLayout.of(model)
    contacts = d.sensordata[L["ground_contacts"]]
    assert contacts[9:13].all()   # every calf touches
    assert not contacts[0]        # the trunk does not


def test_shin_clearance_is_the_calf_capsules_distance_to_the_floor(model):
    """On a plane the measured clearance of each calf is MuJoCo's own capsule-to-floor distance,
    whatever the leg pose and height (shins pointing down, as a standing leg's do)."""
    from tumbler_app.sim.measure import shin_clearance, shin_points
    d = mujoco.MjData(model)
    L = SensorLayout.of(model)
    fractions, radius = shin_points(model)
    ground = GroundHeight(parse_terrain("plane"), model)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    calves = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, c) for c in names.CALVES]
    rng = np.random.default_rng(0)
    for _ in range(20):
        d.qpos[2] = rng.uniform(0.2, 0.35)
        d.qpos[7:] = np.array(names.DEFAULT_POSE) + rng.uniform(-0.3, 0.3, 12)
        mujoco.mj_forward(model, d)
        sd = d.sensordata[None]
        got = shin_clearance(sd[:, L["knees_pos"]].reshape(-1, 4, 3), sd[:, L["feet_pos"]].reshape(-1, 4, 3),
                             ground, fractions, radius)[0]
        want = [mujoco.mj_geomDistance(model, d, g, floor, 1.0, None) for g in calves]
        np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("terrain", ["plane", "slope", "slope10", "uneven4", "uneven8", "rough4", "hills", "soft",
                                     "mixed"])
def test_terrains_compile_and_ground_height_matches(terrain):
    m = build_model(terrain)
    spec = parse_terrain(terrain)
    h = GroundHeight(spec, m)
    d = mujoco.MjData(m)
    # drop a probe: put the robot high, read where the ray hits the ground at a few points
    mujoco.mj_forward(m, d)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    rng = np.random.default_rng(1)
    for x, y in rng.uniform(-2, 2, (5, 2)):
        geomid = np.zeros(1, np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
        assert geomid[0] == floor
        # MuJoCo's heightfield is triangles, GroundHeight bilinear: they agree within a cell's bend
        rough = spec.kind in ("uneven", "rough", "hills", "mixed")
        assert 2.0 - dist == pytest.approx(float(h(x, y)), abs=0.01 if rough else 1e-6)


@pytest.mark.parametrize("bad", ["grass", "uneven", "slope90", "uneven50"])
def test_unknown_terrain_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="terrain|slope|uneven"):
        parse_terrain(bad)
