"""The left-right mirror: its maps against the real sensor pipeline (a mirrored MuJoCo state gives
the mirrored observation), and the mirror loss inside PPO."""
import math

import numpy as np
import pytest
import torch

from tumbler_app.learn.config import train_config
from tumbler_app.learn.ppo import TumblerPPO
from tumbler_app.learn.symmetry import Mirror, joint_mirror, mirror_loss
from tumbler_app.sim import observations as ob


def test_maps_are_involutions_and_swap_the_legs():
    m = Mirror()
    for kind, dim in (("obs", 45), ("history", 180), ("action", 12), ("estimate", 6)):
        x = torch.randn(5, dim)
        torch.testing.assert_close(m(kind, m(kind, x)), x)
        assert not torch.allclose(m(kind, x), x)
    source, sign = joint_mirror()
    # FL hip <- -FR hip, FL thigh <- FR thigh; RR calf <- RL calf
    assert (source[0], sign[0]) == (3, -1.0) and (source[1], sign[1]) == (4, 1.0)
    assert (source[11], sign[11]) == (8, 1.0)


def _mirror_state(env, row_from, row_to):
    """Write into row_to the reflection (y -> -y) of row_from's physical state."""
    st = env.physics.state
    src, sgn = joint_mirror()
    st[row_to] = st[row_from]
    base, vel = env.base_qpos, env.base_qvel
    st[row_to, base[1]] *= -1                                   # position y
    w, x, y, z = st[row_from, base[3:7]]
    st[row_to, base[3:7]] = (w, -x, y, -z)                      # R -> S R S
    st[row_to, vel[1]] *= -1                                    # world linear velocity y
    st[row_to, vel[3:6]] = st[row_from, vel[3:6]] * (-1, 1, -1)  # body angular velocity (pseudo-vector)
    st[row_to, env.qadr] = st[row_from, env.qadr[src]] * sgn
    st[row_to, env.vadr] = st[row_from, env.vadr[src]] * sgn
    # both rows: after a step, sensordata is from the last substep's start, one substep behind the state
    env.physics.refresh_sensors(np.array([row_from, row_to]))


def test_a_mirrored_mujoco_state_gives_the_mirrored_observation():
    pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.sim.env import EnvConfig, TumblerEnv
    env = TumblerEnv(EnvConfig(mode="hind", num_envs=2, threads=1, seed=3, randomize=False, noise=False))
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):                      # a generic, moving, tilted state
        env.step(torch.randn(2, 12, generator=gen) * 2)
    _mirror_state(env, 0, 1)
    q = env.measure()
    m = Mirror()
    command = np.array([[0.3, 0.2, -0.4]])
    prev = np.random.default_rng(0).normal(size=(1, 12))
    mirrored_command = command * (1, -1, -1)
    mirrored_prev = m("action", torch.from_numpy(prev)).numpy()
    o0 = ob.build_observation(q["w_local"][:1], q["gravity_body"][:1], command, q["q"][:1], q["qd"][:1], prev,
                              env.q_default)
    o1 = ob.build_observation(q["w_local"][1:], q["gravity_body"][1:], mirrored_command, q["q"][1:], q["qd"][1:],
                              mirrored_prev, env.q_default)
    assert np.abs(o0[0, 3:6] - (0, 0, -1)).max() > 0.05             # really tilted, so gravity y counts
    np.testing.assert_allclose(o1, m("obs", torch.from_numpy(o0)).numpy(), atol=1e-5)
    # the estimator's targets are polar vectors: velocity in the base frame mirrors as (x, -y, z)
    np.testing.assert_allclose(q["v_local"][1], q["v_local"][0] * (1, -1, 1), atol=1e-6)
    env.close()


def test_mirror_loss_is_zero_for_mirrored_actions_and_positive_otherwise():
    m = Mirror()
    a = torch.randn(8, 12)
    assert mirror_loss(a, m("action", a), m) == 0.0
    b = m("action", a) + 0.5
    assert math.isclose(mirror_loss(a, b, m).item(), 0.25, rel_tol=1e-6)


def test_ppo_with_the_mirror_loss_makes_the_policy_more_symmetric():
    from test_learn import StandInEnv, fill_rollout
    env = StandInEnv(64)
    torch.manual_seed(0)
    cfg = train_config(mirror_coef=1.0, learning_rate=1e-2)
    cfg["multi_gpu"] = None
    alg = TumblerPPO.construct_algorithm(env.get_observations(), env, cfg, "cpu")
    with torch.no_grad():               # an asymmetric start: every hip abducts the same way
        alg.actor.mlp[-1].bias[[0, 3, 6, 9]] += 0.5
    gaps = []
    for _ in range(4):
        fill_rollout(alg, env)
        gaps.append(alg.update()["mirror"])
    assert all(math.isfinite(g) for g in gaps) and gaps[-1] < 0.5 * gaps[0]
    with pytest.raises(ValueError, match="mirror_coef"):
        cfg = train_config(mirror_coef=-1.0)
        cfg["multi_gpu"] = None
        TumblerPPO.construct_algorithm(env.get_observations(), env, cfg, "cpu")
