"""Reward terms against hand-computed cases, and the mode tables."""
import numpy as np
import pytest

from tumbler_app import rewards as R


def inputs(b=2, **kw):
    base = dict(mode="hind", command=np.zeros((b, 3)), vel_heading=np.zeros((b, 3)), yaw_rate=np.zeros(b),
                vel_up=np.zeros(b), ang_vel_tilt=np.zeros((b, 2)), action=np.zeros((b, 12)),
                prev_action=np.zeros((b, 12)), q_dev=np.zeros((b, 12)), up_cos=np.ones(b),
                base_height=np.full(b, 0.55), target_height=0.55, feet_force=np.zeros((b, 4)),
                feet_contact=np.zeros((b, 4), bool), first_contact=np.zeros((b, 4), bool),
                air_time=np.zeros((b, 4)), swing_peak=np.zeros((b, 4)), touchdown_speed=np.zeros((b, 4)),
                lifted=np.array([True, True, False, False]),
                collisions=np.zeros(b), shin_clearance=np.full((b, 4), 0.1), friction_ratio=np.zeros((b, 4)), theta=np.zeros(b), pendulum_length=np.full(b, 0.5), handle=np.zeros(b),
                gravity_body=np.tile([0.0, 0.0, -1.0], (b, 1)), prev_roll_potential=np.zeros(b), fell=np.zeros(b, bool))
    base.update(kw)
    return R.RewardInputs(**base)


def test_tracking_is_one_at_zero_error_and_gaussian_otherwise():
    s = inputs(command=np.array([[0.5, 0, 0], [0.5, 0, 0]]), vel_heading=np.array([[0.5, 0, 0], [0.0, 0, 0]]))
    np.testing.assert_allclose(R.tracking_lin_vel(s), [1.0, np.exp(-0.25 / R.TRACKING_SIGMA["hind"])])
    s.tracking_sigma = 0.25     # a stage's own width in place of the mode's
    np.testing.assert_allclose(R.tracking_lin_vel(s), [1.0, np.exp(-1.0)])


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
    # the shin penalty is opt-in, a penalty, and refuses a negative weight
    assert "shin_clearance" not in R.scales_for("hind")
    assert R.scales_for("hind", shin_weight=2.0)["shin_clearance"] == -2.0
    with pytest.raises(ValueError, match="shin"):
        R.scales_for("hind", shin_weight=-1.0)
    assert "swing_height" not in R.scales_for("hind")
    assert R.scales_for("hind", swing_weight=20.0)["swing_height"] == -20.0
    with pytest.raises(ValueError, match="swing"):
        R.scales_for("hind", swing_weight=-1.0)
    assert set(R.TERMS) == {t for g in R.GROUPS.values() for t in g}


def test_total_is_scaled_by_dt_and_clipped_at_zero():
    """A two-term table worked out by hand: orientation 3.0 x 1 (upright), collision -1.0 x
    contacts; the total is (3 - contacts) * dt, clipped at 0, and each logged part is the batch
    mean of w * term * dt (before the clip)."""
    s = inputs(b=3, collisions=np.array([1.0, 2.0, 5.0]))
    total, parts = R.total_reward(s, {"orientation": 3.0, "collision": -1.0}, 0.02)
    np.testing.assert_allclose(total, [0.04, 0.02, 0.0], atol=1e-15)       # (3 - 5) * 0.02 < 0 -> 0
    assert parts == pytest.approx({"orientation": 0.06, "collision": -0.02 * 8 / 3})
    # the same state at half the time step pays exactly half
    half, _ = R.total_reward(s, {"orientation": 3.0, "collision": -1.0}, 0.01)
    np.testing.assert_allclose(half, [0.02, 0.01, 0.0], atol=1e-15)


def test_total_with_the_hind_table_at_rest():
    """Standing still, upright at the target height, zero command: of the hind table's terms only
    the two tracking terms, orientation and standing_tall are 1, the rest 0; one limb contact
    takes the collision scale off, and a hundred clip the total to 0."""
    table = R.SCALES["hind"]
    s = inputs(collisions=np.array([1.0, 100.0]))
    total, parts = R.total_reward(s, table, 0.02)
    ones = table["tracking_lin_vel"] + table["tracking_ang_vel"] + table["orientation"] + table["standing_tall"]
    np.testing.assert_allclose(total, [(ones + table["collision"]) * 0.02, 0.0])
    assert ones + table["collision"] > 0                       # row 0 is not clipped
    assert set(parts) == set(table)
    zero = set(table) - {"tracking_lin_vel", "tracking_ang_vel", "orientation", "standing_tall", "collision"}
    assert all(parts[k] == 0.0 for k in zero)
    assert parts["standing_tall"] == pytest.approx(table["standing_tall"] * 0.02)
    assert parts["collision"] == pytest.approx(table["collision"] * 50.5 * 0.02)


# Every term on small hand-made batches: (term, overrides of the at-rest hind inputs, expected),
# the expected values worked out by hand from the docstring equations, not from the code.
E = np.exp
TERM_CASES = [
    # exp(-|c_xy - v_xy|^2 / sigma) * ((1 + cos) / 2)^2, sigma 0.1 on two legs, 0.25 on four
    ("tracking_lin_vel", dict(command=np.array([[0.5, 0, 0], [0.5, 0, 0]]),
                              vel_heading=np.array([[0.3, 0.1, 0.9], [0.5, 0, 0]]), up_cos=np.array([1.0, 0.0])),
     [E(-0.5), 0.25]),
    ("tracking_lin_vel", dict(mode="quad", lifted=np.zeros(4, bool), command=np.array([[0.5, 0, 0], [0, 0, 0]]),
                              vel_heading=np.array([[0.0, 0, 0], [0.0, 0.5, 0]])),
     [E(-1.0), E(-1.0)]),
    # exp(-(c_yaw - w_z)^2 / 0.25) * orientation
    ("tracking_ang_vel", dict(command=np.array([[0, 0, 1.0], [0, 0, 0]]), yaw_rate=np.array([0.5, 0.0]),
                              up_cos=np.array([1.0, -1.0])),
     [E(-1.0), 0.0]),
    ("collision", dict(collisions=np.array([3, 0])), [3.0, 0.0]),
    ("lin_vel_up", dict(vel_up=np.array([0.5, -2.0])), [0.25, 4.0]),
    ("ang_vel_tilt", dict(ang_vel_tilt=np.array([[0.3, 0.4], [1.0, -2.0]])), [0.25, 5.0]),
    ("action_rate", dict(action=np.vstack([np.full(12, 0.5), np.eye(12)[0]]),
                         prev_action=np.vstack([np.zeros(12), -np.eye(12)[0]])),
     [3.0, 4.0]),
    # rear hips (joints 6 and 9) weigh 3, the other ten 1
    ("joint_deviation", dict(q_dev=np.vstack([np.full(12, 0.1), -0.2 * np.eye(12)[6] + 0.1 * np.eye(12)[1]])),
     [1.6, 0.7]),
    ("orientation", dict(up_cos=np.array([0.0, 0.5])), [0.25, 0.5625]),
    ("lifted_foot_force", dict(feet_force=np.array([[10.0, 5.0, 60.0, 60.0], [0.0, 3.0, 100.0, 0.0]])), [15.0, 3.0]),
    ("lifted_foot_force", dict(mode="front", lifted=np.array([False, False, True, True]),
                               feet_force=np.array([[10.0, 5.0, 60.0, 60.0], [0.0, 3.0, 100.0, 0.0]])),
     [120.0, 100.0]),
    # stance feet touching down: (t_air - 0.3) each on two legs, only while moving
    ("feet_air_time", dict(command=np.array([[0.5, 0, 0], [0.0, 0.3, 0]]),
                           first_contact=np.array([[False, False, True, True], [True, False, False, True]]),
                           air_time=np.array([[0.0, 0.0, 0.5, 0.6], [0.9, 0.0, 0.0, 0.1]])),
     [0.5, -0.2]),
    ("feet_air_time", dict(command=np.array([[0.05, 0.05, 1.0], [0.5, 0, 0]]),
                           first_contact=np.array([[False, False, True, True], [False, False, False, True]]),
                           air_time=np.array([[0.0, 0.0, 0.5, 0.6], [0.0, 0.0, 0.9, 0.4]])),
     [0.0, 0.1]),
    ("feet_air_time", dict(mode="quad", lifted=np.zeros(4, bool), command=np.array([[0.5, 0, 0], [0.5, 0, 0]]),
                           first_contact=np.array([[True, True, False, False], [False, False, False, False]]),
                           air_time=np.array([[0.35, 0.25, 0.0, 0.0], [0.4, 0.4, 0.4, 0.4]])),
     [0.1, 0.0]),
    # stance feet touching down after a swing that peaked under 10 cm: (1 - peak / 0.10)^2 each, only
    # while moving; a lifted foot's touchdown and a swing over the height cost nothing
    ("swing_height", dict(command=np.array([[0.5, 0, 0], [0.5, 0, 0]]),
                          first_contact=np.array([[True, False, True, True], [False, False, True, False]]),
                          swing_peak=np.array([[0.0, 0.0, 0.05, 0.08], [0.0, 0.0, 0.14, 0.02]])),
     [0.25 + 0.04, 0.0]),
    ("swing_height", dict(command=np.zeros((2, 3)), first_contact=np.ones((2, 4), bool),
                          swing_peak=np.zeros((2, 4))), [0.0, 0.0]),
    # stance feet touching down: their squared horizontal speed, only while moving; a foot still in
    # the air and a lifted foot (the hind mode's front feet) cost nothing
    ("touchdown_speed", dict(command=np.array([[0.5, 0, 0], [0.0, 0, 0]]),
                             first_contact=np.array([[True, False, True, False], [True, True, True, True]]),
                             touchdown_speed=np.array([[0.5, 2.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]])),
     [1.0, 0.0]),
    ("base_height", dict(base_height=np.array([0.45, 0.6])), [0.01, 0.0025]),
    ("standing_tall", dict(base_height=np.array([0.45, 0.55])), [E(-1.0), 1.0]),
    ("standing_tall", dict(base_height=np.array([0.75, 0.35])), [E(-4.0), E(-4.0)]),
    # exactly one stance foot down, moving, upright; a lifted foot down does not count as stance
    ("single_support", dict(command=np.array([[0.5, 0, 0], [0.5, 0, 0]]),
                            feet_contact=np.array([[True, False, True, False], [False, False, True, True]])),
     [1.0, 0.0]),
    ("single_support", dict(command=np.array([[0.0, 0, 0.5], [0.5, 0, 0]]), up_cos=np.array([1.0, 0.5]),
                            feet_contact=np.array([[False, False, False, True], [False, False, True, False]])),
     [0.0, 0.0]),
    # (1 - c / 3 cm)^2 per shin below 3 cm: touching (c <= 0) is 1, a third of the way 4/9
    ("shin_clearance", dict(shin_clearance=np.array([[0.1, 0.1, 0.0, 0.02], [-0.01, 0.03, 0.05, 0.1]])),
     [1.0 + 1.0 / 9.0, 1.0]),
    # what each loaded foot leans past 0.15 of its normal force: 0.25 -> 0.1, 0.15 and below -> 0
    ("friction_demand", dict(friction_ratio=np.array([[0.25, 0.1, 0.0, 0.65], [0.15, 0.0, 0.0, 0.0]])),
     [0.1 + 0.5, 0.0]),
    ("vhip_angle", dict(theta=np.array([0.3, -0.2])), [0.09, 0.04]),
    # sin^2(theta) / max(L, 0.05)^2
    ("vhip_acceleration", dict(theta=np.array([np.pi / 6, np.pi / 2]), pendulum_length=np.array([0.5, 0.01])),
     [1.0, 400.0]),
    ("cart_table_handle", dict(handle=np.array([0.1, 0.02])), [0.1, 0.02]),
    # phi(s') - phi(s): belly-down (phi 0) from the back (-1); onto a side (-1/2) from belly-down
    ("righting", dict(gravity_body=np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]),
                      prev_roll_potential=np.array([-1.0, 0.0])),
     [1.0, -0.5]),
    # 1 where the episode ends in a fall this step
    ("termination", dict(fell=np.array([True, False])), [1.0, 0.0]),
]


@pytest.mark.parametrize("term, overrides, expected", TERM_CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(TERM_CASES)])
def test_every_term_against_hand_computed_values(term, overrides, expected):
    np.testing.assert_allclose(R.TERMS[term](inputs(**overrides)), expected, rtol=1e-9, atol=1e-12)


def test_every_term_has_a_hand_computed_case():
    assert {c[0] for c in TERM_CASES} == set(R.TERMS)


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


def test_fall_penalty_is_opt_in_and_survives_the_positive_clip():
    assert "termination" not in R.scales_for("hind")
    scales = R.scales_for("hind", fall_weight=5.0)
    assert scales["termination"] == -5.0
    with pytest.raises(ValueError, match="fall"):
        R.scales_for("hind", fall_weight=-1.0)
    # robot 0 falls, robot 1 times out standing: the clipped sum is >= 0 for both, and only the fall pays -5
    s = inputs(fell=np.array([True, False]))
    with_fall, parts = R.total_reward(s, scales, 0.02)
    without, _ = R.total_reward(s, R.scales_for("hind"), 0.02)
    np.testing.assert_allclose(with_fall - without, [-5.0, 0.0])
    assert parts["termination"] == pytest.approx(-2.5)
