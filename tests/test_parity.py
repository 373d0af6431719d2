"""One state, two readers: the training env (batched, from sensors) and the deployment side
(Controller and TruthProbe, from one MjData) must see the same observation and the same truth,
or a checkpoint would not run on "your own MJCF" as it ran in training."""
import mujoco
import numpy as np
import pytest
import torch

from conftest import hold_pose_policy
from tumbler_app.control import Controller, TruthProbe
from tumbler_app.robot import build_model, build_spec, names
from tumbler_app.sim.env import EnvConfig, TumblerEnv
from tumbler_app.sim.stepper import STATE_SPEC


@pytest.mark.parametrize("terrain", ["plane", "uneven4"])
def test_env_and_controller_read_one_state_alike(terrain):
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=4, threads=1, seed=3, terrain=terrain, randomize=False,
                               noise=False, pushes=False))
    gen = torch.Generator().manual_seed(0)
    for _ in range(30):                           # a generic state: moving, some feet loaded
        env.step(torch.randn(4, 12, generator=gen) * 0.3)
    i = int(np.argmax(env.measure()["feet_contact"].sum(1)))
    # the sensors of the state itself (mj_step reports the one before), from the same solver start
    # as a fresh MjData: with 4 solver iterations the contact forces depend on the warm start
    # and the same servo targets (the contact forces depend on the actuator forces too)
    ctrl = env._latency_control()[i, -1]
    env.physics.datas[0].qacc_warmstart[:] = 0.0
    env.physics.datas[0].ctrl[env.index.actuator_ids] = ctrl
    env.physics.refresh_sensors(np.array([i]))
    q = env.measure()
    env._write_observations(q)
    model, data = env.model, mujoco.MjData(env.model)
    mujoco.mj_setState(model, data, env.physics.state[i], STATE_SPEC)
    data.ctrl[env.index.actuator_ids] = ctrl
    mujoco.mj_forward(model, data)

    controller = Controller(model, hold_pose_policy)
    controller.prev_action[:] = env.actions[i]
    np.testing.assert_allclose(controller.observe(data, env.commands[i])[0], env.clean_obs[i], atol=1e-5)

    truth = TruthProbe(model, env.ground).measure(data, "hind")
    assert q["feet_contact"][i].any()
    np.testing.assert_array_equal(truth.feet_contact, q["feet_contact"][i])
    np.testing.assert_allclose(truth.body_velocity, q["v_local"][i], atol=1e-6)
    np.testing.assert_allclose(truth.com, q["com"][i], atol=1e-9)
    np.testing.assert_allclose(truth.cop, q["cop"][i], atol=1e-5)
    np.testing.assert_allclose(truth.com_cop_base, q["c_base"][i], atol=1e-5)
    assert truth.theta == pytest.approx(q["theta"][i], abs=1e-5)
    assert truth.handle == pytest.approx(q["handle"][i], abs=1e-5)
    assert truth.up_cos == pytest.approx(q["up_cos"][i], abs=1e-9)


def test_airborne_truth_takes_the_ground_under_the_com():
    model = build_model("plane")
    data = mujoco.MjData(model)
    data.qpos[2] = 2.0                            # high in the air: no foot loaded
    mujoco.mj_forward(model, data)
    truth = TruthProbe(model).measure(data, "quad")
    assert not truth.feet_contact.any()
    np.testing.assert_allclose(truth.cop, [truth.com[0], truth.com[1], 0.0], atol=1e-12)


def _torque_motor_go1() -> mujoco.MjModel:
    """The same Go1 with torque motors in place of the position servos (torque limits kept)."""
    spec = build_spec("plane")
    for actuator in spec.actuators:
        limit = list(actuator.forcerange)
        actuator.set_to_motor()
        actuator.ctrllimited, actuator.ctrlrange = 1, limit
        actuator.forcelimited = 0
    return spec.compile()


def test_torque_motors_driven_through_the_controllers_pd_move_like_the_servos():
    runs = {}
    for name, model in (("servo", build_model("plane")), ("motor", _torque_motor_go1())):
        data = mujoco.MjData(model)
        data.qpos[2] = 0.36
        data.qpos[7:19] = names.DEFAULT_POSE
        mujoco.mj_forward(model, data)
        controller = Controller(model, hold_pose_policy)
        assert controller.position_servo.all() == (name == "servo")
        heights, joints = [], []
        for _ in range(100):                      # 2 s: drop onto the feet and hold the pose
            controller.step(data, np.zeros(3))
            mujoco.mj_step(model, data, nstep=controller.substeps)
            heights.append(data.qpos[2])
            joints.append(data.qpos[7:19].copy())
        runs[name] = np.array(heights), np.array(joints)
    (h_servo, q_servo), (h_motor, q_motor) = runs["servo"], runs["motor"]
    # the PD is applied once per 20 ms control step instead of every 5 ms, so the motion is close,
    # not equal: within 1 cm of base height and 0.05 rad per joint over the whole 2 s
    assert np.abs(h_servo - h_motor).max() < 0.01
    assert np.abs(q_servo - q_motor).max() < 0.05
    assert 0.2 < h_motor[-1] < 0.4                # and it stands


class _Recorder:
    """A policy that asks for one fixed action and keeps what it was shown."""

    def __init__(self, action):
        self.action, self.seen = np.asarray(action, np.float32), []

    def __call__(self, obs, history):
        self.seen.append((np.array(obs, copy=True), np.array(history, copy=True)))
        batch = np.asarray(obs).shape[0]
        return np.tile(self.action, (batch, 1)), np.zeros((batch, 6), np.float32)


def test_a_switched_policy_reads_a_zero_previous_action_in_the_env_and_in_the_controller():
    """A mode switch hands the new policy a previous action of zero (its training episodes begin
    so) and the history as it was: the eval's Runner and the app's Controller alike."""
    from tumbler_app.sim import observations as ob
    from tumbler_app.sim.rollout import Runner
    a = np.linspace(-1.0, 1.0, 12)
    shown = {}
    env = TumblerEnv(EnvConfig(mode="quad", num_envs=2, threads=1, seed=0, randomize=False, noise=False,
                               pushes=False))
    old, new = _Recorder(a), _Recorder(np.zeros(12))
    run = Runner(env, old)
    for _ in range(5):
        run.step()
    run.hand_over(new)
    run.step()
    shown["env"] = new.seen[0]
    model = build_model("plane")
    data = mujoco.MjData(model)
    data.qpos[2] = 0.36
    data.qpos[7:19] = names.DEFAULT_POSE
    mujoco.mj_forward(model, data)
    old, new = _Recorder(a), _Recorder(np.zeros(12))
    controller = Controller(model, old)
    for _ in range(5):
        controller.step(data, np.zeros(3))
        mujoco.mj_step(model, data, nstep=controller.substeps)
    controller.set_policy(new)
    controller.step(data, np.zeros(3))
    shown["controller"] = new.seen[0]
    for side, (obs, history) in shown.items():
        frames = history[0].reshape(ob.HISTORY_LEN, ob.OBS_DIM)
        assert not obs[0, ob.ACTION_SLOT].any(), side                     # no action of the old policy
        np.testing.assert_array_equal(frames[-1], obs[0], err_msg=side)    # the newest frame is o_t
        np.testing.assert_allclose(frames[:-1, ob.ACTION_SLOT], np.tile(a, (3, 1)), err_msg=side)   # the past stays
