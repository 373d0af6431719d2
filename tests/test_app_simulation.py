"""The app's live simulation: one control step per call, pushes, live mode switches, terrain
changes and recovery from an unstable state, all without a browser."""
from pathlib import Path

import numpy as np
import pytest

from conftest import hold_pose_policy
from tumbler_app.app.simulation import LiveSimulation, clamp_command

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"


@pytest.fixture
def sim():
    return LiveSimulation({"hind": hold_pose_policy, "quad": hold_pose_policy}, "hind", "plane")


def test_commands_are_clamped_to_the_active_modes_trained_ranges():
    # the bipedal policies trained on vx +-0.8, vy +-0.5, yaw +-0.8; the quad policy on +-1 (sim/modes.py)
    assert clamp_command([5.0, -3.0, np.nan], "hind").tolist() == [0.8, -0.5, 0.0]
    assert clamp_command([5.0, -3.0, 9.0], "front").tolist() == [0.8, -0.5, 0.8]
    assert clamp_command([5.0, -3.0, np.nan], "quad").tolist() == [1.0, -1.0, 0.0]
    assert clamp_command([0.3, 0.0, -0.5], "hind").tolist() == [0.3, 0.0, -0.5]


def test_a_step_is_four_physics_steps_and_reaches_the_controller(sim):
    t0 = sim.data.time
    report = sim.step([0.4, -0.2, 9.0])
    assert sim.data.time == pytest.approx(t0 + 4 * 0.005)
    assert report.command.tolist() == [0.4, -0.2, 0.8]      # hind's yaw-rate range ends at 0.8
    # the command the policy saw, decoded from its observation
    np.testing.assert_allclose(report.controller_command, [0.4, -0.2, 0.8], atol=1e-6)
    assert report.events and report.events[0].kind == "reset"


def test_hold_pose_robot_stands_and_truth_is_finite(sim):
    for _ in range(50):
        report = sim.step([0, 0, 0])
    assert 0.2 < sim.data.qpos[2] < 0.4
    for name in ("velocity_true", "com_cop_true", "velocity_estimate", "com_cop_estimate"):
        assert np.isfinite(getattr(report, name)).all(), name
    assert report.on_four_feet and not report.upright   # hind mode, still on four legs


def test_push_is_a_velocity_kick_in_the_heading_frame(sim):
    for _ in range(10):
        sim.step([0, 0, 0])
    sim.push([1.0, 0.0], 1.5)          # "push forward": on four legs the nose gives the heading
    event = sim.take_events()[-1]
    assert event.kind == "push"
    kick = np.subtract(event.data["velocity_after"], event.data["velocity_before"])
    assert np.linalg.norm(kick) == pytest.approx(1.5)
    assert kick[0] == pytest.approx(1.5, abs=0.05)   # the robot faces +x after a reset
    with pytest.raises(ValueError):
        sim.push([0.0, 0.0], 1.0)


def test_mode_switch_swaps_the_policy_without_moving_the_robot(sim):
    for _ in range(10):
        sim.step([0, 0, 0])
    before = sim.data.qpos.copy()
    sim.set_mode("quad")
    np.testing.assert_array_equal(sim.data.qpos, before)
    assert sim.controller.policy is sim.policies["quad"]
    assert sim.step([0, 0, 0]).mode == "quad"
    with pytest.raises(ValueError, match="front"):
        sim.set_mode("front")


def test_unstable_state_is_reset_and_reported(sim):
    sim.step([0, 0, 0])
    sim.data.qvel[0] = 1e6                      # huge velocity
    report = sim.step([0, 0, 0])
    kinds = [e.kind for e in report.events]
    assert "unstable" in kinds and "reset" in kinds
    assert np.abs(sim.data.qvel).max() < 1.0 and np.isfinite(sim.data.qpos).all()
    sim.data.qvel[3] = np.nan                   # NaN: MuJoCo resets by itself, we still report it
    assert "unstable" in [e.kind for e in sim.step([0, 0, 0]).events]


def test_terrain_change_rebuilds_the_model_and_resets(sim):
    version = sim.model_version
    sim.set_terrain("uneven4")
    assert sim.model_version == version + 1 and sim.terrain == "uneven4"
    assert sim.data.qpos[2] > float(sim.ground(0.0, 0.0)) + 0.3
    report = sim.step([0, 0, 0])
    assert [e.kind for e in report.events][-2:] == ["reset", "terrain"]


def turn_upside_down(sim) -> None:
    """A standing quadruped, then on its back 0.2 m up."""
    sim.set_mode("quad")
    sim.step([0, 0, 0])
    sim.data.qpos[3:7] = (0.0, 1.0, 0.0, 0.0)
    sim.data.qpos[2] = 0.2


def test_a_fall_and_a_recovery_are_events(sim):
    turn_upside_down(sim)
    kinds = []
    for _ in range(10):
        kinds += [e.kind for e in sim.step([0, 0, 0]).events]
    assert "fall" in kinds
    sim.data.qpos[2] = 0.34                     # stood back up (teleported, not a reset)
    sim.data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    sim.data.qvel[:] = 0.0
    for _ in range(25):
        kinds += [e.kind for e in sim.step([0, 0, 0]).events]
    assert "recovery" in kinds


def test_a_robot_left_lying_is_put_back_on_its_feet(sim):
    """A policy that does not get up (this one holds its pose) is reset after AUTO_RESET_S lying."""
    from tumbler_app.app.simulation import AUTO_RESET_S
    turn_upside_down(sim)
    events = []
    for _ in range(int(AUTO_RESET_S / 0.02) - 10):
        events += sim.step([0, 0, 0]).events
    assert "fall" in [e.kind for e in events] and "reset" not in [e.kind for e in events]
    for _ in range(20):
        events += sim.step([0, 0, 0]).events
    resets = [e for e in events if e.kind == "reset"]
    assert len(resets) == 1 and resets[0].data["reason"] == f"lay fallen for {AUTO_RESET_S:g} s"
    for _ in range(25):
        report = sim.step([0, 0, 0])
    assert report.upright and 0.2 < sim.data.qpos[2] < 0.4


def _three_modes():
    return LiveSimulation({m: hold_pose_policy for m in ("hind", "front", "quad")}, "hind", "plane")


def test_hind_to_front_goes_through_quad_for_a_second():
    from tumbler_app.sim.modes import VIA_QUAD_S
    sim = _three_modes()
    sim.step([0, 0, 0])
    sim.set_mode("front")
    assert sim.mode == "quad" and sim.pending_mode == "front"
    assert sim.controller.policy is sim.policies["quad"]
    events = sim.take_events()
    assert [e.text for e in events if e.kind == "mode"] == ["mode hind -> quad (on the way to front)"]
    steps = 0
    while sim.mode == "quad":
        events += sim.step([0, 0, 0]).events
        steps += 1
    assert steps == pytest.approx(VIA_QUAD_S / 0.02, abs=1) and sim.pending_mode is None
    assert sim.controller.policy is sim.policies["front"]
    assert [e.text for e in events if e.kind == "mode"][-1] == "mode quad -> front"


def test_a_new_request_or_a_reset_settles_a_switch_on_its_way():
    sim = _three_modes()
    sim.set_mode("front")
    sim.set_mode("quad")          # the user changed their mind: stay on four legs
    for _ in range(100):
        sim.step([0, 0, 0])
    assert sim.mode == "quad" and sim.pending_mode is None
    sim.set_mode("hind")
    sim.set_mode("front")
    sim.reset("button")           # back in the quadruped stance: the target takes over at once
    assert sim.mode == "front" and sim.pending_mode is None


@pytest.mark.artifacts
@pytest.mark.skipif(not all((CHECKPOINTS / f"{m}.pt").is_file() for m in ("hind", "front", "quad")),
                    reason="needs the shipped hind, front and quad policies")
@pytest.mark.parametrize("start, target", [("hind", "front"), ("front", "hind")])
def test_the_shipped_robot_rears_up_the_other_way_without_a_fall(start, target):
    from tumbler_app.learn.checkpoint import load_policy
    policies = {m: load_policy(CHECKPOINTS / f"{m}.pt") for m in ("hind", "front", "quad")}
    sim = LiveSimulation(policies, start, "plane")
    for _ in range(150):                           # stand up in the start mode
        report = sim.step([0.2, 0, 0])
    assert report.upright and report.mode == start
    sim.set_mode(target)
    kinds, modes = [], []
    for _ in range(250):                           # 1 s on four legs, then 4 s to rear up
        report = sim.step([0.2, 0, 0])
        kinds += [e.kind for e in report.events]
        modes.append(report.mode)
    assert modes[0] == "quad" and modes[-1] == target
    assert "reset" not in kinds and "fall" not in kinds and report.upright and not report.fallen


@pytest.mark.artifacts
@pytest.mark.parametrize("mode", ["front"])
def test_a_fallen_bipedal_robot_is_got_up_by_the_quad_policy_and_rears_up_again(mode):
    """The shipped front policy cannot get up by itself: lying, it hands over to quad.pt, which
    gets the robot onto four feet, and front.pt then rears up again, with no reset."""
    from tumbler_app.learn.checkpoint import load_policy
    policies = {m: load_policy(CHECKPOINTS / f"{m}.pt") for m in (mode, "quad")}
    sim = LiveSimulation(policies, mode, "plane")
    sim.step([0, 0, 0])
    sim.data.qpos[3:7] = (0.7071, 0.7071, 0.0, 0.0)      # on its side, 0.2 m up
    sim.data.qpos[2] = 0.2
    texts, modes = [], []
    for _ in range(int(10.0 / 0.02)):
        report = sim.step([0, 0, 0])
        texts += [e.text for e in report.events]
        modes.append(report.mode)
    assert f"mode {mode} -> quad (getting up for {mode})" in texts
    assert f"mode quad -> {mode}" in texts
    assert not any(t.startswith("reset (lay") for t in texts)
    assert report.mode == mode and report.upright


# --- click pushes: a force at a point on the robot --------------------------------------------
def _side_of_trunk(sim):
    """A ray from 1 m to the robot's right (-y), level with the trunk, looking at it (+y)."""
    trunk = sim.data.xpos[sim.trunk_id]
    return trunk + np.array([0.0, -1.0, 0.0]), np.array([0.0, 1.0, 0.0])


def _com_velocity(sim):
    import mujoco
    mujoco.mj_forward(sim.model, sim.data)     # velocities of this state, not the last substep's
    mujoco.mj_subtreeVel(sim.model, sim.data)
    return sim.data.subtree_linvel[1].copy()


def test_a_ray_finds_the_robot_and_never_the_ground(sim):
    for _ in range(5):
        sim.step([0, 0, 0])
    origin, direction = _side_of_trunk(sim)
    body, point = sim.ray_hit(origin, 3 * direction)            # the direction need not be a unit vector
    assert body == sim.trunk_id
    trunk = sim.data.xpos[sim.trunk_id]
    assert point[1] < trunk[1] and abs(point[2] - trunk[2]) < 1e-6 and abs(point[0] - trunk[0]) < 1e-6
    assert sim.ray_hit(trunk + [1.0, 1.0, 1.0], [0.0, 0.0, -1.0]) is None        # straight onto the ground
    assert sim.ray_hit(origin, -direction) is None                               # away from the robot
    assert sim.ray_hit(origin, [0.0, 0.0, 0.0]) is None


def test_a_force_push_gives_the_whole_robot_the_sliders_velocity_change():
    """Weightless and off the ground, so nothing but the push changes the robot's momentum: after
    the 0.1 s force the centre of mass moves at exactly the asked velocity change, and a push off
    the centre of mass has also set the robot turning."""
    sim = LiveSimulation({"hind": hold_pose_policy, "quad": hold_pose_policy}, "hind", "plane")
    sim.model.opt.gravity[:] = 0.0
    sim.data.qpos[2] = 1.5
    import mujoco
    mujoco.mj_forward(sim.model, sim.data)
    sim.step([0, 0, 0])
    origin, direction = _side_of_trunk(sim)
    origin = origin + np.array([0.06, 0.0, 0.0])             # towards the nose: off the centre of mass
    body, point = sim.ray_hit(origin, direction)
    v0, yaw0 = _com_velocity(sim), sim.data.qvel[5]
    sim.push_at(body, point, direction[:2], 1.2)
    event = sim.take_events()[-1]
    assert event.kind == "push" and event.data["body"] == "trunk" and event.data["magnitude"] == 1.2
    np.testing.assert_allclose(event.data["at"], point)
    assert event.data["force_n"] == pytest.approx(sim.robot_mass * 1.2 / 0.1)
    for _ in range(4):
        sim.step([0, 0, 0])
    assert _com_velocity(sim)[1] - v0[1] < 1.0                  # still pushing after 4 of 5 steps
    sim.step([0, 0, 0])
    np.testing.assert_allclose(_com_velocity(sim) - v0, [0.0, 1.2, 0.0], atol=2e-3)
    assert sim.data.qvel[5] - yaw0 > 0.2                       # pushed +y ahead of the CoM: turns left
    sim.step([0, 0, 0])
    np.testing.assert_allclose(_com_velocity(sim) - v0, [0.0, 1.2, 0.0], atol=2e-3)   # and then it stops
    assert not sim.data.qfrc_applied.any()


def test_a_force_push_on_a_standing_robot_moves_it_along_the_push(sim):
    """On its feet the ground's friction takes some of the push; most of it remains."""
    twin = LiveSimulation({"hind": hold_pose_policy, "quad": hold_pose_policy}, "hind", "plane")
    for s in (sim, twin):
        for _ in range(30):
            s.step([0, 0, 0])
    np.testing.assert_array_equal(sim.data.qvel, twin.data.qvel)
    origin, direction = _side_of_trunk(sim)
    sim.push_at(*sim.ray_hit(origin, direction), direction[:2], 1.0)
    for _ in range(5):
        sim.step([0, 0, 0])
        twin.step([0, 0, 0])
    change = sim.data.qvel[:2] - twin.data.qvel[:2]
    assert 0.7 < change[1] < 1.1 and abs(change[0]) < 0.1, change
    sim.reset("test")                                           # a reset ends a push still acting
    assert sim._force_push is None and not sim.data.qfrc_applied.any()
