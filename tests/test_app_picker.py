"""The checkpoint picker, ticked by hand (no browser): every *.pt under the folder (subfolders
too) is listed per mode; a usable one swaps in live with its card's bar status; a corrupt or
wrong-mode file is listed as unusable and refused when picked, and the policy in use keeps running."""
import json
from types import SimpleNamespace

import pytest

from conftest import write_untrained_checkpoint
from tumbler_app.app.app import TumblerApp
from tumbler_app.app.policies import load_all, load_file, survey

USER = SimpleNamespace(client=object())      # a GUI event from a browser (the loop's own have client None)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("picker")
    write_untrained_checkpoint(d, "hind", seed=1)
    write_untrained_checkpoint(d, "quad", seed=2)
    (d / "runs" / "b").mkdir(parents=True)
    other = write_untrained_checkpoint(d / "runs" / "b", "hind", seed=3)          # runs/b/hind.pt
    (d / "runs" / "b" / "hind.json").write_text(json.dumps(
        {"mode": "hind", "iterations": 500, "eval": {"survival": {"passed": True}}}))
    assert other.is_file()
    (d / "runs" / "deep").mkdir()
    (d / "runs" / "deep" / "broken.pt").write_bytes(b"\x00not a checkpoint")
    front = write_untrained_checkpoint(d / "runs", "front", seed=4)
    front.rename(d / "runs" / "looks-like-hind.pt")                               # a front policy
    return d


def test_survey_lists_every_checkpoint_under_the_folder(folder):
    files = {f.label: f for f in survey(folder)}
    assert sorted(files) == ["hind.pt", "quad.pt", "runs/b/hind.pt", "runs/deep/broken.pt", "runs/looks-like-hind.pt"]
    assert files["runs/b/hind.pt"].mode == "hind" and files["runs/b/hind.pt"].problem_for("hind") is None
    assert "could not be loaded" in files["runs/deep/broken.pt"].problem_for("hind")
    assert files["runs/looks-like-hind.pt"].problem_for("hind") == "holds a 'front' policy, not 'hind'"
    assert files["runs/looks-like-hind.pt"].problem_for("front") is None
    assert load_file("hind", folder / "runs" / "b" / "hind.pt").card["iterations"] == 500


@pytest.fixture
def app(folder, port):
    app = TumblerApp(load_all(folder), "hind", "plane", port=port)
    yield app
    app.close()


def pick(app, mode, label):
    picker = app.panel.checkpoint_pickers[mode]
    picker.value = label               # as a browser would set it (the loop's echo is ignored) ...
    app.panel._picked(mode, USER)      # ... and the callback the browser's change fires


def test_each_mode_lists_usable_files_first_and_the_rest_as_unusable(app):
    options = list(app.panel.checkpoint_pickers["hind"].options)
    assert options[:2] == ["hind.pt", "runs/b/hind.pt"]
    assert set(options[2:]) == {"✗ quad.pt (quad policy)", "✗ runs/deep/broken.pt (unreadable)",
                                "✗ runs/looks-like-hind.pt (front policy)"}
    assert app.panel.checkpoint_pickers["front"].value == "(none)"       # no front.pt at the top
    assert "runs/looks-like-hind.pt" in app.panel.checkpoint_pickers["front"].options
    assert "UNTRAINED" in app.panel.checkpoint_verdicts["hind"].content


def test_picking_a_checkpoint_swaps_the_live_policy_and_shows_its_bar_status(app):
    for _ in range(5):
        app.tick()
    before = app.sim.controller.policy
    pick(app, "hind", "runs/b/hind.pt")
    app.tick()
    policy = app.sim.controller.policy
    assert policy is not before and policy is app.sim.policies["hind"]
    assert str(policy.source).endswith("runs/b/hind.pt") and app.checkpoints["hind"].path.parent.name == "b"
    assert app.last_report.step == 6 and app.last_report.mode == "hind"          # the run went on, no reset
    assert [e.kind for e in app.events].count("reset") == 1
    assert any(e.kind == "checkpoint" and e.data["file"] == "runs/b/hind.pt" for e in app.events)
    assert "trained 500 iterations; passed its bar (survival)" in app.panel.checkpoint_verdicts["hind"].content
    assert "trained 500 iterations" in app.panel.card_markdowns["hind"].content
    app._next_readout = 0.0
    app.tick()
    assert "passed its bar" in app.readouts.status.content


@pytest.mark.parametrize("label, reason", [("✗ runs/deep/broken.pt (unreadable)", "could not be loaded"),
                                           ("✗ runs/looks-like-hind.pt (front policy)", "holds a 'front' policy")])
def test_a_corrupt_or_wrong_mode_file_is_refused_and_the_policy_keeps_running(app, monkeypatch, label, reason):
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    app.tick()
    before = app.sim.controller.policy
    pick(app, "hind", label)
    app.tick()
    app.tick()
    assert app.sim.controller.policy is before and app.sim.policies["hind"] is before
    assert shown and shown[0][0] == "Checkpoint refused"
    assert reason in shown[0][1] and "hind.pt stays in use" in shown[0][1]
    assert app.panel.checkpoint_pickers["hind"].value == "hind.pt"           # the picker shows what runs
    assert app.last_report.step == 3 and not any(e.kind == "checkpoint" for e in app.events)


def test_a_mode_missing_at_start_can_be_picked_and_then_switched_to(app):
    assert app.panel.mode_buttons["front"].disabled
    pick(app, "front", "runs/looks-like-hind.pt")
    app.tick()
    assert not app.panel.mode_buttons["front"].disabled
    app._actions().set_mode("front")
    for _ in range(3):
        app.tick()
    assert app.sim.mode in ("quad", "front")          # hind -> front goes down through quad first
    assert app.sim.pending_mode == "front" or app.sim.mode == "front"


def _paper_card(mode: str, **success) -> dict:
    terrains = {t: {"success_mean": {"200": 1.0, "1000": v}} for t, v in success.items()}
    return {"mode": mode, "iterations": 10, "eval": {"paper": {"terrains": terrains}}}


def test_a_terrain_where_another_file_measured_better_suggests_it(tmp_path, port, monkeypatch):
    write_untrained_checkpoint(tmp_path, "hind", seed=1)
    write_untrained_checkpoint(tmp_path, "quad", seed=2)
    (tmp_path / "hind.json").write_text(json.dumps(_paper_card("hind", plane=0.97, uneven4=0.14)))
    write_untrained_checkpoint(tmp_path / "robust", "hind", seed=3)
    (tmp_path / "robust" / "hind.json").write_text(json.dumps(_paper_card("hind", plane=0.88, uneven4=0.44)))
    app = TumblerApp(load_all(tmp_path), "hind", "plane", port=port)
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    try:
        app._set_terrain("uneven4")
        tips = [body for title, body in shown if title.startswith("A better hind policy")]
        assert len(tips) == 1 and "robust/hind.pt" in tips[0] and "0.44" in tips[0] and "0.14" in tips[0]
        shown.clear()
        app._set_terrain("plane")          # the file in use is the better one on flat ground
        app._set_terrain("hills")          # measured by neither card
        assert not [t for t, _ in shown if t.startswith("A better")]
    finally:
        app.close()
