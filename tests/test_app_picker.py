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


@pytest.fixture
def two_hind(tmp_path):
    """hind.pt, the default, measured better on flat ground; robust/hind.pt on the bumps."""
    write_untrained_checkpoint(tmp_path, "hind", seed=1)
    write_untrained_checkpoint(tmp_path, "quad", seed=2)
    (tmp_path / "hind.json").write_text(json.dumps(_paper_card("hind", plane=0.97, uneven4=0.14)))
    write_untrained_checkpoint(tmp_path / "robust", "hind", seed=3)
    (tmp_path / "robust" / "hind.json").write_text(json.dumps(_paper_card("hind", plane=0.88, uneven4=0.44)))
    return tmp_path


def _hind_file(app) -> str:
    assert app.checkpoints["hind"].path == app.sim.policies["hind"].source     # the policy driving is the one shown
    assert app.panel.checkpoint_pickers["hind"].value == app.panel._label(app.checkpoints["hind"].path)
    return app.panel._label(app.checkpoints["hind"].path)


def test_the_terrain_picks_the_file_that_measured_best_there(two_hind, port, monkeypatch):
    app = TumblerApp(load_all(two_hind), "hind", "plane", port=port)
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    try:
        assert app.panel.fit_checkpoint.value is True and _hind_file(app) == "hind.pt"
        for _ in range(5):
            app.tick()
        app._set_terrain("uneven4")
        assert _hind_file(app) == "robust/hind.pt"
        assert shown[-1][0] == "Hind legs now on robust/hind.pt"
        assert "0.44" in shown[-1][1] and "hind.pt: 0.14" in shown[-1][1]
        app.tick()
        assert app.last_report.mode == "hind" and [e.kind for e in app.events].count("reset") == 2   # start, terrain
        app._set_terrain("hills")          # measured by neither card: the file in use stays
        assert _hind_file(app) == "robust/hind.pt"
        app._set_terrain("plane")          # the default is the better one on flat ground again
        assert _hind_file(app) == "hind.pt" and shown[-1][0] == "Hind legs now on hind.pt"
        # unticked, a terrain only suggests the other file
        app.set_fit_checkpoint(False)
        shown.clear()
        app._set_terrain("uneven4")
        assert _hind_file(app) == "hind.pt"
        tips = [body for title, body in shown if title.startswith("A better hind policy")]
        assert len(tips) == 1 and "robust/hind.pt" in tips[0] and "0.44" in tips[0] and "0.14" in tips[0]
        app.set_fit_checkpoint(True)       # ticked again, it applies at once
        assert _hind_file(app) == "robust/hind.pt"
    finally:
        app.close()


def test_a_terrain_where_no_file_holds_up_says_so(two_hind, port, monkeypatch):
    card = _paper_card("hind", plane=0.97, uneven4=0.14, soft=0.0)
    (two_hind / "hind.json").write_text(json.dumps(card))
    app = TumblerApp(load_all(two_hind), "hind", "plane", port=port)
    shown = []
    monkeypatch.setattr(app.notifier, "show", lambda title, body, **kw: shown.append((title, body)))
    try:
        app._set_terrain("soft")
        assert _hind_file(app) == "hind.pt"
        assert [t for t, _ in shown] == ["Hind legs fall on soft"] and "0.00" in shown[0][1]
        shown.clear()
        app._set_terrain("uneven4")        # robust/hind.pt: 0.44, also under half
        assert _hind_file(app) == "robust/hind.pt"
        assert [t for t, _ in shown] == ["Hind legs fall on uneven4", "Hind legs now on robust/hind.pt"]
        shown.clear()
        app._set_terrain("plane")
        assert [t for t, _ in shown] == ["Hind legs now on hind.pt"]
    finally:
        app.close()


def test_a_file_picked_by_hand_stays_whatever_the_terrain(two_hind, port):
    app = TumblerApp(load_all(two_hind), "hind", "uneven4", port=port)
    try:
        assert _hind_file(app) == "robust/hind.pt"          # a server started on the bumps starts on it
        pick(app, "hind", "hind.pt")
        app.tick()
        assert _hind_file(app) == "hind.pt" and app.panel.fit_checkpoint.value is False
        app._set_terrain("plane")
        app._set_terrain("uneven4")
        assert _hind_file(app) == "hind.pt"
    finally:
        app.close()


def test_switching_mode_on_the_bumps_rears_up_on_the_better_file(two_hind, port):
    app = TumblerApp(load_all(two_hind), "quad", "uneven4", port=port)
    try:
        assert _hind_file(app) == "hind.pt"            # not fitted until the mode is used
        app._set_mode("hind")
        assert _hind_file(app) == "robust/hind.pt"
        assert app.sim.pending_mode == "hind" or app.sim.mode == "hind"
    finally:
        app.close()
