"""Side by side (`tumbler serve --compare PATH`): a second robot on another checkpoint of the same
mode, 1 m to the right, with the same commands and the same pushes.  The loop is ticked by hand on
the shipped quad policy and a shipped ablation (vanilla PPO) quad policy; one browser test clicks
a push button in headless Chromium and sees both robots move."""
from pathlib import Path

import numpy as np
import pytest

from conftest import wait_until
from tumbler_app.app.app import TumblerApp
from tumbler_app.app.compare import OFFSET_M
from tumbler_app.app.policies import load_all, load_file
from tumbler_app.cli import main

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"
VANILLA = CHECKPOINTS / "ablation-350" / "vanilla_s1.pt"


@pytest.fixture
def app(port):
    app = TumblerApp(load_all(CHECKPOINTS), "quad", "plane", port=port, compare=load_file("quad", VANILLA))
    yield app
    app.close()


def trunk(sim) -> np.ndarray:
    return sim.data.xpos[sim.trunk_id].copy()


def test_two_robots_stand_side_by_side_each_drawn_in_its_own_nodes(app):
    for _ in range(50):
        app.tick()
    first, second = trunk(app.sim), trunk(app.compare.sim)
    np.testing.assert_allclose(second[:2] - first[:2], OFFSET_M, atol=0.1)
    assert app.compare.last_report.upright and app.last_report.upright
    assert len(app.compare_scene._body_frames) == len(app.scene._body_frames) == app.sim.model.nbody - 1
    app._draw()                  # ticks that run late skip drawing; this one draws
    drawn = app.compare_scene._body_frames[app.compare.sim.trunk_id].position
    np.testing.assert_allclose(drawn, second, atol=1e-6)      # the second robot's own pose
    app.readouts.refresh(app._status())
    assert "**Compare** (purple) ablation-350/vanilla_s1.pt · quad · upright" in app.readouts.status.content


def test_one_push_button_kicks_both_robots_alike(app):
    for _ in range(50):
        app.tick()
    app._actions().push(np.array([0.0, 1.0]), 1.2)       # "←": to the robot's left
    app.tick()
    pushes = [e for e in app.events if e.kind == "push"]
    assert len(pushes) == 2 and {e.text.startswith("compare:") for e in pushes} == {True, False}
    for e in pushes:
        kick = np.subtract(e.data["velocity_after"], e.data["velocity_before"])
        assert np.linalg.norm(kick) == pytest.approx(1.2, abs=1e-6)
    kicks = [np.subtract(e.data["velocity_after"], e.data["velocity_before"]) for e in pushes]
    assert np.dot(kicks[0], kicks[1]) > 0.95 * 1.2 ** 2      # the same way: both face +x after a reset


def test_a_click_on_the_compare_robot_pushes_both_at_the_same_point(app):
    for _ in range(50):
        app.tick()
    app.panel.push_strength.value = 1.0
    target = trunk(app.compare.sim)
    direction = np.array([0.0, -1.0, -0.3])              # from its left side, where the first robot stands
    origin = target + app.scene.world_shift - 0.8 * direction
    app.on_scene_click(type("Click", (), {"ray_origin": origin, "ray_direction": direction})())
    app.tick()
    pushes = [e for e in app.events if e.kind == "push"]
    assert len(pushes) == 2 and all(e.data["body"] == "trunk" for e in pushes)
    at = {e.text.startswith("compare:"): np.array(e.data["at"]) for e in pushes}
    # the same point of the trunk: the two points differ by the robots' own offset
    np.testing.assert_allclose(at[True] - at[False], trunk(app.compare.sim) - trunk(app.sim), atol=0.02)
    assert at[True][1] > target[1]                       # on the side the click came from
    for _ in range(5):
        app.tick()
    assert app.sim.data.qvel[1] < -0.5 and app.compare.sim.data.qvel[1] < -0.5


def test_a_mode_the_compare_file_lacks_leaves_it_and_says_so(app, monkeypatch):
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    app.tick()
    app._set_mode("hind")
    assert app.sim.mode == "hind" and app.compare.mode == "quad"
    assert any("no hind checkpoint" in body and "stays in quad" in body for _, body in shown)


def test_terrain_reset_and_replay_apply_to_both(app):
    for _ in range(30):
        app.tick()
    app._set_terrain("uneven4")
    app.tick()
    assert app.compare.sim.terrain == "uneven4" and app.compare.model_version == app.compare.sim.model_version
    for _ in range(40):
        app.tick()
    live_second = trunk(app.compare.sim)
    live_state = app.compare.sim.data.qpos.copy(), app.compare.sim.data.qvel.copy()
    assert app.start_replay()
    app.replay_seek(-0.6)
    app.tick()
    shown = np.asarray(app.compare_scene._body_frames[app.compare.sim.trunk_id].position)
    np.testing.assert_allclose(shown, app._compare_replay.data.xpos[app.compare.sim.trunk_id], atol=1e-6)
    assert np.linalg.norm(shown - live_second) > 1e-4           # an earlier pose of the second robot
    app.leave_replay()
    np.testing.assert_array_equal(app.compare.sim.data.qpos, live_state[0])   # its live state is back
    np.testing.assert_array_equal(app.compare.sim.data.qvel, live_state[1])


def test_side_by_side_can_be_switched_off_and_on_from_the_ui(app):
    app.tick()
    app.set_compare(None)
    app.tick()
    assert app.compare is None and app.panel.compare_picker.value == app.panel.NO_COMPARE
    app.set_compare(load_file("quad", CHECKPOINTS / "ablation-350" / "tumbler_s1.pt"))
    for _ in range(3):
        app.tick()
    assert app.compare.label == "ablation-350/tumbler_s1.pt" and app.compare.last_report.step == 3


def test_the_compare_robot_has_its_own_entities_in_the_rerun_recording(port, tmp_path):
    from test_rerun_log import read_columns
    from tumbler_app.app.rerun_log import RerunLogger
    path = tmp_path / "side_by_side.rrd"
    app = TumblerApp(load_all(CHECKPOINTS), "quad", "plane", port=port, rerun=RerunLogger("file", path),
                     compare=load_file("quad", VANILLA))
    poses = []
    try:
        for _ in range(60):
            app.tick()
            poses.append((app.compare.last_report.step, app.compare.last_report.body_pos[0].copy()))
    finally:
        app.close()
    columns = read_columns(path)
    second, first = columns["/world/compare/robot/trunk"], columns["/world/robot/trunk"]
    assert second["step"] == [step for step, _ in poses]
    for k, (_, trunk) in enumerate(poses):     # the second robot's trunk, as its simulation had it
        np.testing.assert_allclose(second["Transform3D:translation"][k][0], trunk, atol=1e-6)
    gap = np.subtract(second["Transform3D:translation"][-1][0], first["Transform3D:translation"][-1][0])
    np.testing.assert_allclose(gap[:2], OFFSET_M, atol=0.1)
    assert len(columns["/compare/velocity/x"]["step"]) == 60 and "/world/compare/com_cop" in columns


@pytest.mark.parametrize("setup, message", [
    (lambda d: d / "missing.pt", "no such file"),
    (lambda d: (d / "broken.pt").write_bytes(b"not a checkpoint") and d / "broken.pt", "could not be loaded"),
    (lambda d: CHECKPOINTS / "hind.pt", "holds a 'hind' policy"),
], ids=["missing", "corrupt", "wrong mode"])
def test_a_bad_compare_file_exits_2_with_a_clear_message(capsys, tmp_path, port, setup, message):
    path = setup(tmp_path)
    code = main(["serve", "--mode", "quad", "--compare", str(path), "--port", str(port), "--rerun", "off",
                 "--max-seconds", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "--compare" in err and message in err, err


@pytest.mark.browser
def test_in_the_browser_two_robots_are_drawn_and_one_push_button_moves_both(app, chromium):
    from conftest import RunningApp
    with RunningApp(app):
        page = chromium.new_page(viewport={"width": 1024, "height": 640})
        page.goto(app.url, wait_until="domcontentloaded", timeout=120_000)
        page.get_by_role("button", name="Reset robot").wait_for(state="attached", timeout=120_000)
        assert page.get_by_text("Compare with").count() >= 1
        wait_until(lambda: app.last_report is not None and app.last_report.step > 60, 60, "the robots to settle")
        page.get_by_role("button", name="↑", exact=True).click()
        pushes = wait_until(lambda: len([e for e in list(app.events) if e.kind == "push"]) >= 2 and
                            [e for e in list(app.events) if e.kind == "push"], 60, "both robots' pushes")
        assert {e.text.startswith("compare:") for e in pushes} == {True, False}
        page.get_by_text("compare: push 1.0 m/s").first.wait_for(timeout=30_000)   # in the event log
        page.close()
