"""Terrain definitions (the paper's uneven ground, rough, hills, the mixed training tiles), the
terrain curriculum and the wide domain randomisation."""
import mujoco
import numpy as np
import pytest
import torch

from tumbler_app import rewards
from tumbler_app.robot import GroundHeight, build_model, names, parse_terrain
from tumbler_app.robot.terrain import MIXED, ground_grid, hills, paper_uneven
from tumbler_app.sim.curriculum import TerrainCurriculum
from tumbler_app.sim.env import EnvConfig, TumblerEnv


def test_paper_uneven_is_legged_gym_random_uniform_terrain():
    a = 0.04
    h = paper_uneven((121, 121), a, np.random.default_rng(0))
    coarse = h[::2, ::2]
    # the 0.2 m samples are drawn from [-A, A] in 5 mm steps ...
    np.testing.assert_allclose(coarse / 0.005, np.round(coarse / 0.005), atol=1e-9)
    assert coarse.min() == pytest.approx(-a) and coarse.max() == pytest.approx(a)
    assert len(np.unique(np.round(coarse, 4))) == 17
    # ... and the 0.1 m cells between them are linear interpolations
    np.testing.assert_allclose(h[1::2, ::2], (h[0:-1:2, ::2] + h[2::2, ::2]) / 2, atol=1e-12)
    np.testing.assert_allclose(h[::2, 1::2], (h[::2, 0:-1:2] + h[::2, 2::2]) / 2, atol=1e-12)


def test_paper_uneven_is_half_as_steep_as_rough():
    rough4 = ground_grid(parse_terrain("rough4"))[0]
    uneven4 = ground_grid(parse_terrain("uneven4"))[0]
    step = lambda g: np.abs(np.diff(g, axis=1)).mean()
    assert step(uneven4) == pytest.approx(step(rough4) / 2, rel=0.1)
    assert np.abs(np.diff(uneven4, axis=1)).max() <= 0.04 + 1e-9   # half of 2A between 0.2 m samples


def test_hills_are_smooth_and_reach_their_amplitude():
    h = hills((241, 241), 0.1, np.random.default_rng(3))
    assert np.abs(h).max() == pytest.approx(0.1)
    # smooth: 10 cm apart the height changes by a few mm at most (rough ground: up to 2A)
    assert np.abs(np.diff(h, axis=0)).max() < 0.02


def test_mixed_slope_tiles_reach_20_degrees_at_the_top_level():
    model = build_model("mixed")
    ground = GroundHeight(parse_terrain("mixed"), model)
    for kind, sign in (("slope_up", -1), ("slope_down", 1)):
        centre = MIXED.tile_centre(MIXED.levels - 1, MIXED.types.index(kind))
        x = centre[0] + np.array([1.0, 1.5])           # off the platform, walking out along +x
        h = ground(x, np.full(2, centre[1]))
        assert np.degrees(np.arctan(sign * (h[1] - h[0]) / 0.5)) == pytest.approx(20.0, abs=0.1)
        first = MIXED.tile_centre(0, MIXED.types.index(kind))
        assert np.ptp(ground(first[0] + np.linspace(-2, 2, 9), np.full(9, first[1]))) < 1e-9   # level 0 is flat


def test_mixed_uneven_tiles_take_the_stage_amplitude_range():
    def amplitude(env, level):
        centre = MIXED.tile_centre(level, MIXED.types.index("uneven"))
        x, y = np.meshgrid(centre[0] + np.linspace(-2, 2, 41), centre[1] + np.linspace(-2, 2, 41))
        return np.abs(env.ground(x, y)).max()

    cfg = dict(mode="hind", num_envs=2, terrain="mixed", threads=1, curriculum_init_level=0)
    default, taller = (TumblerEnv(EnvConfig(**cfg, uneven_cm=u)) for u in (None, (1.0, 12.0)))
    # the paper's 5 mm steps: the largest height drawn on a tile is its amplitude, to the step
    assert amplitude(default, MIXED.levels - 1) == pytest.approx(0.08, abs=0.005)
    assert amplitude(taller, MIXED.levels - 1) == pytest.approx(0.12, abs=0.005)
    assert amplitude(taller, 0) == pytest.approx(0.01, abs=0.005)
    for terrain, bad, match in (("uneven8", (1.0, 12.0), "uneven_cm sets the mixed ground"),
                                ("mixed", (8.0, 4.0), "0 < lo <= hi"), ("mixed", (1.0, 30.0), "0 < lo <= hi")):
        with pytest.raises(ValueError, match=match):
            EnvConfig(mode="hind", terrain=terrain, uneven_cm=bad).validate()


def test_uneven_tracking_lowers_the_reward_on_uneven_tiles_only():
    """Two envs alike but for the tracking weight on uneven tiles: the same physics, so the same
    reward on every other tile, and less on the uneven ones whenever tracking earns anything."""
    cfg = dict(mode="quad", num_envs=14, terrain="mixed", threads=1, seed=0, curriculum_init_level=0)
    full, none = TumblerEnv(EnvConfig(**cfg)), TumblerEnv(EnvConfig(**cfg, uneven_tracking=0.0))
    uneven = full.curriculum.kind == MIXED.types.index("uneven")
    gap = np.zeros(14)
    for _ in range(5):
        _, r_full, _, _ = full.step(torch.zeros(14, 12))
        _, r_none, _, _ = none.step(torch.zeros(14, 12))
        np.testing.assert_allclose(r_none.numpy()[~uneven], r_full.numpy()[~uneven])
        gap += (r_full - r_none).numpy()
    assert (gap[uneven] > 0).all() and uneven.sum() == 4
    for terrain, bad, match in (("plane", 0.5, "weights the mixed ground's uneven tiles"),
                                ("mixed", 1.5, r"uneven_tracking must lie in \[0, 1\]")):
        with pytest.raises(ValueError, match=match):
            EnvConfig(mode="quad", terrain=terrain, uneven_tracking=bad).validate()


def test_curriculum_moves_levels_and_keeps_its_state():
    rng = np.random.default_rng(0)
    cur = TerrainCurriculum(14, rng, max_init_level=0)
    assert (cur.level == 0).all()
    rows = np.arange(14)
    cur.update(rows, survived=np.ones(14, bool), fell=np.zeros(14, bool))
    assert (cur.level == 1).all()
    cur.update(rows[:7], survived=np.zeros(7, bool), fell=np.ones(7, bool))
    assert (cur.level[:7] == 0).all() and (cur.level[7:] == 1).all()
    cur.update(rows[:7], survived=np.zeros(7, bool), fell=np.ones(7, bool))
    assert (cur.level[:7] == 0).all()                      # never below the lowest level
    cur.level[:] = MIXED.levels - 1
    cur.update(rows, survived=np.ones(14, bool), fell=np.zeros(14, bool))
    assert (cur.level < MIXED.levels).all() and len(np.unique(cur.level)) > 1   # past the top: a random level
    # starts land on the env's own tile
    xy = cur.start_xy(rows)
    sloped = np.isin(cur.kind, [MIXED.types.index("slope_up"), MIXED.types.index("slope_down")])
    offset = np.abs(xy - MIXED.tile_centre(cur.level, cur.kind)).max(axis=1)
    assert (offset[~sloped] <= 0.5).all() and (offset[sloped] <= 1.5).all()
    # most slope starts are off the flat platform (+-0.5 m), on the incline itself
    many = TerrainCurriculum(700, np.random.default_rng(1), max_init_level=9)
    rows = np.flatnonzero(np.isin(many.kind, [MIXED.types.index("slope_up"), MIXED.types.index("slope_down")]))
    off = np.abs(many.start_xy(rows) - MIXED.tile_centre(many.level[rows], many.kind[rows])).max(axis=1)
    assert (off > MIXED.platform_m / 2).mean() > 0.8
    other = TerrainCurriculum(14, np.random.default_rng(5), max_init_level=3)
    other.load(cur.state())
    np.testing.assert_array_equal(other.level, cur.level)
    with pytest.raises(ValueError, match="envs"):
        TerrainCurriculum(3, rng, 0).load(cur.state())
    # with keep_after, a fall late in the episode keeps the level; an early one still lowers it
    late = TerrainCurriculum(4, np.random.default_rng(2), max_init_level=0, keep_after=0.5)
    late.level[:] = 3
    late.update(np.arange(4), survived=np.array([1, 0, 0, 0], bool), fell=np.array([0, 1, 1, 0], bool),
                progress=np.array([1.0, 0.3, 0.7, 1.0]))
    np.testing.assert_array_equal(late.level, [4, 2, 3, 3])
    # per-type means: uneven envs on levels 0 and 8 average 4 while every other type sits on 2
    uneven = MIXED.types.index("uneven")
    many.level[:] = 2
    rows = np.flatnonzero(many.kind == uneven)
    many.level[rows[::2]], many.level[rows[1::2]] = 0, 8
    levels = many.mean_levels()
    assert set(levels) == set(MIXED.types) and levels["uneven"] == pytest.approx(4.0, abs=0.05)
    assert all(v == 2.0 for t, v in levels.items() if t != "uneven")


def test_tile_weights_set_how_many_envs_each_tile_type_gets():
    counts = lambda cur: np.bincount(cur.kind, minlength=len(MIXED.types))
    # the default: uneven twice, every other type once, dealt in turn
    np.testing.assert_array_equal(counts(TerrainCurriculum(70, np.random.default_rng(0), 0)), [10, 10, 20, 10, 10, 10])
    weighted = TerrainCurriculum(120, np.random.default_rng(0), 0, tile_weights=(1, 0, 3, 3, 3, 2))
    np.testing.assert_array_equal(counts(weighted), [10, 0, 30, 30, 30, 20])
    assert not weighted.soft.any()
    for bad in ((1, 1, 1), (1, 1, 1, 1, 1, -1), (0, 0, 0, 0, 0, 0), (1, 1, 1.5, 1, 1, 1)):
        with pytest.raises(ValueError, match="tile_weights"):
            EnvConfig(mode="hind", terrain="mixed", tile_weights=bad).validate()


def test_env_on_mixed_ground_promotes_survivors_and_softens_soft_tiles():
    env = TumblerEnv(EnvConfig(mode="quad", num_envs=12, terrain="mixed", threads=1, seed=0, episode_s=0.2,
                               curriculum_init_level=0, randomization="wide"))
    soft = np.flatnonzero(env.curriculum.soft)
    before = env.curriculum.level.copy()
    for _ in range(10):        # a 0.2 s episode times out on step 10: every survivor moves up one level
        env.step(torch.zeros(12, 12))
    survived = env.curriculum.level > before
    assert survived.sum() >= 8 and (env.curriculum.level - before <= 1).all()
    floor = [g for g in range(env.model.ngeom) if env.model.geom(g).name.startswith("floor")]
    assert (env.physics.models[soft[0]].geom_solref[floor, 0] > 0.02).all()
    hard = np.flatnonzero(~env.curriculum.soft)[0]
    assert (env.physics.models[hard].geom_solref[floor, 0] == pytest.approx(0.02))
    assert env.get_observations()["critic"][:, -2].max() > 0     # the critic sees the level


def _stand_sink(solref, solimp) -> float:
    """How deep (m) a Go1 held in its default pose sinks into a plane with this contact, 1 s after
    landing: the foot spheres' centres against their radius."""
    m = build_model("plane")
    floor = [g for g in range(m.ngeom) if m.geom(g).name == "floor"]
    m.geom_solref[floor], m.geom_solimp[floor] = solref, solimp
    d = mujoco.MjData(m)
    joints = [m.joint(j).qposadr[0] for j in names.JOINTS]
    d.qpos[2] = 0.33
    d.qpos[joints] = names.DEFAULT_POSE
    d.ctrl[:] = names.DEFAULT_POSE
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    feet = [m.geom(f).id for f in names.FEET]
    return float(np.mean(m.geom_size[feet, 0] - d.geom_xpos[feet, 2]))


def test_soft_tiles_run_from_rigid_ground_to_sinking_ground():
    """A soft tile's lowest level is MuJoCo's default contact (a flat tile), so the curriculum has
    an easy end; the highest sinks the standing robot's feet by over a centimetre."""
    cur = TerrainCurriculum(14, np.random.default_rng(0), max_init_level=0)
    soft = np.flatnonzero(cur.soft)[:1]
    solref, solimp = cur.contact(soft)
    np.testing.assert_allclose(solref[0], (0.02, 1.0))
    np.testing.assert_allclose(solimp[0], (0.9, 0.95, 0.001, 0.5, 2))
    rigid = _stand_sink(solref[0], solimp[0])
    cur.level[soft] = MIXED.levels - 1
    top = _stand_sink(*(c[0] for c in cur.contact(soft)))
    assert rigid < 0.003 and 0.012 < top < 0.03
    hard = np.flatnonzero(~cur.soft)[:1]
    cur.level[hard] = MIXED.levels - 1
    np.testing.assert_allclose(cur.contact(hard)[0][0], (0.02, 1.0))   # only soft tiles soften


def test_wide_randomisation_writes_joint_parameters_into_each_model():
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=64, threads=1, seed=1, randomization="wide"))
    dofs = env.dr.dofs
    damping = np.array([m.dof_damping[dofs[0]] for m in env.physics.models])
    friction = np.array([m.dof_frictionloss[dofs[0]] for m in env.physics.models])
    armature = np.array([m.dof_armature[dofs[0]] / env.model.dof_armature[dofs[0]] for m in env.physics.models])
    assert 0 <= damping.min() and damping.max() <= 1.0 and np.ptp(damping) > 0.5
    assert 0 <= friction.min() and friction.max() <= 0.3 and np.ptp(friction) > 0.15
    assert 1.0 <= armature.min() and armature.max() <= 1.5
    kd = -np.array([m.actuator_biasprm[env.index.actuator_ids[0], 2] for m in env.physics.models])
    kd0 = -env.model.actuator_biasprm[env.index.actuator_ids[0], 2]
    ratio = kd / kd0
    assert ratio.min() < 0.8 and ratio.max() > 1.5            # Kd x0.5-2 (times motor strength 0.8-1.2)
    assert env.dr.latency.max() == 4                          # up to 20 ms
    # a payload at a point of the trunk moves the CoM towards it, more for a heavier one
    shift = np.linalg.norm(env.dr.trunk_com_offset, axis=1)
    heavy = env.dr.trunk_mass_offset > 2.0
    assert shift[heavy].mean() > shift[np.abs(env.dr.trunk_mass_offset) < 0.5].mean()
    # the narrow ranges leave the joints as the model has them
    narrow = TumblerEnv(EnvConfig(mode="hind", num_envs=4, threads=1, seed=1))
    assert all(m.dof_damping[dofs[0]] == env.model.dof_damping[dofs[0]] for m in narrow.physics.models)


def test_wide_undamped_keeps_the_model_damping_in_about_a_quarter_of_the_envs():
    env = TumblerEnv(EnvConfig(mode="quad", num_envs=400, threads=1, seed=2, randomization="wide-undamped"))
    dof = env.dr.dofs[0]
    added = np.array([m.dof_damping[dof] for m in env.physics.models]) - env.model.dof_damping[dof]
    undamped = added == 0.0
    assert 0.18 < undamped.mean() < 0.32
    assert added[~undamped].min() > 0 and added.max() <= 1.0 and np.ptp(added[~undamped]) > 0.8
    # the rest of the wide draw is untouched: friction loss still spans its range in undamped envs
    friction = np.array([m.dof_frictionloss[dof] for m in env.physics.models])
    assert np.ptp(friction[undamped]) > 0.2


def test_robot_gains_draw_one_kp_and_one_kd_factor_per_robot():
    """Drawn per joint, the mean of twelve Kd factors stays near 1.25; drawn per robot, robots
    with every Kd near halved (the robustness suite's Kd x0.5) are a tenth of the envs."""
    ratios = {}
    for name in ("wide", "wide-robot-gains"):
        env = TumblerEnv(EnvConfig(mode="hind", num_envs=200, threads=1, seed=3, randomization=name))
        act = env.index.actuator_ids
        kd0 = -env.model.actuator_biasprm[act, 2]
        kd = -np.array([m.actuator_biasprm[act, 2] for m in env.physics.models]) / kd0
        ratios[name] = kd / env.dr.motor_strength              # the Kd factors alone
        kp0 = env.model.actuator_gainprm[act, 0]
        kp = np.array([m.actuator_gainprm[act, 0] for m in env.physics.models]) / kp0 / env.dr.motor_strength
        if name == "wide-robot-gains":
            np.testing.assert_allclose(ratios[name], ratios[name][:, :1].repeat(12, axis=1), rtol=1e-9)
            np.testing.assert_allclose(kp, kp[:, :1].repeat(12, axis=1), rtol=1e-9)
    assert (ratios["wide"].mean(axis=1) < 0.65).sum() == 0
    low = (ratios["wide-robot-gains"].mean(axis=1) < 0.65).mean()
    assert 0.05 < low < 0.17
    assert ratios["wide-robot-gains"].min() >= 0.5 - 1e-9 and ratios["wide-robot-gains"].max() <= 2.0 + 1e-9


def test_slippery_floors_are_a_share_of_the_envs_and_reach_the_models():
    """wide-slippery draws about 0.3 of the floors from U(0.2, 0.35), the rest as wide does; the
    drawn friction is the one the env's model carries."""
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=400, threads=1, seed=4, randomization="wide-slippery"))
    mu = np.array([m.geom_friction[env.dr.floor[0], 0] for m in env.physics.models])
    np.testing.assert_allclose(mu, env.dr.friction)
    assert mu.min() >= 0.2 and mu.max() <= 1.25
    low = (mu <= 0.35).mean()     # wide alone puts 0.14 of the floors there
    assert 0.33 < low < 0.47
    wide = TumblerEnv(EnvConfig(mode="hind", num_envs=400, threads=1, seed=4, randomization="wide"))
    assert (wide.dr.friction <= 0.35).mean() < 0.22


def _kd_factors(env):
    """Each env's Kd factor per joint, read back from its model (the bias term holds Kd times strength)."""
    act = env.index.actuator_ids
    kd0 = -env.model.actuator_biasprm[act, 2]
    return -np.array([m.actuator_biasprm[act, 2] for m in env.physics.models]) / kd0 / env.dr.motor_strength


def test_sturdy_draws_gains_per_robot_on_slippery_floors():
    """wide-sturdy is both draws at once: one Kd factor per robot, and the slippery share of floors."""
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=400, threads=1, seed=5, randomization="wide-sturdy"))
    kd = _kd_factors(env)
    np.testing.assert_allclose(kd, kd[:, :1].repeat(12, axis=1), rtol=1e-9)
    assert 0.05 < (kd[:, 0] < 0.65).mean() < 0.17
    mu = np.array([m.geom_friction[env.dr.floor[0], 0] for m in env.physics.models])
    np.testing.assert_allclose(mu, env.dr.friction)
    assert 0.33 < (mu <= 0.35).mean() < 0.47


def test_soft_robots_have_every_kd_low_and_the_rest_draw_as_wide():
    """wide-soft gives about 0.3 of the robots one Kd factor in U(0.4, 0.6) for all twelve joints,
    the robustness suite's Kd x0.5; the others keep wide's per-joint draw."""
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=400, threads=1, seed=6, randomization="wide-soft"))
    kd = _kd_factors(env)
    soft = np.ptp(kd, axis=1) < 1e-9
    assert 0.23 < soft.mean() < 0.37
    assert kd[soft].min() >= 0.4 - 1e-9 and kd[soft].max() <= 0.6 + 1e-9
    assert kd[~soft].min() >= 0.5 - 1e-9 and kd[~soft].max() <= 2.0 + 1e-9
    assert (kd[~soft].mean(axis=1) < 0.65).sum() == 0


def test_footing_draws_soft_robots_and_slippery_floors_independently():
    """wide-footing is wide-soft on wide-slippery's floors, the two drawn independently."""
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=600, threads=1, seed=7, randomization="wide-footing"))
    kd = _kd_factors(env)
    soft = np.ptp(kd, axis=1) < 1e-9
    slippery = np.array([m.geom_friction[env.dr.floor[0], 0] for m in env.physics.models]) <= 0.35
    assert 0.23 < soft.mean() < 0.37 and 0.33 < slippery.mean() < 0.47
    assert 0.05 < (soft & slippery).mean() < 0.20     # independent draws: about 0.3 x 0.4


def test_the_friction_estimate_target_is_each_robots_floor_friction():
    """With estimate_friction the estimator's 7th target is the friction of the floor each robot
    walks on, read back from its model; without it the target is the paper's 6."""
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=64, threads=1, seed=3, randomization="wide-slippery",
                               estimate_friction=True))
    env.step(torch.zeros(64, 12))
    target = env.get_observations()["estimator_target"].numpy()
    floor = np.array([m.geom_friction[env.dr.floor[0], 0] for m in env.physics.models])
    assert target.shape == (64, 7)
    np.testing.assert_allclose(target[:, 6], floor, rtol=1e-6)
    assert floor.min() < 0.35 and floor.max() > 0.9        # the slippery share and the rest
    plain = TumblerEnv(EnvConfig(mode="hind", num_envs=4, threads=1, seed=3))
    assert plain.get_observations()["estimator_target"].shape == (4, 6)


def test_the_feet_cone_sensors_read_the_slope_and_the_friction_demand_pays_above_its_margin():
    """Standing still on four legs under gravity tilted by 12 degrees (a 12-degree slope), the
    feet's strongest contacts hold the robot's weight: m g cos(12 deg) normal and m g sin(12 deg)
    tangential in all; the friction-demand penalty counts what each loaded foot leans past the
    margin, in the stance only."""
    tilt = np.radians(12.0)
    env = TumblerEnv(EnvConfig(mode="quad", num_envs=4, threads=1, seed=0, randomize=False, noise=False,
                               pushes=False, reset_shares=(1.0, 0.0, 0.0), friction_demand=1.0))
    for m in env.physics.models:
        m.opt.gravity[:] = 9.81 * np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    for _ in range(150):
        env.step(torch.zeros(4, 12))
    cone = env.physics.sensordata[:, env.layout["feet_cone"]].reshape(4, 4, 3)
    weight = env.model.body_mass.sum() * 9.81
    np.testing.assert_allclose(cone[:, :, 0].sum(axis=1), weight * np.cos(tilt), rtol=0.03)   # normal first
    tangential = cone[:, :, 1:].sum(axis=1)                 # one plane: the feet share their contact frame
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), weight * np.sin(tilt), rtol=0.03)
    loaded = cone[:, :, 0] > rewards.LOADED_FOOT_N
    ratio = np.where(loaded, np.hypot(cone[:, :, 1], cone[:, :, 2]) / cone[:, :, 0], 0.0)
    s = env._reward_inputs(env.measure(), np.zeros(4, bool))
    np.testing.assert_allclose(s.friction_ratio, ratio, rtol=1e-9)
    np.testing.assert_allclose(rewards.friction_demand(s), np.clip(ratio - rewards.FRICTION_MARGIN, 0, None).sum(axis=1))
    rearing = {**env.measure(), "up_cos": np.full(4, 0.5)}      # out of the stance it is free
    assert not env._reward_inputs(rearing, np.zeros(4, bool)).friction_ratio.any()


def test_joint_damping_slows_a_swinging_leg():
    """The randomised damping is real physics: the same kick to a hanging calf swings less."""
    speeds = []
    for damping in (0.0, 1.0):
        m = build_model("plane")
        m.opt.gravity[:] = 0
        m.dof_damping[6:] += damping
        m.actuator_gainprm[:, 0] = 0
        m.actuator_biasprm[:, :3] = 0
        d = mujoco.MjData(m)
        d.qpos[2] = 1.0
        d.qvel[8] = 5.0
        for _ in range(40):
            mujoco.mj_step(m, d)
        speeds.append(abs(d.qvel[8]))
    assert speeds[1] < 0.7 * speeds[0]


def test_start_normals_fit_the_footprint_on_heightfields():
    """A start is tilted with the ground under the whole robot: exact on a ramp written into the
    heightfield, and within a few degrees of upright on the paper's uneven8, whose 20 cm bumps
    are smaller than the robot."""
    model = build_model("uneven8")
    ground = GroundHeight(parse_terrain("uneven8"), model)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-3, 3, 500), rng.uniform(-3, 3, 500)
    tilt = np.degrees(np.arccos(ground.normal(x, y)[:, 2]))
    assert tilt.max() < 10.0
    ny, nx = ground._grid.shape
    gx, gy = np.meshgrid(np.arange(nx) * ground._step[0], np.arange(ny) * ground._step[1])
    ground._grid = np.tan(np.radians(15.0)) * gx - 0.1 * gy          # a ramp: 15 deg up x, down y
    n = ground.normal(x, y)
    expected = np.array([-np.tan(np.radians(15.0)), 0.1, 1.0]) / np.linalg.norm([np.tan(np.radians(15.0)), 0.1, 1.0])
    inside = (np.abs(x) < 2.5) & (np.abs(y) < 2.5)                   # the fit's grid on the field
    np.testing.assert_allclose(n[inside], np.tile(expected, (inside.sum(), 1)), atol=1e-9)
