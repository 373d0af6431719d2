"""Reward terms against hand-computed cases, and the mode tables."""
import numpy as np
import pytest

from tumbler_app import rewards as R


def inputs(**kw):
    b = 2
    base = dict(mode="hind", command=np.zeros((b, 3)), vel_heading=np.zeros((b, 3)), yaw_rate=np.zeros(b),
                vel_up=np.zeros(b), ang_vel_tilt=np.zeros((b, 2)), action=np.zeros((b, 12)),
                prev_action=np.zeros((b, 12)), q_dev=np.zeros((b, 12)), up_cos=np.ones(b),
                base_height=np.full(b, 0.55), target_height=0.55, feet_force=np.zeros((b, 4)),
                feet_contact=np.zeros((b, 4), bool), first_contact=np.zeros((b, 4), bool),
                air_time=np.zeros((b, 4)), lifted=np.array([True, True, False, False]),
                collisions=np.zeros(b), theta=np.zeros(b), pendulum_length=np.full(b, 0.5), handle=np.zeros(b),
                gravity_body=np.tile([0.0, 0.0, -1.0], (b, 1)), prev_roll_potential=np.zeros(b))
    base.update(kw)
    return R.RewardInputs(**base)


def test_tracking_is_one_at_zero_error_and_gaussian_otherwise():
    s = inputs(command=np.array([[0.5, 0, 0], [0.5, 0, 0]]), vel_heading=np.array([[0.5, 0, 0], [0.0, 0, 0]]))
    np.testing.assert_allclose(R.tracking_lin_vel(s), [1.0, np.exp(-0.25 / R.TRACKING_SIGMA["hind"])])


def test_lifted_foot_force_counts_only_lifted_feet():
    s = inputs(feet_force=np.array([[10.0, 5.0, 60.0, 60.0], [0, 0, 60, 60]]))
    np.testing.assert_allclose(R.lifted_foot_force(s), [15.0, 0.0])


def test_orientation_is_one_sided():
    s = inputs(up_cos=np.array([1.0, -1.0]))
    np.testing.assert_allclose(R.orientation(s), [1.0, 0.0])


def test_air_time_rewards_long_steps_of_stance_feet_when_moving():
    s = inputs(command=np.array([[0.5, 0, 0], [0.0, 0, 0]]), first_contact=np.array([[True, False, True, False]] * 2),
               air_time=np.array([[0.9, 0, 0.5, 0]] * 2))
    # only the rear (stance) foot counts in hind mode: 0.5 - 0.3; no reward without a command
    np.testing.assert_allclose(R.feet_air_time(s), [0.2, 0.0])


def test_stability_terms_follow_the_equations():
    th = np.array([0.2, 0.0])
    s = inputs(theta=th, pendulum_length=np.array([0.5, 0.5]), handle=np.array([0.1, 0.0]))
    np.testing.assert_allclose(R.vhip_angle(s), th ** 2)
    np.testing.assert_allclose(R.vhip_acceleration(s), np.sin(th) ** 2 / 0.25)
    np.testing.assert_allclose(R.cart_table_handle(s), [0.1, 0.0])


def test_quad_has_no_lifting_terms_and_ablations_drop_groups():
    assert "lifted_foot_force" not in R.SCALES["quad"] and "lifted_foot_force" in R.SCALES["hind"]
    for group in ("r3", "r5"):
        t = R.scales_for("hind", f"no-{group}")
        assert not set(R.GROUPS[group]) & set(t)
        assert set(R.GROUPS["r1"]) <= set(t)
    with pytest.raises(ValueError):
        R.scales_for("hind", "no-r9")
    assert set(R.TERMS) == {t for g in R.GROUPS.values() for t in g}


def test_total_is_scaled_by_dt_and_clipped_at_zero():
    s = inputs(collisions=np.array([100.0, 0.0]))
    total, parts = R.total_reward(s, R.SCALES["hind"], 0.02)
    assert total[0] == 0.0 and total[1] > 0
    assert set(parts) == set(R.SCALES["hind"])


def gravity_rolled(roll, pitch=0.0):
    """Unit gravity in the base frame of a trunk pitched nose-up by `pitch`, then rolled about its
    long axis by `roll` (radians)."""
    g_pitched = np.array([-np.sin(pitch), 0.0, -np.cos(pitch)])
    c, s = np.cos(roll), np.sin(roll)
    return np.array([g_pitched[0], g_pitched[2] * -s, g_pitched[2] * c])


def test_roll_potential_is_zero_belly_down_at_any_pitch_and_minus_one_on_the_back():
    g = np.array([gravity_rolled(0.0), gravity_rolled(0.0, np.pi / 2), gravity_rolled(0.0, -np.pi / 4),
                  gravity_rolled(np.pi / 2), gravity_rolled(-np.pi / 2), gravity_rolled(np.pi),
                  gravity_rolled(np.pi / 3), gravity_rolled(np.pi / 3, np.pi / 6)])
    phi = R.roll_potential(g)
    # closed form -(1 - cos roll) / 2 * cos(pitch): 0 on four feet, reared up or nose-down; 1/2 on a
    # side; 1 on the back; 1/4 at 60 deg of roll, shrunk by cos 30 deg when also pitched
    np.testing.assert_allclose(phi, [0, 0, 0, -0.5, -0.5, -1.0, -0.25, -0.25 * np.cos(np.pi / 6)], atol=1e-12)


def test_righting_telescopes_over_a_roll_and_escapes_the_clip():
    rolls = np.linspace(np.pi, 0.0, 11)             # from the back onto the belly
    phis = [R.roll_potential(np.array([gravity_rolled(r)] * 2)) for r in rolls]
    collisions = np.array([100.0, 0.0])             # row 0's clipped part is 0
    scales = R.scales_for("hind", righting_weight=2.0)
    w = scales["righting"]
    paid = 0.0
    for prev, now in zip(rolls[:-1], rolls[1:]):
        s = inputs(gravity_body=np.array([gravity_rolled(now)] * 2), collisions=collisions,
                   prev_roll_potential=R.roll_potential(np.array([gravity_rolled(prev)] * 2)))
        total, parts = R.total_reward(s, scales, 0.02)
        paid += total[0]
    np.testing.assert_allclose(paid, w * (phis[-1][0] - phis[0][0]))    # = w: the roll is paid in full
    # lying still pays nothing, and rolling over onto the back costs what getting up paid
    lying = inputs(gravity_body=np.array([gravity_rolled(np.pi)] * 2), collisions=collisions,
                   prev_roll_potential=np.full(2, -1.0))
    assert R.total_reward(lying, scales, 0.02)[0][0] == 0.0
    falling = inputs(gravity_body=np.array([gravity_rolled(np.pi)] * 2), collisions=collisions)
    np.testing.assert_allclose(R.total_reward(falling, scales, 0.02)[0][0], -w)
    # opt-in: the shipped tables have no righting term; a negative weight is refused
    assert all("righting" not in R.scales_for(m) for m in ("hind", "front", "quad"))
    with pytest.raises(ValueError, match="righting"):
        R.scales_for("hind", righting_weight=-1.0)
