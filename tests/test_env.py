"""The batched training environment: shapes, rsl-rl contract, modes, terrains, resets, pushes,
bad input, instability handling."""
import numpy as np
import pytest
import torch

from tumbler_app.sim.env import CRITIC_DIM, STILL_START_S, EnvConfig, TumblerEnv
from tumbler_app.sim.modes import MODES, heading_yaw, world_to_heading
from tumbler_app.sim.observations import quat_to_rot
from tumbler_app.sim.timing import CONTROL_DT


def make(**kw):
    base = dict(mode="hind", num_envs=16, threads=1, seed=0)
    base.update(kw)
    return TumblerEnv(EnvConfig(**base))


def test_observation_groups_and_fresh_tensors():
    env = make()
    o1 = env.get_observations()
    assert o1["policy"].shape == (16, 45) and o1["history"].shape == (16, 180)
    assert o1["critic"].shape == (16, CRITIC_DIM) and o1["estimator_target"].shape == (16, 6)
    o2, rew, done, extras = env.step(torch.zeros(16, 12))
    assert rew.shape == (16,) and done.shape == (16,) and extras["time_outs"].shape == (16,)
    # rsl-rl keeps the previous observation: a step must not mutate it
    before = o1["policy"].clone()
    env.step(torch.zeros(16, 12))
    assert torch.equal(o1["policy"], before)
    assert o2["policy"].data_ptr() != o1["policy"].data_ptr()
    # history: the newest frame is the current observation, the one before it the last one
    o3, *_ = env.step(torch.zeros(16, 12))
    fresh = env._episode_length > 1
    np.testing.assert_allclose(o3["history"][fresh, -45:], o3["policy"][fresh])


def test_observation_noise_goes_into_the_policy_observation_only():
    """With noise the policy group is the clean observation plus bounded uniform noise on angular
    velocity, gravity, joint positions and velocities (commands and last actions exact); the critic's
    first 45 columns and the estimator target are exact functions of the measured state.  Without
    noise the policy group is the clean observation."""
    from tumbler_app.sim import observations as ob
    noisy_cols = [(slice(0, 3), ob.NOISE["ang_vel"] * ob.ANG_VEL_SCALE), (slice(3, 6), ob.NOISE["gravity"]),
                  (slice(9, 21), ob.NOISE["dof_pos"]), (slice(21, 33), ob.NOISE["dof_vel"] * ob.DOF_VEL_SCALE)]
    for noise in (True, False):
        env = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False, noise=noise)
        gen = torch.Generator().manual_seed(0)
        for _ in range(5):
            obs, *_ = env.step(0.3 * torch.randn(16, 12, generator=gen))
        q = env.measure()
        clean = ob.build_observation(q["w_local"], q["gravity_body"], env.commands, q["q"], q["qd"], env.actions,
                                     env.q_default)
        np.testing.assert_allclose(obs["critic"][:, :ob.OBS_DIM].numpy(), clean, rtol=1e-6, atol=1e-6)
        target = np.concatenate([q["v_local"], q["c_base"]], axis=1).astype(np.float32)
        np.testing.assert_allclose(obs["estimator_target"].numpy(), target, rtol=1e-6, atol=1e-7)
        diff = obs["policy"].numpy() - clean
        if not noise:
            np.testing.assert_allclose(obs["policy"].numpy(), clean, rtol=1e-6, atol=1e-6)
            continue
        for cols, amplitude in noisy_cols:
            assert (np.abs(diff[:, cols]) > 1e-7).mean() > 0.95, cols       # noisy nearly everywhere
            assert np.abs(diff[:, cols]).max() <= amplitude * 1.001 + 1e-6, cols
            assert np.abs(diff[:, cols]).max() > 0.5 * amplitude, cols      # and at its full width
        np.testing.assert_allclose(diff[:, 6:9], 0.0, atol=1e-6)           # commands
        np.testing.assert_allclose(diff[:, 33:45], 0.0, atol=1e-6)         # last actions


@pytest.mark.parametrize("mode", ["quad", "hind", "front"])
@pytest.mark.parametrize("terrain", ["plane", "slope", "uneven4", "uneven8", "soft"])
def test_random_rollout_every_mode_and_terrain_is_clean(mode, terrain):
    env = make(mode=mode, terrain=terrain, num_envs=8)
    gen = torch.Generator().manual_seed(1)
    for _ in range(40):
        obs, rew, done, extras = env.step(torch.randn(8, 12, generator=gen))
        for v in obs.values():
            assert torch.isfinite(v).all()
        assert torch.isfinite(rew).all()
        # fresh random actions every step: the smoothness term charges for them
        assert extras["log"]["/reward/action_rate"] < 0
    assert env.physics.warnings() == 0       # no MuJoCo warnings
    assert env.unstable_resets == 0


def test_quad_stance_stands_under_zero_actions():
    env = make(mode="quad", randomize=False, pushes=False, noise=False, reset_shares=(1.0, 0.0, 0.0))
    for _ in range(100):
        env.step(torch.zeros(16, 12))
    q = env._measure()
    assert (q["base_height"] > 0.24).all() and (q["up_cos"] > 0.95).all()
    assert not q["trunk_contact"].any()
    # standing still: CoM above the support polygon, a small lean and handle
    assert (q["theta"] < 0.1).all() and (q["handle"] < 0.03).all()


def test_hind_stance_reset_is_nose_up():
    env = make(mode="hind", reset_shares=(0.0, 1.0, 0.0), pushes=False)
    q = env._measure()
    assert (q["up_cos"] > 0.9).all()          # body x axis points up
    assert (q["base_height"] > 0.45).all()


def test_fallen_resets_lie_on_side_or_back_and_are_not_terminated_at_once():
    env = make(mode="hind", reset_shares=(0.0, 0.0, 1.0), pushes=False)
    # roll +-90 deg (a side) or 180 deg (the back), each +-0.3 rad, pitch within +-0.3 rad: body z .
    # world z = cos(roll) cos(pitch) is within sin 0.3 of 0 on a side and below -cos^2 0.3 on the back
    up = env._measure()["rot"][:, 2, 2]
    side, back = np.abs(up) <= np.sin(0.3) + 1e-9, up <= -np.cos(0.3) ** 2 + 1e-9
    assert (side | back).all() and side.any() and back.any()
    for _ in range(30):
        _, _, done, _ = env.step(torch.zeros(16, 12))
        assert not done.any()                 # grace period for getting up


def test_a_robot_laid_on_its_back_is_spared_for_the_grace_period_then_terminated():
    """Fallen starts with a 1 s grace: robots put on their backs (trunk on the ground, legs up) lie
    there for 49 steps without an episode end, and all of them end on step 50."""
    env = make(mode="hind", reset_shares=(0.0, 0.0, 1.0), pushes=False, randomize=False, noise=False,
               fallen_grace_s=1.0)
    st = env.physics.state
    st[:, env.base_qpos[3:7]] = [0.0, 1.0, 0.0, 0.0]      # rolled 180 deg about the body x axis
    st[:, env.base_qpos[2]] = 0.12
    st[:, env.qadr] = env.q_default
    st[:, env.physics.qvel] = 0.0
    for _ in range(49):
        _, _, done, _ = env.step(torch.zeros(16, 12))
        assert not done.any()
    q = env._measure()
    assert (q["rot"][:, 2, 2] < -0.95).all() and q["trunk_contact"].all()   # still on the back
    _, _, done, ex = env.step(torch.zeros(16, 12))
    assert done.all() and not ex["time_outs"].any()


def test_reward_is_positive_standing_and_clipped_to_zero_on_the_back():
    """On four feet at rest with a zero command the tracking and orientation terms are near 1, so the
    reward is close to (w_lin + w_ang + w_orientation) * dt and never above it (every other term is a
    penalty here); laid on their backs the same robots earn exactly 0: orientation ((1 + cos) / 2)^2
    and the tracking it gates vanish, and the penalties are clipped."""
    from tumbler_app.sim.timing import CONTROL_DT
    env = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False, noise=False,
               terminate_on_contact=False, terminate_on_limb_contact=False)
    env.set_commands(np.arange(16), np.zeros((16, 3)))
    for _ in range(50):
        _, rew, _, _ = env.step(torch.zeros(16, 12))
    w = env.scales
    most = (w["tracking_lin_vel"] + w["tracking_ang_vel"] + w["orientation"]) * CONTROL_DT
    assert (rew > 0.8 * most).all() and (rew <= most + 1e-7).all()
    st = env.physics.state
    st[:, env.base_qpos[3:7]] = [0.0, 1.0, 0.0, 0.0]
    st[:, env.base_qpos[2]] = 0.12
    st[:, env.physics.qvel] = 0.0
    for _ in range(10):
        _, rew, done, _ = env.step(torch.zeros(16, 12))
    assert not done.any() and (rew == 0.0).all()


def test_righting_pays_the_change_of_roll_potential_from_the_fallen_pose():
    from tumbler_app.rewards import roll_potential
    from tumbler_app.sim.observations import projected_gravity
    env = make(mode="hind", reset_shares=(0.0, 0.0, 1.0), pushes=False, randomize=False, righting=2.0)
    start = env.roll_potential.copy()
    np.testing.assert_allclose(start, roll_potential(projected_gravity(env._measure()["rot"])))
    assert (start < -0.4).all()               # on a side (-1/2) or the back (-1)
    _, _, _, extras = env.step(torch.zeros(16, 12))
    now = roll_potential(projected_gravity(env._measure()["rot"]))
    np.testing.assert_allclose(extras["log"]["/reward/righting"], 2.0 * (now - start).mean(), atol=1e-9)
    np.testing.assert_allclose(env.roll_potential, now)


def test_trunk_contact_terminates_unless_disabled():
    for flag in (True, False):
        env = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), pushes=False, terminate_on_contact=flag)
        env.physics.state[:, env.base_qpos[3:7]] = [0.0, 1.0, 0.0, 0.0]   # upside down
        env.physics.state[:, env.base_qpos[2]] = 0.12
        dones = torch.zeros(16, dtype=torch.bool)
        for _ in range(20):
            _, _, d, ex = env.step(torch.zeros(16, 12))
            dones |= d & ~ex["time_outs"]
        assert bool(dones.all()) == flag


def test_timeouts_are_reported():
    env = make(episode_s=0.2, num_envs=4)
    for _ in range(9):
        _, _, d, ex = env.step(torch.zeros(4, 12))
    _, _, d, ex = env.step(torch.zeros(4, 12))
    assert ex["time_outs"].any() and d[ex["time_outs"]].all()


def test_push_api_kicks_the_base():
    env = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False, noise=False)
    for _ in range(50):
        env.step(torch.zeros(16, 12))
    v0 = env._measure()["v_world"][:, :2].copy()
    env.push([0, 1], direction_xy=[0.0, 1.0], magnitude=1.5)
    env.step(torch.zeros(16, 12))
    dv = env._measure()["v_world"][:, :2] - v0
    assert dv[0, 1] > 0.8 and dv[1, 1] > 0.8      # kicked envs move along +y
    assert np.abs(dv[2:, 1]).max() < 0.2           # the others do not


def test_unstable_physics_is_reset_and_never_reaches_observations():
    env = make()
    env.physics.state[3, env.physics.qvel] = np.nan
    obs, rew, done, _ = env.step(torch.zeros(16, 12))
    assert env.unstable_resets == 1 and bool(done[3])
    for v in obs.values():
        assert torch.isfinite(v).all()
    env.physics.state[5, env.physics.qvel.start] = 1e6
    env.step(torch.zeros(16, 12))
    assert env.unstable_resets == 2


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="mode"):
        make(mode="tripod")
    with pytest.raises(ValueError, match="terrain"):
        make(terrain="lava")
    with pytest.raises(ValueError, match="num_envs"):
        make(num_envs=0)
    with pytest.raises(ValueError, match="num_envs"):
        make(num_envs=-3)
    env = make(num_envs=4)
    with pytest.raises(ValueError, match="NaN"):
        env.step(torch.full((4, 12), float("nan")))
    with pytest.raises(ValueError, match="shape"):
        env.step(torch.zeros(3, 12))


def test_commands_and_heading_frame_convention():
    """vx is along the mode's forward axis projected on the ground, in every mode."""
    # hind stance facing world +x: nose up, belly (-z body) towards +x
    pitch = -np.pi / 2
    quat = np.array([[np.cos(pitch / 2), 0, np.sin(pitch / 2), 0]])
    rot = quat_to_rot(quat)
    assert heading_yaw(rot, MODES["hind"])[0] == pytest.approx(0.0, abs=1e-9)
    quat = np.array([[np.cos(-pitch / 2), 0, np.sin(-pitch / 2), 0]])   # nose down
    assert heading_yaw(quat_to_rot(quat), MODES["front"])[0] == pytest.approx(0.0, abs=1e-9)
    v = world_to_heading(np.array([[0.0, 1.0, 0.0]]), np.array([np.pi / 2]))
    np.testing.assert_allclose(v, [[1.0, 0.0, 0.0]], atol=1e-12)


def test_a_stage_command_range_widens_the_draws_and_bad_ranges_are_refused():
    wide = ((-1.0, 1.0), (-0.5, 0.5), (-0.8, 0.8))
    env = make(num_envs=400, command_range=wide)
    env._resample_commands(np.arange(400))
    vx = env.commands[:, 0]
    # the mode's own range stops at 0.8 m/s; the stage's reaches past it on both sides
    assert vx.max() > 0.9 and vx.min() < -0.9 and np.abs(vx).max() <= 1.0
    assert np.abs(make(num_envs=400).commands[:, 0]).max() <= 0.8
    for bad in (((-1.0, 1.0),), ((1.0, -1.0), (0, 0), (0, 0)), ((-3.0, 3.0), (0, 0), (0, 0))):
        with pytest.raises(ValueError, match="command_range"):
            EnvConfig(mode="hind", command_range=bad).validate()


def test_still_starts_stand_for_the_settle_then_get_a_command():
    env = make(num_envs=200, still_start=0.5)
    still = np.linalg.norm(env.commands, axis=1) == 0
    # about half told to stand (plus the draws under zero_command_below), and for the settle only
    assert 70 < still.sum() < 150 and np.allclose(env.command_timer[still & (env.command_timer < 9)], STILL_START_S)
    for _ in range(int(STILL_START_S / CONTROL_DT) + 1):
        env._advance_timers()
    assert (np.linalg.norm(env.commands, axis=1) == 0).sum() < 50
    with pytest.raises(ValueError, match="still_start"):
        EnvConfig(mode="hind", still_start=1.5).validate()


def test_domain_randomisation_changes_the_models():
    env = make(num_envs=8)
    masses = np.array([m.body_mass[1] for m in env.physics.models])
    friction = np.array([m.geom_friction[env.dr.floor[0], 0] for m in env.physics.models])
    assert masses.std() > 0.05 and friction.std() > 0.05
    assert (env.dr.latency >= 0).all() and (env.dr.latency <= 3).all()
    plain = make(num_envs=8, randomize=False)
    assert len({m.body_mass[1] for m in plain.physics.models}) == 1


def subtree_com(model, qpos, root):
    """Closed form: the mass-weighted mean of the CoMs of root and every body below it."""
    import mujoco
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(model, d)
    below = [b for b in range(model.nbody) if b == root or root in _ancestors(model, b)]
    return model.body_mass[below] @ d.xipos[below] / model.body_mass[below].sum()


def _ancestors(model, b):
    while b:
        b = model.body_parentid[b]
        yield b


def test_the_com_sensor_follows_the_randomised_masses_anywhere_on_the_ground():
    """Heavier or lighter links and payloads change the subtree masses the CoM sensor divides by;
    stale ones scale the CoM's world position, so the error grows with the distance from the origin."""
    env = make(mode="quad", num_envs=6, terrain="mixed", randomization="wide")
    env.step(torch.zeros(6, 12))
    env.physics.refresh_sensors(np.arange(6))     # the sensors of the state itself, not of the last substep's start
    com = env.physics.sensordata[:, env.layout["com"]]
    far = np.linalg.norm(com[:, :2], axis=1).max()
    assert far > 3.0, "the tiles put the robots away from the origin"
    for i, m in enumerate(env.physics.models):
        assert m.body_mass[env.dr.trunk] != env.physics.model.body_mass[env.dr.trunk]
        truth = subtree_com(m, env.physics.state[i, env.physics.qpos], env.dr.trunk)
        np.testing.assert_allclose(com[i], truth, atol=1e-6)


def test_latency_delays_the_applied_target():
    env = make(num_envs=3, randomize=False)
    env.dr.latency[:] = [0, 2, 6]
    env.targets[:, 0], env.targets[:, 1], env.targets[:, 2] = 1.0, 2.0, 3.0
    c = env._latency_control()[:, :, 0]
    np.testing.assert_allclose(c[0], [1, 1, 1, 1])
    np.testing.assert_allclose(c[1], [2, 2, 1, 1])
    np.testing.assert_allclose(c[2], [3, 3, 2, 2])


def test_kneeling_on_the_shins_terminates():
    """Thighs straight down, calves folded forward: the knees touch and the episode ends."""
    env = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False)
    pose = np.array(env.q_default)
    pose[[1, 4, 7, 10]] = 0.0
    pose[[2, 5, 8, 11]] = -2.0
    env.physics.state[:, env.qadr] = pose
    env.physics.state[:, env.base_qpos[2]] = 0.25
    target = (pose - env.q_default) / 0.25          # hold the kneeling pose
    ended = torch.zeros(16, dtype=torch.bool)
    for _ in range(25):
        _, _, d, ex = env.step(torch.as_tensor(np.tile(target, (16, 1))))
        ended |= d & ~ex["time_outs"]
    assert ended.all()


def test_slope_resets_start_square_to_the_surface():
    """On a 20 deg slope the quadruped reset is tilted with the ground: right after the reset the
    four feet are the same height above the surface (a level start put the uphill feet ~1 cm
    into it), and the robot then stands with no foot below the ground."""
    def feet_above_ground(terrain):
        env = make(mode="quad", terrain=terrain, randomize=False, pushes=False, noise=False,
                   reset_shares=(1.0, 0.0, 0.0))
        return env, env._measure()

    # the same seed draws the same joint poses (+-10%) and yaws on both terrains
    _, flat = feet_above_ground("plane")
    env, q = feet_above_ground("slope20")
    np.testing.assert_allclose(q["feet_height"], flat["feet_height"], atol=0.005)
    assert (q["feet_height"] > -0.005).all()
    # body z along the slope normal (cos 20 deg with world z)
    np.testing.assert_allclose(q["rot"][:, 2, 2], np.cos(np.deg2rad(20)), atol=0.03)
    for _ in range(25):
        env.step(torch.zeros(16, 12))
    q = env._measure()
    assert not q["trunk_contact"].any() and (q["feet_height"] > -0.01).all()


def test_lifted_foot_down_after_standing_ends_a_bipedal_episode():
    """Hind mode: an agent that stood on its hind legs and then puts a front foot down is done;
    the same touch before it ever stood is not, and the flag switches the rule off."""
    for flag in (True, False):
        env = make(mode="hind", reset_shares=(0.0, 1.0, 0.0), pushes=False, randomize=False, noise=False,
                   terminate_on_lifted_contact=flag)
        env.step(torch.zeros(16, 12))
        # with the rule on every robot has stood in the hind stance after one step; with it off
        # standing is not tracked at all
        assert bool(env.has_stood.all()) is flag and bool(env.has_stood.any()) is flag
        # lay every robot flat on four legs: the front feet touch down
        env.physics.state[:, env.base_qpos[3:7]] = [1.0, 0.0, 0.0, 0.0]
        env.physics.state[:, env.base_qpos[2]] = 0.32
        env.physics.state[:, env.qadr] = env.q_default
        ended = torch.zeros(16, dtype=torch.bool)
        for _ in range(15):
            _, _, d, ex = env.step(torch.zeros(16, 12))
            ended |= d & ~ex["time_outs"]
        assert bool(ended.all()) == flag
    # never stood: a quadruped start with its front feet down is not terminated for it
    env = make(mode="hind", reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False, noise=False)
    ended = torch.zeros(16, dtype=torch.bool)
    for _ in range(15):
        _, _, d, ex = env.step(torch.zeros(16, 12))
        ended |= d & ~ex["time_outs"]
    assert not ended.any() and not env.has_stood.any()


def test_tilted_biped_starts_of_quad_envs_rest_on_their_feet():
    # Quad envs practise coming down from part-way up: every tilt starts with its lowest foot
    # just above the ground and nothing else touching, whatever the fraction.
    env = make(mode="quad", num_envs=64, reset_shares=(0.0, 1.0, 0.0), biped_tilt=(0.3, 1.0),
               pushes=False, randomize=False, noise=False)
    q = env._measure()
    np.testing.assert_allclose(q["feet_height"].min(axis=1), 0.02, atol=1e-6)
    assert q["limb_contacts"].sum() == 0 and not q["trunk_contact"].any()
    nose_up = q["rot"][:, 2, 0]               # world-z component of the body x axis
    assert nose_up.max() > 0.9 and nose_up.min() < -0.9          # full hind and front stances
    assert ((np.abs(nose_up) > 0.3) & (np.abs(nose_up) < 0.8)).any()   # and part-way tilts


def test_biped_tilt_is_validated():
    with pytest.raises(ValueError, match="biped_tilt"):
        make(mode="quad", biped_tilt=(0.0, 1.0))
    with pytest.raises(ValueError, match="biped_tilt"):
        make(mode="quad", biped_tilt=(0.8, 0.5))


def test_fallen_tilt_rolls_the_fallen_starts_only_part_of_the_way():
    full = make(mode="hind", reset_shares=(0.0, 0.0, 1.0), pushes=False, randomize=False)
    part = make(mode="hind", reset_shares=(0.0, 0.0, 1.0), pushes=False, randomize=False, fallen_tilt=(0.2, 0.3))
    up_full, up_part = full._measure()["rot"][:, 2, 2], part._measure()["rot"][:, 2, 2]   # body z . world z
    assert (up_full < 0.6).all()              # on a side (~0) or on the back (~-1)
    assert (up_part > 0.25).all()             # at most 0.3 x 180 deg + 0.3 rad of roll, 0.3 rad of pitch
    with pytest.raises(ValueError, match="fallen_tilt"):
        make(mode="hind", fallen_tilt=(0.5, 1.5))


def test_start_bank_starts_quad_episodes_from_recorded_states(tmp_path):
    """Recorded states (here: hind stances after a few steps) come back as quad starts: the same
    joints and height, moved to the spawn point, with the clock at zero; the share is honoured."""
    from tumbler_app.sim.start_bank import save_start_bank
    source = make(mode="hind", reset_shares=(0.0, 1.0, 0.0), pushes=False, randomize=False, noise=False)
    for _ in range(5):
        source.step(torch.zeros(16, 12))
    recorded = source.physics.state.copy()
    bank = save_start_bank(tmp_path / "bank.npz", recorded, np.array(["hind"] * 16), ["test"])
    env = make(mode="quad", reset_shares=(0.0, 1.0, 0.0), start_bank=str(bank), start_bank_share=1.0,
               pushes=False, randomize=False, noise=False)
    st = env.physics.state
    gap = np.abs(st[:, None, env.qadr] - recorded[None, :, env.qadr]).max(axis=2)
    assert gap.min(axis=1).max() < 1e-12                  # every start is one of the recorded states
    origin = recorded[gap.argmin(axis=1)]
    np.testing.assert_allclose(st[:, env.base_qpos[2]], origin[:, source.base_qpos[2]])   # same height
    np.testing.assert_allclose(st[:, env.base_qvel], origin[:, source.base_qvel])          # and motion
    assert (st[:, 0] == 0).all() and (st[:, env.base_qpos[:2]] == 0).all()     # flat ground: spawn at 0, 0
    half = make(mode="quad", num_envs=200, reset_shares=(0.0, 1.0, 0.0), start_bank=str(bank), start_bank_share=0.5,
                pushes=False, randomize=False, noise=False)
    from_bank = (np.abs(half.physics.state[:, None, half.qadr] - recorded[None, :, env.qadr]).max(axis=2)
                 .min(axis=1) < 1e-12)
    assert 0.35 < from_bank.mean() < 0.65


def test_a_bipedal_env_rears_up_from_recorded_quad_states(tmp_path):
    """A hind env's bank replaces its quadruped starts (the switch from a walking quad), not its
    own stances; the recorded targets come with them."""
    from tumbler_app.sim.start_bank import save_start_bank
    quiet = dict(pushes=False, randomize=False, noise=False)
    source = make(mode="quad", reset_shares=(1.0, 0.0, 0.0), **quiet)
    rng = np.random.default_rng(2)
    for _ in range(5):
        source.step(torch.from_numpy(rng.uniform(-1, 1, (16, 12))))
    recorded, targets = source.physics.state.copy(), source.targets.copy()
    bank = save_start_bank(tmp_path / "quad.npz", recorded, np.array(["quad"] * 16), [], targets=targets)
    env = make(mode="hind", num_envs=40, reset_shares=(0.5, 0.5, 0.0), start_bank=str(bank), start_bank_share=1.0,
               **quiet)
    gap = np.abs(env.physics.state[:, None, env.qadr] - recorded[None, :, env.qadr]).max(axis=2)
    from_bank = gap.min(axis=1) < 1e-12
    upright = env.measure()["up_cos"] > 0.8         # the hind stance: nose up
    assert from_bank.sum() > 10 and (from_bank != upright).all()
    np.testing.assert_allclose(env.targets[from_bank], targets[gap.argmin(axis=1)[from_bank]])


def test_a_banked_start_moves_as_the_live_switch_it_was_recorded_from(tmp_path):
    """Through one control step of latency the recorded policy's targets still act, at a live
    switch and at a banked start alike; a bank without them jerks the legs towards the default pose."""
    from tumbler_app.sim.start_bank import save_start_bank
    quiet = dict(reset_shares=(0.0, 1.0, 0.0), pushes=False, randomize=False, noise=False)
    source = make(mode="hind", **quiet)
    source.dr.latency[:] = 4                      # every substep of a step applies the step before's target
    rng = np.random.default_rng(0)
    for _ in range(5):
        source.step(torch.from_numpy(rng.uniform(-2, 2, (16, 12))))
    recorded, targets = source.physics.state.copy(), source.targets.copy()
    with_targets = save_start_bank(tmp_path / "a.npz", recorded, np.array(["hind"] * 16), [], targets=targets)
    without = save_start_bank(tmp_path / "b.npz", recorded, np.array(["hind"] * 16), [])
    source.forget_action()
    source.step(torch.zeros(16, 12))
    live = source.physics.state[:, source.qadr]
    for bank, expect_same in ((with_targets, True), (without, False)):
        env = make(mode="quad", start_bank=str(bank), start_bank_share=1.0, **quiet)
        env.dr.latency[:] = 4
        origin = np.abs(env.physics.state[:, None, env.qadr] - recorded[None, :, env.qadr]).max(axis=2).argmin(axis=1)
        env.step(torch.zeros(16, 12))
        gap = np.abs(env.physics.state[:, env.qadr] - live[origin]).max()
        assert (gap < 1e-6) if expect_same else (gap > 1e-2), gap


def test_a_banked_start_reads_the_history_of_the_live_switch_it_was_recorded_from(tmp_path):
    """At a switch the estimator reads the previous policy's last frames; a banked start with the
    recorded history reads the same four frames, bar the command (its own episode's); a bank
    without it reads the first frame four times."""
    from tumbler_app.sim import observations as ob
    from tumbler_app.sim.start_bank import save_start_bank
    quiet = dict(reset_shares=(0.0, 1.0, 0.0), pushes=False, randomize=False, noise=False)
    source = make(mode="hind", **quiet)
    rng = np.random.default_rng(1)
    for _ in range(5):
        source.step(torch.from_numpy(rng.uniform(-2, 2, (16, 12))))
    recorded = source.physics.state.copy()
    banks = {kept: save_start_bank(tmp_path / f"{kept}.npz", recorded, np.array(["hind"] * 16), [],
                                   history=source.history[:, :-ob.OBS_DIM].copy() if kept else None)
             for kept in (True, False)}
    source.forget_action()
    live = source.history.reshape(16, ob.HISTORY_LEN, ob.OBS_DIM)
    other = np.ones(ob.OBS_DIM, bool)
    other[ob.COMMAND_SLOT] = False
    for kept, bank in banks.items():
        env = make(mode="quad", start_bank=str(bank), start_bank_share=1.0, **quiet)
        origin = np.abs(env.physics.state[:, None, env.qadr] - recorded[None, :, env.qadr]).max(axis=2).argmin(axis=1)
        frames = env.history.reshape(16, ob.HISTORY_LEN, ob.OBS_DIM)
        # the present frame, from the same state (its IMU slots differ: MuJoCo's sensors after a step
        # read the state before its last substep, a reset's read the state itself)
        np.testing.assert_allclose(frames[:, -1, 9:], live[origin, -1, 9:], atol=1e-5)
        np.testing.assert_array_equal(frames[:, :, ob.COMMAND_SLOT], np.repeat(env.obs[:, None, ob.COMMAND_SLOT], 4, 1))
        same_older = np.abs(frames[:, :-1, other] - live[origin, :-1][:, :, other]).max()
        assert (same_older < 1e-5) if kept else (same_older > 0.1), same_older
        if not kept:
            np.testing.assert_array_equal(frames, np.repeat(frames[:, -1:], 4, 1))


def test_start_bank_refuses_bad_files_and_modes(tmp_path):
    from tumbler_app.sim.start_bank import StartBankError, save_start_bank
    env = make(mode="quad")
    wrong = save_start_bank(tmp_path / "wrong.npz", np.zeros((4, env.physics.nstate + 1)), np.array(["hind"] * 4), [])
    with pytest.raises(StartBankError, match=r"this model needs \(k, "):
        make(mode="quad", start_bank=str(wrong))
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file")
    with pytest.raises(StartBankError, match="not a readable bank file"):
        make(mode="quad", start_bank=str(corrupt))
    with pytest.raises(StartBankError, match="no such file"):
        make(mode="quad", start_bank=str(tmp_path / "missing.npz"))
    with pytest.raises(StartBankError, match=r"need \(4, 3, 12\)"):
        save_start_bank(tmp_path / "t.npz", np.zeros((4, env.physics.nstate)), np.array(["hind"] * 4), [],
                        targets=np.zeros((4, 12)))
    narrow = save_start_bank(tmp_path / "h.npz", np.zeros((4, env.physics.nstate)), np.array(["hind"] * 4), [],
                             history=np.zeros((4, 45)))
    with pytest.raises(StartBankError, match=r"history of shape \(4, 45\), need \(4, 135\)"):
        make(mode="quad", start_bank=str(narrow))
    hind_states = save_start_bank(tmp_path / "hind.npz", np.zeros((4, env.physics.nstate)), np.array(["hind"] * 4), [])
    with pytest.raises(StartBankError, match="holds hind states; a hind env starts from quad ones"):
        make(mode="hind", start_bank=str(hind_states))


def test_lift_over_bumps_in_closed_form():
    """A foot whose ground is h above the base's tangent plane lifts the base by h; planes and
    slopes move it not at all; a base on a bump with its feet off it comes down by h."""
    from tumbler_app.robot import GroundHeight, parse_terrain
    from tumbler_app.sim.spawn import lift_over_bumps
    feet = np.array([[[0.19, 0.13, 0.0], [0.19, -0.13, 0.0], [-0.19, 0.13, 0.0], [-0.19, -0.13, 0.0]]])
    base = np.zeros((1, 2))
    for name in ("plane", "slope20"):
        assert lift_over_bumps(GroundHeight(parse_terrain(name)), base, feet)[0] == pytest.approx(0.0, abs=1e-9)

    class Bump:                      # flat, with a 3 cm block under the front left foot only
        def __call__(self, x, y):
            return np.where((np.abs(np.asarray(x) - 0.19) < 0.03) & (np.abs(np.asarray(y) - 0.13) < 0.03), 0.03, 0.0)

        def normal(self, x, y):
            return np.tile([0.0, 0.0, 1.0], (len(x), 1))
    assert lift_over_bumps(Bump(), base, feet)[0] == pytest.approx(0.03)
    # a base placed on the block with every foot beside it comes down onto the floor
    assert lift_over_bumps(Bump(), np.array([[0.19, 0.13]]), feet + [0.3, 0.3, 0.0])[0] == pytest.approx(-0.03)


@pytest.mark.parametrize("terrain", ["uneven4", "uneven8", "hills"])
def test_stance_starts_on_uneven_ground_touch_it_with_the_feet_only(terrain):
    """Placed by the height under the base alone, about a quarter of the paper suite's quad
    agents on uneven4 started with a calf inside a bump and failed at step 0."""
    env = make(mode="quad", num_envs=64, terrain=terrain, reset_shares=(1.0, 0.0, 0.0), pushes=False,
               randomize=False, noise=False)
    q = env._measure()
    assert q["limb_contacts"].sum() == 0 and not q["trunk_contact"].any()
    assert (q["feet_height"] > 0.0).all()                 # no foot centre below its ground
    assert (q["feet_height"].min(axis=1) < 0.15).all()    # and no robot dropped from high up


@pytest.mark.parametrize("mode", ["quad", "hind"])
def test_paper_suite_starts_on_uneven8_touch_it_with_the_feet_only(mode):
    """The suite's own starts (randomised, 100 agents, seed 0): tilted with the ground between two
    points 0.3 m apart, three of them began with a calf in a bump and failed at step 0."""
    from tumbler_app.sim.rollout import eval_env
    env = eval_env(mode, 100, terrain="uneven8", seed=0, floor_friction=1.0)
    q = env._measure()
    assert q["limb_contacts"].sum() == 0 and not q["trunk_contact"].any()
    assert (q["feet_height"] > 0.0).all() and (q["feet_height"].min(axis=1) < 0.15).all()
    env.close()


def test_hind_stance_starts_on_uneven_ground_stand_on_their_hind_feet():
    """The raised front feet do not count: only standing feet set how high a start sits."""
    env = make(mode="hind", num_envs=64, terrain="uneven8", reset_shares=(0.0, 1.0, 0.0), pushes=False,
               randomize=False, noise=False)
    q = env._measure()
    hind = q["feet_height"][:, 2:]
    assert q["limb_contacts"].sum() == 0 and not q["trunk_contact"].any()
    assert (hind > 0.0).all() and (hind.min(axis=1) < 0.15).all()   # on the plane: up to 0.08


def test_swing_height_penalises_a_low_step_at_touchdown():
    """Dropped from a few cm, each foot's first touchdown costs w * (1 - peak / 0.10)^2 with the
    peak its height at the drop (it only falls); dropped from high enough, every peak clears 10 cm
    and the touchdowns cost nothing."""
    from tumbler_app.rewards import SWING_HEIGHT_M

    def drop(dz):
        env = make(mode="quad", num_envs=4, reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False,
                   noise=False, swing_height=10.0)
        rows = np.arange(4)
        env.set_commands(rows, np.tile([0.5, 0.0, 0.0], (4, 1)))
        env.starts._raise(rows, np.full(4, dz))
        h0 = env._measure()["feet_height"]
        touched = np.zeros((4, 4), bool)
        paid, expected = 0.0, 0.0
        while not touched.all():
            _, _, _, ex = env.step(torch.zeros(4, 12))
            first = env.last_contact & ~touched     # each foot's first touchdown after the drop
            touched |= env.last_contact
            paid += ex["log"]["/reward/swing_height"]
            expected += -10.0 * 0.02 * ((1 - h0 / SWING_HEIGHT_M).clip(0) ** 2 * first).sum(axis=1).mean()
        return paid, expected, h0

    paid, expected, h0 = drop(0.03)
    assert (h0 < SWING_HEIGHT_M).any() and paid < 0
    assert paid == pytest.approx(expected, rel=0.1)
    paid, _, h0 = drop(0.10)
    assert (h0 > SWING_HEIGHT_M).all() and paid == 0.0


def test_touchdown_speed_penalises_a_foot_landing_on_the_move():
    """Dropped from 3 cm, the feet come straight down and their touchdowns cost little;
    dropped gliding forward at 1 m/s, each foot lands at up to that speed (the step's mean, so
    friction may slow it in the step it lands) and costs up to w * dt * v^2."""
    def drop(vx):
        env = make(mode="quad", num_envs=4, reset_shares=(1.0, 0.0, 0.0), pushes=False, randomize=False,
                   noise=False, touchdown_speed=1.0)
        rows = np.arange(4)
        env.set_commands(rows, np.tile([0.5, 0.0, 0.0], (4, 1)))
        env.starts._raise(rows, np.full(4, 0.03))
        env.physics.state[rows, env.physics.qvel.start] = vx
        touched, paid = np.zeros((4, 4), bool), 0.0
        while not touched.all():
            _, _, _, ex = env.step(torch.zeros(4, 12))
            touched |= env.last_contact
            paid += ex["log"]["/reward/touchdown_speed"]
        return paid

    landing = -1.0 * 0.02 * 4 * 1.0 ** 2       # four feet at 1 m/s, per env
    gliding = drop(1.0)
    assert landing <= gliding <= 0.25 * landing     # each foot's speed in [v / 2, v]
    assert abs(drop(0.0)) < 0.2 * abs(gliding)      # straight down: only the feet's splay as the legs take the weight


def test_fall_penalty_is_paid_on_the_step_an_episode_ends_in_a_fall():
    """A hind-mode robot on four legs with zero actions topples or touches down and its episode ends;
    that step pays -w on top of rewards clipped at 0, and no other step does."""
    env = make(mode="hind", num_envs=8, pushes=False, randomize=False, noise=False, fall_penalty=5.0)
    fall_rews, other_rews = [], []
    for _ in range(300):
        _, rew, dones, ex = env.step(torch.zeros(8, 12))
        fell = (dones & ~ex["time_outs"]).numpy()
        fall_rews += rew.numpy()[fell].tolist()
        other_rews += rew.numpy()[~fell].tolist()
    assert fall_rews, "no episode ended in a fall"
    assert max(fall_rews) <= -5.0 + 0.2 and min(fall_rews) >= -5.0
    assert min(other_rews) >= 0.0
