"""Which modes the server can offer, and what the UI says about each checkpoint's card."""
import json
from pathlib import Path

from tumbler_app.app.policies import ModeCheckpoint, card_markdown, load_all


def entry(card):
    return ModeCheckpoint("hind", Path("checkpoints/hind.pt"), policy=object(), card=card)


def test_modes_found_missing_and_broken(untrained_checkpoints, tmp_path):
    found = load_all(untrained_checkpoints)
    assert found["hind"].available and found["quad"].available
    assert not found["front"].available and "tumbler train --mode front" in found["front"].problem
    (tmp_path / "quad.pt").write_bytes(b"\x00garbage")
    broken = load_all(tmp_path)["quad"]
    assert not broken.available and "quad.pt" in broken.problem and "could not be loaded" in broken.problem


def test_verdicts_follow_the_card():
    assert "UNTRAINED" in entry({"iterations": 0}).verdict()
    assert "no model card" in entry(None).verdict()
    assert "not evaluated yet" in entry({"iterations": 500, "eval": {}}).verdict()
    failing = {"iterations": 900, "eval": {"survival": {"passed": False, "upright_rate": 0.6, "bar": 0.95}}}
    assert "NOT passed" in entry(failing).verdict()
    passing = {"iterations": 900, "eval": {"survival": {"passed": True}, "transitions": {"passed": True}}}
    assert "passed its bar (survival, transitions)" in entry(passing).verdict()
    missing = ModeCheckpoint("front", Path("x/front.pt"), problem="no checkpoint")
    assert missing.verdict().startswith("unavailable")


def test_card_table_shows_figures_and_eval_results_not_config():
    card = {"mode": "hind", "iterations": 900, "env_cfg": {"num_envs": 1024},
            "eval": {"survival": {"upright_rate": 0.97, "bar": 0.95, "passed": True}}}
    text = card_markdown(entry(card))
    assert "| iterations | 900 |" in text and "eval.survival.upright_rate | 0.97" in text
    assert "num_envs" not in text


def test_unreadable_card_is_reported_but_the_policy_stays_usable(untrained_checkpoints, tmp_path):
    for name in ("hind.pt",):
        (tmp_path / name).write_bytes((untrained_checkpoints / name).read_bytes())
    (tmp_path / "hind.json").write_text("{not json")
    hind = load_all(tmp_path)["hind"]
    assert hind.available and "unreadable" in hind.card_problem
    (tmp_path / "hind.json").write_text(json.dumps({"iterations": 3}))
    assert load_all(tmp_path)["hind"].card == {"iterations": 3}
