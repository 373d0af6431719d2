"""The real-time loop, ticked by hand (no browser): requests from the panel, pause and single
step, clamping, live mode and terrain switches, and failures that must not stop the loop."""
import numpy as np
import pytest

from tumbler_app.app.app import TumblerApp
from tumbler_app.app.policies import load_all


@pytest.fixture
def app(untrained_checkpoints, port):
    app = TumblerApp(load_all(untrained_checkpoints), "hind", "plane", port=port)
    yield app
    app.close()


def test_ticks_step_the_simulation_and_show_the_untrained_card(app):
    for _ in range(3):
        app.tick()
    assert app.last_report.step == 3
    assert "UNTRAINED" in app.readouts.status.content
    assert app.panel.mode_buttons["front"].disabled          # no front.pt in the folder
    assert app.panel.mode_buttons["quad"].disabled is False


def test_a_failing_request_is_reported_and_the_loop_goes_on(app, monkeypatch):
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    app.inbox.post("broken button", lambda: 1 / 0)
    app.tick()
    app.tick()
    assert shown and "broken button" in shown[0][0] and "ZeroDivisionError" in shown[0][1]
    assert app.last_report.step == 2


def test_a_failing_gui_callback_never_raises(app, monkeypatch):
    from tumbler_app.app.notices import guarded

    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append(title))
    guarded(app.notifier, "demo")(lambda event: [][1])(None)
    assert shown == ["demo failed"]


def test_pause_and_single_step(app):
    app.tick()
    app.panel.toggle_pause()
    assert app.paused and app.panel.pause_button.label == "Resume" and not app.panel.step_button.disabled
    app.tick()
    app.tick()
    assert app.last_report.step == 1
    app._actions().single_step()
    app.tick()
    app.tick()
    assert app.last_report.step == 2
    app.panel.toggle_pause()
    app.tick()
    assert app.last_report.step == 3


def test_out_of_range_gui_values_are_clamped(app):
    app.panel.vx.value = 7.0
    app.panel.yaw.value = -3.0
    app.panel.push_strength.value = 50.0
    app.tick()
    assert app.last_report.command.tolist() == [0.8, 0.0, -0.8]     # the hind policy's trained range
    assert app.panel.vx.value == 0.8 and app.panel.yaw.value == -0.8   # the sliders show it
    assert app.panel._strength() == 3.0


@pytest.mark.parametrize("typed, expected", [(1e9, 3.0), (-5.0, 0.1), (float("nan"), 0.1)])
def test_a_typed_push_strength_outside_the_range_is_clamped_with_a_notice(app, monkeypatch, typed, expected):
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append(title))
    app.panel.push_strength.value = typed
    assert app.panel._strength() == expected and app.panel.push_strength.value == expected
    assert shown == ["Push strength clamped"]
    assert app.panel._strength() == expected and len(shown) == 1      # once: the slider now holds it



def test_mode_switch_and_terrain_change_from_the_panel(app):
    app.tick()
    actions = app._actions()
    actions.set_mode("quad")
    app.tick()
    assert app.sim.mode == "quad" and app.last_report.mode == "quad"
    assert app.panel.mode_buttons["quad"].label.endswith("(active)")
    actions.set_mode("front")                # disabled mode: refused, reported, loop goes on
    app.tick()
    assert app.sim.mode == "quad"
    actions.set_terrain("slope")
    app.tick()
    assert app.sim.terrain == "slope" and app.panel.terrain.value == "slope"
    actions.push(np.array([0.0, 1.0]), 1.0)
    actions.push(None, 1.0)                  # random direction
    app.tick()
    assert app.counts["push"] == 2


def test_slow_motion_paces_the_wall_clock_not_the_physics(app):
    """At 0.25x simulated time advances at about a quarter of wall time; every step is still
    4 x 5 ms of physics and one 50 Hz policy step."""
    import time
    app.set_speed(0.25)
    start_sim, start = app.sim.sim_time, time.monotonic()
    app.run(max_seconds=2.0)
    rate = (app.sim.sim_time - start_sim) / (time.monotonic() - start)
    assert rate == pytest.approx(0.25, abs=0.05)
    assert app.sim.data.time == pytest.approx(app.sim.sim_time, abs=0.02 * 2)   # 20 ms of physics per step
    assert "speed ×0.25" in app.readouts.status.content
    with pytest.raises(ValueError, match="not offered"):
        app.set_speed(3.0)
    app.set_speed(2.0)
    steps = app.last_report.step
    app.tick()
    assert app.last_report.step == steps + 2      # faster than real time: two control steps a tick


# --- click to push ---------------------------------------------------------------------------
@pytest.fixture
def hold_app(port, tmp_path):
    """The app on hold-pose policies (quad and hind; front missing): a robot that stands still,
    so a push's effect can be measured."""
    from conftest import hold_pose_checkpoints

    app = TumblerApp(hold_pose_checkpoints(tmp_path), "hind", "plane", port=port)
    yield app
    app.close()


class Click:
    """What viser hands a scene click callback: a ray in viser's (shifted) world."""
    def __init__(self, origin, direction):
        self.ray_origin, self.ray_direction = tuple(map(float, origin)), tuple(map(float, direction))
        self.screen_pos, self.modifier, self.client, self.client_id = (0.5, 0.5), None, None, 0


def _settle_away_from_the_origin(app, offset=(3.0, -2.0)):
    """Stand the robot at `offset` so the follow camera's world shift is far from zero: a click
    ray not moved back into simulation coordinates then misses the robot."""
    import mujoco
    app.sim.data.qpos[0:2] += offset
    mujoco.mj_forward(app.sim.model, app.sim.data)
    for _ in range(30):
        app.tick()
    shift = app.scene.world_shift
    assert np.linalg.norm(shift[:2] + app.sim.data.xpos[app.sim.trunk_id][:2]) < 0.05
    return shift


def test_clicking_the_trunk_from_the_side_pushes_it_away_from_the_viewer(hold_app):
    app = hold_app
    shift = _settle_away_from_the_origin(app)
    app.panel.push_strength.value = 1.5
    trunk_drawn = app.sim.data.xpos[app.sim.trunk_id] + shift        # where the browser draws it
    # from the robot's right, a little above and behind, looking at the trunk: +y and down
    direction = np.array([0.0, 1.0, -0.3])
    origin = trunk_drawn - 1.2 * direction
    v0 = app.sim.data.qvel[:3].copy()
    assert np.linalg.norm(v0[:2]) < 0.05                                 # standing still
    app.on_scene_click(Click(origin, direction))
    app.tick()
    push = [e for e in app.events if e.kind == "push"]
    assert len(push) == 1 and push[0].data["body"] == "trunk" and push[0].data["magnitude"] == 1.5
    at = np.array(push[0].data["at"])                                    # simulation coordinates
    trunk = app.sim.data.xpos[app.sim.trunk_id]
    assert np.linalg.norm(at[:2] - trunk[:2]) < 0.15 and at[1] < trunk[1]  # on the trunk's right side
    np.testing.assert_allclose(push[0].data["direction_world"], [0.0, 1.0], atol=1e-9)   # the ray's horizontal part
    assert app.scene.push_arrow_visible
    for _ in range(5):                                                   # the force acts for 0.1 s
        app.tick()
    change = app.sim.data.qvel[:2] - v0[:2]
    assert 0.7 * 1.5 < change[1] < 1.1 * 1.5 and abs(change[0]) < 0.15, change
    assert not app.sim.data.qfrc_applied.any()


@pytest.mark.parametrize("direction", [(0.3, 0.2, -1.0), (0.0, 1.0, 0.5), (0.0, -1.0, 0.0)],
                         ids=["ground beside the robot", "over it into the sky", "away from it"])
def test_a_click_that_misses_the_robot_does_nothing(hold_app, direction):
    app = hold_app
    shift = _settle_away_from_the_origin(app)
    trunk_drawn = app.sim.data.xpos[app.sim.trunk_id] + shift
    origin = trunk_drawn + np.array([0.0, -1.0, 0.4])     # the ground ray lands ~0.4 m from the feet
    before = app.sim.data.qvel.copy()
    app.on_scene_click(Click(origin, direction))
    app.tick()
    assert not [e for e in app.events if e.kind == "push"]
    assert app.sim._force_push is None and not app.scene.push_arrow_visible
    assert not app.sim.data.qfrc_applied.any()
    assert np.abs(app.sim.data.qvel[:2] - before[:2]).max() < 0.05


def test_view_checkboxes_switch_the_overlays_drawn_from_the_step(hold_app):
    app = hold_app
    for _ in range(60):
        app.tick()
    app.clock.restart()             # on a loaded machine all 60 can run late and none be drawn
    app.tick()
    scene = app.scene
    assert not scene._foot_arrows.visible and not scene._support.visible and scene._cop.visible
    app.panel.foot_forces.value = True
    app.panel.support_polygon.value = True
    app.panel.cop_marker.value = False
    app.clock.restart()             # ticked by hand, the loop runs "late" and would skip drawing
    app.tick()
    report = app.last_report
    assert report.on_four_feet and (report.feet_force > 1.0).all()
    assert scene._foot_arrows.visible and len(scene._foot_arrows.points) == 4
    np.testing.assert_allclose(np.asarray(scene._foot_arrows.points)[:, 0], report.feet_pos, atol=1e-6)
    lengths = np.asarray(scene._foot_arrows.points)[:, 1, 2] - np.asarray(scene._foot_arrows.points)[:, 0, 2]
    np.testing.assert_allclose(lengths, 0.004 * report.feet_force, rtol=1e-5)
    assert report.feet_force.sum() == pytest.approx(9.81 * app.sim.robot_mass, rel=0.15)   # standing still
    assert scene._support.visible and np.asarray(scene._support.points).shape == (4, 2, 3)
    assert not scene._cop.visible
