"""Training recipes: stages as frozen dataclasses, resolved, overridden and validated on the CLI,
run as one resumable run (real short trainings), with the curriculum state kept on resume."""
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tumbler_app.cli import main
from tumbler_app.learn.recipes import Recipe, Stage, get_recipe, override, recipes
from tumbler_app.robot.terrain import MIXED

ROOT = Path(__file__).resolve().parents[1]


def test_every_recipe_resolves_and_its_stages_are_frozen(capsys):
    for name, recipe in recipes().items():
        assert main(["train", "--recipe", name, "--dry-run"]) == 0
        printed = json.loads(capsys.readouterr().out)
        assert printed["mode"] == recipe.mode and [s["name"] for s in printed["stages"]] == \
            [s.name for s in recipe.stages]
        with pytest.raises(dataclasses.FrozenInstanceError):
            recipe.stages[0].iterations = 1
    # a stage's name is its run folder: two stages of one name would share it
    with pytest.raises(ValueError, match="stage names repeat"):
        Recipe("x", "hind", (Stage("a", 1, init="fresh"), Stage("a", 1)))


def test_set_overrides_one_stage_or_all_and_validates():
    r = override(get_recipe("hind"), "robust.ppo.learning_rate=3e-4")
    assert r.stage("robust").ppo.learning_rate == 3e-4 and r.stage("flat").ppo.learning_rate == 1e-3
    r = override(r, "iterations=7")
    assert {s.iterations for s in r.stages} == {7}
    r = override(r, "env.push_interval_range=[4, 9]")
    assert r.stage("flat").env.push_interval_range == (4, 9)
    for bad, message in [("robust.ppo.learnig_rate=1", "no field 'learnig_rate'"),
                         ("iterations=many", "expected a int"), ("env=3", "is a group"), ("noequals", "key=value")]:
        with pytest.raises(ValueError, match=message):
            override(get_recipe("hind"), bad)


@pytest.mark.parametrize("argv, message", [
    (["--recipe", "hind", "--set", "env.terrain=moon"], "unknown terrain 'moon'"),
    (["--recipe", "hind", "--stage", "nope"], "has no stage 'nope'"),
    (["--recipe", "hind", "--num-envs", "8"], "a recipe sets these itself"),
    (["--recipe", "hind", "--set", "robust.ppo.mirror=-1"], "mirror must lie in [0, 100]"),
    (["--recipe", "quad", "--set", "walk.env.episode_s=0.5"], "episode_s must lie in [2, 60]"),
    (["--recipe", "front", "--set", "ppo.action_std=0"], "action_std must lie in (0, 3]"),
    (["--recipe", "front", "--set", "ppo.action_std_final=0.2"], "action_std_final needs an action_std"),
    (["--recipe", "front", "--set", "ppo.action_std=0.3", "--set", "ppo.action_std_final=0.9"],
     "must lie in (0, action_std]"),
    (["--recipe", "hind", "--stage", "getup", "--set", "getup.critic_init=checkpoints/base/quad-all-levels-368.pt"],
     "critic_init needs init to be a file, not 'previous'"),
    (["--recipe", "hind", "--stage", "getup", "--set", "getup.average=['checkpoints/base/hind-flat.pt']"],
     "average needs init to be a training checkpoint, not 'previous'"),
    (["--recipe", "hind-robust", "--stage", "soup", "--set", "soup.average=['nowhere/model_1.pt']"],
     "average nowhere/model_1.pt: no such file"),
    (["--recipe", "hind", "--set", "flat.iterations=0"], "iterations may be 0 in a stage that averages"),
    (["--recipe", "hind-robust", "--stage", "soup", "--set", "soup.average_share=1.5"],
     "average_share must be a number in (0, 1)"),
    (["--recipe", "hind-robust", "--stage", "rebumpy", "--set", "rebumpy.average_share=0.2"], "and needs average"),
    (["--recipe", "dance"], "unknown recipe 'dance'"),
    (["--stage", "flat"], "need --recipe"),
    (["--recipe", "hind", "--set", "env.randomization=huge"], "unknown randomization"),
    (["--recipe", "hind", "--set", "ppo.schedule=slow"], "schedule must be one of adaptive, fixed, got 'slow'"),
    (["--recipe", "hind", "--set", "env.tracking_sigma=5.0"], "tracking_sigma must lie in [0.01, 2], got 5.0"),
])
def test_bad_recipe_input_is_refused(capsys, tmp_path, argv, message):
    assert main(["train", *argv, "--run-dir", str(tmp_path / "r")]) == 2
    assert message in capsys.readouterr().err


def test_a_stage_that_starts_from_the_previous_one_needs_it(capsys, tmp_path):
    assert main(["train", "--recipe", "hind", "--stage", "getup", "--run-dir", str(tmp_path)]) == 2
    assert "starts from stage flat" in capsys.readouterr().err


def _train(*args):
    return subprocess.run([sys.executable, "-m", "tumbler_app.cli", "train", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_a_recipe_runs_its_stages_in_order_and_resumes_with_its_curriculum(tmp_path):
    base = ["--recipe", "hind", "--run-dir", str(tmp_path), "--threads", "1", "--set", "num_envs=16",
            "--set", "iterations=2", "--set", "robust.env.curriculum_init_level=9",
            "--set", "rearup.env.curriculum_keep_after=0.5"]
    done = _train(*base)
    assert done.returncode == 0, done.stdout + done.stderr
    for stage in ("flat", "getup", "robust", "rearup"):
        run = json.loads((tmp_path / stage / "run.json").read_text())
        assert run["recipe"]["name"] == "hind" and run["recipe"]["stage"] == stage
        assert run["commit"] and run["env_cfg"]["terrain"] == ("plane" if stage in ("flat", "getup") else "mixed")
        card = json.loads((tmp_path / stage / "policy.json").read_text())
        assert card["recipe"]["stage"] == stage and card["commit"] == run["commit"]
    assert json.loads((tmp_path / "getup" / "run.json").read_text())["init"].endswith("flat/model_2.pt")
    assert json.loads((tmp_path / "robust" / "run.json").read_text())["env_cfg"]["randomization"] == "wide"
    rearup = json.loads((tmp_path / "rearup" / "run.json").read_text())
    assert rearup["init"].endswith("robust/model_2.pt") and rearup["env_cfg"]["curriculum_keep_after"] == 0.5
    # run again: finished stages are skipped
    again = _train(*base)
    assert again.returncode == 0 and again.stdout.count("is done") == 4
    # raise the robust stage's target: it resumes, with the curriculum levels it saved
    saved = torch.load(tmp_path / "robust" / "model_2.pt", weights_only=True)["curriculum"]["level"]
    more = _train(*base[:-6], "--set", "robust.iterations=3", "--stage", "robust", "--save-minutes", "0")
    assert more.returncode == 0, more.stdout + more.stderr
    assert "resumed from model_2.pt" in more.stdout
    after = torch.load(tmp_path / "robust" / "model_3.pt", weights_only=True)["curriculum"]["level"]
    # one more iteration (24 steps) moves only the envs whose episodes ended, a level per episode
    assert (after == saved).float().mean() > 0.5 and (after - saved).abs().max() <= 3
    assert saved.float().mean() > 2     # began on levels 0-9 as set, not on the default 0-3
    # the history's overall and per-type levels are the curriculum's at that iteration's end
    kind = torch.load(tmp_path / "robust" / "model_3.pt", weights_only=True)["curriculum"]["kind"]
    last = json.loads((tmp_path / "robust" / "history.jsonl").read_text().splitlines()[-1])
    assert last["iteration"] == 3 and set(last["terrain_levels"]) == set(MIXED.types)
    assert last["terrain_level"] == pytest.approx(after.float().mean().item())
    for k, t in enumerate(MIXED.types):
        assert last["terrain_levels"][t] == pytest.approx(after[kind == k].float().mean().item())
