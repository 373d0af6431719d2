"""Instant replay, ticked by hand (no browser): the last 30 s play back on their own MjData with
the markers and readouts of the time, the scrubber picks the frame drawn, "replay last fall"
starts 3 s before the fall, and leaving puts the live run back bit for bit."""
import numpy as np
import pytest

from conftest import free_port, hold_pose_checkpoints
from tumbler_app.app.app import TumblerApp
from tumbler_app.app.policies import load_all
from tumbler_app.app.replay import REPLAY_S


@pytest.fixture
def app(untrained_checkpoints, port):
    """Untrained (random) hind policy: a robot that flails, so every frame differs."""
    app = TumblerApp(load_all(untrained_checkpoints), "hind", "plane", port=port)
    yield app
    app.close()


def run_live(app, ticks: int) -> dict:
    """Tick the live run; the qpos after each step, by simulated time (rounded to the step)."""
    seen = {}
    for _ in range(ticks):
        app.tick()
        seen[round(app.sim.sim_time, 6)] = app.sim.data.qpos.copy()
    return seen


def drawn_trunk(app) -> np.ndarray:
    return np.asarray(app.scene._body_frames[app.sim.trunk_id].position, dtype=float)


def test_the_buffer_keeps_the_last_30_s(app):
    assert app.replay_buffer.frames.maxlen == round(REPLAY_S / 0.02)
    run_live(app, 12)
    assert len(app.replay_buffer) == 12
    assert [f.report.step for f in app.replay_buffer.frames] == list(range(1, 13))


def test_scrubbing_draws_the_pose_and_markers_of_that_moment(app):
    live = run_live(app, 150)
    end = app.sim.sim_time
    actions = app._actions()
    actions.replay(False)
    app.tick()
    assert app.replay is not None and app.paused and app.panel.replaying
    assert app.panel.pause_button.disabled and not app.panel.replay_time.disabled
    steps = app.last_report.step

    for seconds in (-2.0, -0.5, -2.6):
        actions.replay_seek(seconds)
        app.tick()
        frame = app.replay.frame
        assert frame.sim_time == pytest.approx(end + seconds, abs=1e-6)
        qpos = live[round(frame.sim_time, 6)]
        # the trunk node stands where the live robot stood then (the free joint's position)
        np.testing.assert_allclose(drawn_trunk(app), qpos[:3], atol=1e-9)
        np.testing.assert_allclose(app.scene._com.position, frame.report.markers.com, atol=1e-6)
        assert app.panel.replay_time.value == pytest.approx(seconds, abs=0.011)
    assert not np.allclose(live[round(end - 2.0, 6)][:3], live[round(end - 0.5, 6)][:3])   # the scrub moved it
    app._next_readout = 0.0
    app.tick()
    assert app.readouts.last is app.replay.frame.report       # the numbers of the moment shown
    assert "REPLAY" in app.readouts.status.content
    assert app.last_report.step == steps                      # the live run never stepped


def test_replay_plays_at_the_chosen_speed_and_stops_at_the_pause_point(app):
    run_live(app, 60)
    app.start_replay()
    assert app.replay.index == 0 and app.replay.playing
    app.tick()
    app.tick()
    assert app.replay.index == 2
    app.set_speed(2.0)                                        # two frames a tick, as live
    app.tick()
    assert app.replay.index == 4
    app.replay_play_pause()
    app.tick()
    assert app.replay.index == 4 and not app.replay.playing
    app.replay_play_pause()
    for _ in range(40):
        app.tick()
    assert app.replay.index == 59 and not app.replay.playing  # the last frame: the pause point
    np.testing.assert_array_equal(drawn_trunk(app), app.replay.data.xpos[app.sim.trunk_id])


def test_leaving_replay_restores_the_live_state_bit_for_bit_and_resumes(untrained_checkpoints, app):
    twin = TumblerApp(load_all(untrained_checkpoints), "hind", "plane", port=free_port())
    try:
        run_live(app, 80)
        run_live(twin, 80)
        np.testing.assert_array_equal(app.sim.data.qpos, twin.sim.data.qpos)    # the two runs agree
        d, c = app.sim.data, app.sim.controller
        saved = {"qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "time": d.time, "history": c.history.copy(),
                 "prev_action": c.prev_action.copy(), "act": d.act.copy(), "warmstart": d.qacc_warmstart.copy()}
        app.start_replay()
        for _ in range(10):
            app.tick()
        app.replay_seek(-0.7)
        app.tick()
        # whatever touched the live data meanwhile is undone on leaving
        d.qpos[:] += 0.1
        d.qvel[:] = 1.0
        c.history[:] = 5.0
        c.prev_action[:] = -1.0
        app.leave_replay()
        assert app.replay is None and not app.paused and not app.panel.replaying
        assert np.array_equal(d.qpos, saved["qpos"]) and np.array_equal(d.qvel, saved["qvel"])
        assert d.time == saved["time"] and np.array_equal(d.act, saved["act"])
        assert np.array_equal(d.qacc_warmstart, saved["warmstart"])
        assert np.array_equal(c.history, saved["history"]) and np.array_equal(c.prev_action, saved["prev_action"])
        np.testing.assert_array_equal(drawn_trunk(app), d.xpos[app.sim.trunk_id])   # the live robot drawn again
        # and it goes on exactly as a run that never replayed
        run_live(app, 30)
        run_live(twin, 30)
        assert np.array_equal(app.sim.data.qpos, twin.sim.data.qpos)
        assert np.array_equal(app.sim.controller.history, twin.sim.controller.history)
        assert app.last_report.step == twin.last_report.step == 110
        assert len(app.replay_buffer) == 110                     # nothing lost, nothing doubled
    finally:
        twin.close()


def test_a_live_request_during_replay_goes_back_to_live_first(app):
    run_live(app, 40)
    qpos = app.sim.data.qpos.copy()
    app.start_replay()
    app.tick()
    app._actions().reset()
    app.tick()
    assert app.replay is None and not app.paused
    resets = [e for e in app.events if e.kind == "reset"]
    assert resets[-1].data["reason"] == "reset button" and not np.array_equal(app.sim.data.qpos, qpos)


def test_replay_last_fall_starts_3_s_before_it(tmp_path, port):
    app = TumblerApp(hold_pose_checkpoints(tmp_path), "quad", "plane", port=port)
    try:
        assert not app.start_replay(from_fall=True)             # nothing recorded yet
        run_live(app, 200)                                       # standing on four legs
        assert not app.start_replay(from_fall=True) and app.replay is None   # no fall yet
        app.sim.data.qpos[3:7] = (0.0, 1.0, 0.0, 0.0)            # on its back
        app.sim.data.qpos[2] = 0.2
        run_live(app, 60)
        fall = [e for e in app.events if e.kind == "fall"][-1]
        app._actions().replay(True)
        app.tick()
        frame = app.replay.frame
        assert frame.sim_time == pytest.approx(fall.sim_time - 3.0 + 0.02, abs=0.021)
        assert drawn_trunk(app)[2] > 0.25 and frame.report.on_four_feet        # still standing then
        for _ in range(200):
            app.tick()
        assert app.replay.frame.report.fallen                   # and played on through the fall
    finally:
        app.close()


def test_a_push_shows_its_arrow_live_and_again_when_the_replay_passes_it(tmp_path, port):
    import time as _time
    app = TumblerApp(hold_pose_checkpoints(tmp_path), "quad", "plane", port=port)
    try:
        run_live(app, 20)
        app._actions().push(np.array([0.0, 1.0]), 1.0)        # a push button: a velocity kick at the trunk
        run_live(app, 1)
        push = [e for e in app.events if e.kind == "push"][-1]
        assert app.scene.push_arrow_visible
        np.testing.assert_allclose(app.scene._push_arrow.points[0][1], push.data["at"], atol=1e-6)
        app.scene._push_until = _time.monotonic() - 1.0       # its moment is over: hidden at the next frame
        app.clock.restart()
        app.tick()
        assert not app.scene.push_arrow_visible
        run_live(app, 20)
        app.start_replay()
        for _ in range(15):                                   # up to just before the push
            app.tick()
        assert not app.scene.push_arrow_visible and app.replay.frame.sim_time < push.sim_time
        for _ in range(10):
            app.tick()
        assert app.scene.push_arrow_visible                   # passed it: the arrow is back, at the trunk
        np.testing.assert_allclose(app.scene._push_arrow.points[0][1], push.data["at"], atol=1e-6)
    finally:
        app.close()
