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
