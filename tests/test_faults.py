"""Faults while serving: a policy that raises or answers NaN, a simulation that diverges, a .rrd
that cannot be written any more, a checkpoint file removed or corrupted under the server.  Each
time the server keeps serving and says what happened, in a notice to every tab and in the log.
The app is ticked by hand (real MuJoCo, a real viser server on a free port, no browser)."""
import logging
import shutil
import time
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import hold_pose_checkpoints, hold_pose_policy, write_untrained_checkpoint
from tumbler_app.app.app import TumblerApp
from tumbler_app.app.policies import load_all
from tumbler_app.app.rerun_log import RerunLogger
from tumbler_app.app.simulation import LiveSimulation


class FailingPolicy:
    """Holds the default pose, except on the calls in `bad`, where it raises or answers NaN."""

    def __init__(self, how: str, bad):
        self.how, self.bad, self.calls = how, set(bad), 0

    def __call__(self, obs, history):
        self.calls += 1
        if self.calls in self.bad:
            if self.how == "raise":
                raise RuntimeError("CUDA error: device-side assert triggered")
            return np.full((1, 12), np.nan, np.float32), np.zeros((1, 6), np.float32)
        return hold_pose_policy(obs, history)


def kinds(events):
    return [e.kind for e in events]


@pytest.mark.parametrize("how, text", [("nan", "NaN"), ("raise", "CUDA error")])
def test_a_policy_that_fails_resets_the_robot_and_the_simulation_runs_on(how, text):
    sim = LiveSimulation({"hind": FailingPolicy(how, bad=[20]), "quad": hold_pose_policy}, "hind", "plane")
    events = []
    for _ in range(60):
        events += sim.step([0, 0, 0]).events
    assert kinds(events).count("policy") == 1 and "unstable" not in kinds(events)
    failure = next(e for e in events if e.kind == "policy")
    assert failure.step == 20 and text in failure.text and "robot reset" in failure.text
    assert [e.data["reason"] for e in events if e.kind == "reset"] == ["start", "policy failed"]
    assert np.isfinite(sim.data.qpos).all() and 0.2 < sim.data.qpos[2] < 0.4     # back on its feet
    assert np.isfinite(sim.controller.prev_action).all()


@pytest.mark.parametrize("estimates, fault", [(7, False), (5, True)])
def test_an_estimator_may_add_the_floor_friction_but_no_other_shape(estimates, fault):
    """Six estimates, or seven with the floor friction, are a policy's answer; five are a fault."""
    def policy(obs, history):
        return hold_pose_policy(obs, history)[0], np.zeros((1, estimates), np.float32)
    sim = LiveSimulation({"hind": policy, "quad": hold_pose_policy}, "hind", "plane")
    events = []
    for _ in range(30):
        events += sim.step([0, 0, 0]).events
    faults = [e.text for e in events if e.kind == "policy"]
    assert (len(faults) == 1 and "returned shapes" in faults[0]) if fault else not faults


def test_a_policy_that_keeps_failing_is_reported_once_and_the_robot_holds_its_pose():
    sim = LiveSimulation({"hind": FailingPolicy("raise", bad=range(5, 10_000)), "quad": hold_pose_policy},
                         "hind", "plane")
    events = []
    for _ in range(100):
        events += sim.step([0, 0, 0]).events
    assert kinds(events).count("policy") == 1 and kinds(events).count("reset") == 2
    assert 0.2 < sim.data.qpos[2] < 0.4
    sim.set_mode("quad")                     # a working policy takes over, and a failure is news again
    sim.set_mode("hind")
    assert "policy" in kinds(sim.step([0, 0, 0]).events)


@pytest.fixture
def make_app(port):
    apps = []

    def make(checkpoints, rerun=None, **kw):
        app = TumblerApp(checkpoints, "hind", "plane", port=port, rerun=rerun, **kw)
        apps.append(app)
        return app

    yield make
    for app in apps:
        app.close()


def titles(app):
    return [title for title, _ in app.notifier.shown]


def body_of(app, title):
    return next(body for t, body in app.notifier.shown if t == title)


def test_a_failing_policy_or_a_diverging_simulation_is_shown_logged_and_served_on(make_app, tmp_path, caplog):
    caplog.set_level(logging.INFO)
    checkpoints = hold_pose_checkpoints(tmp_path)
    checkpoints["hind"].policy = FailingPolicy("raise", bad=[10])
    app = make_app(checkpoints)
    for _ in range(20):
        app.tick()
    assert "Policy failed" in titles(app) and "CUDA error" in body_of(app, "Policy failed")
    assert any(r.levelno == logging.ERROR and "CUDA error" in r.getMessage() for r in caplog.records)
    assert any("event: hind policy failed" in r.getMessage() for r in caplog.records)
    assert app.last_report.step == 20 and app.counts["policy"] == 1
    # the simulation diverges (a huge velocity, as an exploding contact gives): reset, shown, logged
    app.inbox.post("explode", lambda: app.sim.data.qvel.__setitem__(0, 1e6))
    app.tick()
    assert "Simulation reset" in titles(app) and "unstable" in body_of(app, "Simulation reset")
    assert any("event: simulation went unstable" in r.getMessage() for r in caplog.records)
    for _ in range(5):
        app.tick()
    assert app.last_report.step == 26 and np.abs(app.sim.data.qvel).max() < 10


def tick_until(app, predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        app.tick()


def assert_rerun_stopped_and_app_runs_on(app, reason: str, caplog) -> None:
    assert reason in app.rerun.stopped and not app.rerun.enabled
    assert "Rerun logging stopped" in titles(app) and reason in body_of(app, "Rerun logging stopped")
    assert any(r.levelno == logging.ERROR and reason in r.getMessage() for r in caplog.records)
    step = app.last_report.step
    for _ in range(60):                      # past another batch: logging stays off, the loop runs
        app.tick()
    assert app.last_report.step == step + 60
    started = time.monotonic()
    app.rerun.close()                        # a failed file must not hang the shutdown
    assert time.monotonic() - started < 10


def test_an_rrd_on_a_full_device_stops_logging_with_a_notice(make_app, tmp_path, caplog):
    """/dev/full takes the open and fails every write with ENOSPC, as a full disk does."""
    app = make_app(hold_pose_checkpoints(tmp_path), rerun=RerunLogger("file", "/dev/full"))
    tick_until(app, lambda: app.rerun.stopped, 30, "Rerun logging to stop")
    assert_rerun_stopped_and_app_runs_on(app, "No space left on device", caplog)


def test_removing_the_recordings_folder_stops_logging_with_a_notice(make_app, tmp_path, caplog):
    folder = tmp_path / "runs"
    app = make_app(hold_pose_checkpoints(tmp_path), rerun=RerunLogger("file", folder / "serve.rrd"))
    tick_until(app, lambda: app.last_report is not None and app.last_report.step > 60, 30, "a batch in the file")
    assert (folder / "serve.rrd").stat().st_size > 0
    shutil.rmtree(folder)
    tick_until(app, lambda: app.rerun.stopped, 30, "Rerun logging to stop")
    assert_rerun_stopped_and_app_runs_on(app, "was deleted", caplog)


def pick(app, mode, label):
    """The picker set to `label` as a browser would, and the callback its change fires."""
    app.panel.checkpoint_pickers[mode].value = label
    app.panel._picked(mode, SimpleNamespace(client=object()))


def test_a_checkpoint_removed_or_corrupted_while_serving_is_refused_and_the_live_policy_runs_on(make_app, tmp_path):
    write_untrained_checkpoint(tmp_path, "hind", seed=1)
    write_untrained_checkpoint(tmp_path, "quad", seed=2)
    spare = write_untrained_checkpoint(tmp_path / "runs", "hind", seed=3)
    app = make_app(load_all(tmp_path))
    live = app.sim.controller.policy
    (tmp_path / "hind.pt").write_bytes(b"\x80\x02 overwritten half way")     # the file in use
    spare.unlink()
    for _ in range(5):
        app.tick()
    for label, reason in [("hind.pt", "could not be loaded"), ("runs/hind.pt", "is no longer there")]:
        pick(app, "hind", label)
        app.tick()
        app.tick()
        assert app.notifier.shown[-1][0] == "Checkpoint refused"
        body = app.notifier.shown[-1][1]
        assert reason in body and label.rsplit("/", 1)[-1] in body and "hind.pt stays in use" in body
        assert app.sim.controller.policy is live and app.panel.checkpoint_pickers["hind"].value == "hind.pt"
    assert app.last_report.step == 9 and "checkpoint" not in kinds(app.events)
    assert np.isfinite(app.last_report.action).all()


def test_viser_event_race_costs_a_frame_not_an_error(make_app, tmp_path, caplog):
    """viser can raise "deque mutated during iteration" out of a pose update when our thread and
    its event loop touch its message event at once (seen once in a 35-minute soak): the loop logs
    it, shows no error, and serves on."""
    import threading
    caplog.set_level(logging.WARNING)
    app = make_app(hold_pose_checkpoints(tmp_path))
    update, calls = app.scene.update, [0]

    def racing_update(*args, **kw):
        calls[0] += 1
        if calls[0] == 5:
            raise RuntimeError("deque mutated during iteration")
        return update(*args, **kw)
    app.scene.update = racing_update
    loop = threading.Thread(target=app.run, kwargs={"max_seconds": 1.5})
    loop.start()
    loop.join(timeout=30)
    assert calls[0] > 10 and app.last_report.step > 20
    assert not any("failed" in t for t in titles(app))
    assert any("raced" in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
