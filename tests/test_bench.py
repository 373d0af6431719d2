"""`tumbler bench`: the env against raw mj_step, and the training profile, on a real small run."""
import json

import numpy as np

import pytest

from tumbler_app.cli import main


def run_json(capsys, *args) -> dict:
    assert main(["bench", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_bench_times_real_physics_on_both_sides(capsys):
    from tumbler_app.learn.bench import _time_raw
    from tumbler_app.sim.env import EnvConfig, TumblerEnv
    (r,) = run_json(capsys, "--num-envs", "16", "--seconds", "0.5", "--threads", "1")["results"]
    assert r["num_envs"] == 16 and r["env_steps_per_s"] > 0 and r["raw_steps_per_s"] > 0
    assert r["ratio"] == pytest.approx(r["env_steps_per_s"] / r["raw_steps_per_s"], rel=0.01)
    # the raw side steps the physics for real: 10 control steps advance every env by 0.2 s
    env = TumblerEnv(EnvConfig(num_envs=4, threads=1))
    before = env.physics.state[:, 0].copy()
    _time_raw(env, 10)
    assert env.physics.state[:, 0] - before == pytest.approx(np.full(4, 0.2))


def test_profile_json_is_one_line_whose_physics_agrees_with_raw_stepping(capsys):
    p = run_json(capsys, "--profile", "--num-envs", "32", "--iterations", "1", "--threads", "1")
    assert set(p) == {"num_envs", "samples_per_s", "raw_steps_per_s", "ratio", "phases"}
    assert set(p["phases"]) == {"physics", "env", "policy", "bookkeeping", "update"}
    # two independent clocks: inside training, 24 control steps of 32 envs cannot take less
    # physics time than bare mj_step needs for the same steps (a phase timer that missed the
    # physics, or a raw clock that skipped it, would break this)
    physics_per_step = p["phases"]["physics"] / (24 * 32)
    assert physics_per_step > 0.5 / p["raw_steps_per_s"]
    assert p["ratio"] == pytest.approx(p["samples_per_s"] / p["raw_steps_per_s"], rel=0.01)
    assert 0 < p["ratio"] < 1.0       # training does the physics and more


@pytest.mark.parametrize("args, message", [(["--mode", "sideways"], "unknown mode"),
                                           (["--num-envs", "0"], "must be positive"),
                                           (["--seconds", "-1"], "--seconds must be positive")])
def test_bench_refuses_bad_values(capsys, args, message):
    assert main(["bench", *args]) == 2
    assert message in capsys.readouterr().err
