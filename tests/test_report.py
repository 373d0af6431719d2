"""`tumbler report`: docs/results.md and the README's table are generated from the cards, and
--check catches a figure edited in a card but not regenerated."""
import json
import shutil
from argparse import Namespace
from pathlib import Path

from tumbler_app.eval.report import ROOT, readme_table, run_report


def _args(tmp: Path, check: bool) -> Namespace:
    return Namespace(checkpoints=tmp / "checkpoints", results=ROOT / "static" / "results",
                     out=tmp / "results.md", readme=tmp / "README.md", check=check)


def test_the_committed_results_are_up_to_date():
    args = Namespace(checkpoints=ROOT / "checkpoints", results=ROOT / "static" / "results",
                     out=ROOT / "docs" / "results.md", readme=ROOT / "README.md", check=True)
    assert run_report(args) == 0, "run `tumbler report` and commit docs/results.md and README.md"


def test_check_fails_when_a_card_changes(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    for mode in ("quad", "hind", "front"):
        shutil.copy(ROOT / "checkpoints" / f"{mode}.json", tmp_path / "checkpoints")
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    assert run_report(_args(tmp_path, check=False)) == 0
    assert run_report(_args(tmp_path, check=True)) == 0
    card_path = tmp_path / "checkpoints" / "hind.json"
    card = json.loads(card_path.read_text())
    card["eval"]["survival"]["upright_rate"] = 0.123
    card_path.write_text(json.dumps(card))
    assert run_report(_args(tmp_path, check=True)) == 1
    assert run_report(_args(tmp_path, check=False)) == 0
    assert "0.12" in readme_table({"hind": card}) and "| 0.12 |" in (tmp_path / "README.md").read_text()


def test_total_training_is_listed_in_either_card_layout(tmp_path):
    from tumbler_app.eval.report import results_markdown
    run = {"iterations": 3812, "samples": 93_700_000, "wall_s": 7200.0}
    flat = {"mode": "quad", "iterations": 65, "samples": 1_600_000, "wall_s": 712, "total_with_init_runs": run}
    nested = {**flat, "mode": "hind", "total_with_init_runs": {"total": run, "stages": {}}}
    text = results_markdown({"quad": flat, "hind": nested}, tmp_path)
    lines = [line for line in text.splitlines() if "with the runs it starts from" in line]
    assert len(lines) == 2 and all("3812 iterations, 93.7 M samples, 2.0 h" in line for line in lines)
