"""`tumbler bench`: the env against raw mj_step, and the training profile, on a real small run."""
import json

import pytest

from tumbler_app.cli import main


def run_json(capsys, *args) -> dict:
    assert main(["bench", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_bench_times_the_env_against_raw_stepping(capsys):
    (r,) = run_json(capsys, "--num-envs", "16", "--seconds", "0.5", "--threads", "1")["results"]
    assert r["num_envs"] == 16 and r["env_steps_per_s"] > 0 and r["raw_steps_per_s"] > 0
    # the env does everything raw stepping does and more, so it cannot be much faster
    assert 0.0 < r["ratio"] < 1.2


def test_profile_splits_a_real_training_iteration(capsys):
    (p,) = run_json(capsys, "--profile", "--num-envs", "32", "--iterations", "1", "--threads", "1")["profiles"]
    phases = p["seconds_per_iteration"]
    assert set(phases) == {"physics", "env", "policy_forward", "other_collection", "ppo_update"}
    assert phases["physics"] > 0 and phases["policy_forward"] > 0 and phases["ppo_update"] > 0
    assert phases["env"] > 0 and phases["other_collection"] > -0.01
    assert sum(phases.values()) == pytest.approx(p["total_s"], abs=0.01)
    assert p["samples_per_s"] == pytest.approx(32 * 24 / p["total_s"], rel=0.01)


@pytest.mark.parametrize("args, message", [(["--mode", "sideways"], "unknown mode"),
                                           (["--num-envs", "0"], "must be positive"),
                                           (["--seconds", "-1"], "--seconds must be positive")])
def test_bench_refuses_bad_values(capsys, args, message):
    assert main(["bench", *args]) == 2
    assert message in capsys.readouterr().err
