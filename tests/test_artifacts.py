"""Smoke tests of the shipped policies (checkpoints/hind.pt, quad.pt, front.pt): on small runs of
the survival, push and estimator suites each must clearly beat a policy that holds the default
pose (conftest.hold_pose_policy).  They judge the files, not the code, so a retrained checkpoint
that regresses fails here.  `pytest -m artifacts` runs only these (and the other tests that judge
a shipped checkpoint); a plain `pytest` runs them too.

The figures in the comments were measured on this machine with these arguments (seed 0)."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from conftest import hold_pose_policy
from tumbler_app.eval.paper import estimator_suite, push_suite
from tumbler_app.eval.survival import survival

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"
MODES = ("hind", "quad", "front")

pytestmark = pytest.mark.artifacts


@lru_cache(maxsize=None)
def shipped(mode: str):
    from tumbler_app.learn.checkpoint import load_policy
    path = CHECKPOINTS / f"{mode}.pt"
    assert path.is_file(), f"{path} is not there: the shipped {mode} policy is missing"
    policy = load_policy(path)
    assert policy.mode == mode
    return policy


def norm(values) -> float:
    return float(np.linalg.norm(values))


@pytest.mark.parametrize("mode", MODES)
def test_survival_shipped_policy_beats_holding_the_pose(mode):
    """16 agents, 6 s of commands and kicks, then the forward-velocity hold.  On two legs holding
    the pose never stands (upright 0); the shipped hind and front policies stand up within 1.5 s
    and stay up.  On four legs holding the pose does stand, so there the difference is walking:
    the mean forward error is ~0.5 m/s standing still (the command), 0.05-0.07 m/s shipped."""
    policy = shipped(mode)
    mine = survival(policy, mode, agents=16, seconds=6)
    held = survival(hold_pose_policy, mode, agents=16, seconds=6)
    assert mine["upright_rate"] >= 0.8, mine
    assert mine["vx_error"] <= 0.15 and mine["vx_rmse"] <= 0.15, mine
    assert held["vx_error"] >= 0.4, held
    assert mine["vx_error"] <= held["vx_error"] / 3
    if mode != "quad":
        assert held["upright_rate"] == 0.0 and held["stand_up_time_s"] is None, held
        assert mine["stand_up_time_s"] is not None and mine["stand_up_time_s"] <= 1.5, mine
    else:
        assert mine["passed"] and not held["passed"]


PUSH = {  # directions, magnitudes (m/s), agents per cell: 80 agents in one batch each
    "hind": (4, (0.25, 0.5, 1.0, 1.5), 5),
    "quad": (4, (0.5, 1.0, 1.5, 2.0, 2.5), 4),
}


@pytest.mark.parametrize("mode", tuple(PUSH))    # the modes the push suite has cells for
def test_push_shipped_policy_beats_holding_the_pose(mode):
    """The largest kick after which >= 90% of a cell still stands, per direction.  Holding the pose
    never rears up, so on two legs it scores 0 everywhere; the shipped hind policy takes >= 0.5 m/s
    from every side (measured 1.5, 1.0, 1.0, 1.0).  On four legs a stiff default pose survives ~1 m/s
    (measured 0.5, 1.0, 1.0, 1.0); the shipped quad policy as much or more from every side and
    0.6 m/s more on average (1.5, 2.0, 1.0, 1.5)."""
    directions, magnitudes, per_cell = PUSH[mode]
    mine = push_suite(shipped(mode), mode, directions, magnitudes, per_cell)["max_survived_mps"]
    held = push_suite(hold_pose_policy, mode, directions, magnitudes, per_cell)["max_survived_mps"]
    assert set(mine) == set(held) and len(mine) == directions
    assert all(mine[d] >= held[d] for d in mine), (mine, held)
    if mode == "hind":
        assert all(v == 0.0 for v in held.values()), held
        assert min(mine.values()) >= 0.5, mine
    else:
        assert np.mean(list(mine.values())) >= np.mean(list(held.values())) + 0.25, (mine, held)


@pytest.mark.parametrize("mode", MODES)
def test_estimator_shipped_policy_beats_a_zero_estimate(mode):
    """16 agents, 6 s.  The hold-pose policy estimates zeros, so its RMSE is the size of the true
    quantities: for the CoM-CoP vector that is its ~0.25 m height, which the shipped estimator gets
    to within ~0.09 m (all three axes together).  Its body-velocity RMSE on a robot standing still
    says little, so the velocity estimate is judged on the shipped policy's own walk: the same
    actions with the estimate replaced by zeros (the same rollout, since the actions do not read
    the returned estimate) err ~2.5x as much (measured 0.47 vs 0.19 m/s hind, 0.37 vs 0.14 quad)."""
    policy = shipped(mode)

    def blind(obs, history):
        actions, estimate = policy(obs, history)
        return actions, np.zeros_like(estimate)

    mine = estimator_suite(policy, mode, agents=16, seconds=6)
    held = estimator_suite(hold_pose_policy, mode, agents=16, seconds=6)
    zero = estimator_suite(blind, mode, agents=16, seconds=6)
    # the same walk: the true traces of the one agent kept agree
    np.testing.assert_allclose(zero["trace_true"], mine["trace_true"])
    assert norm(mine["com_cop_rmse"]) <= 0.6 * norm(held["com_cop_rmse"]), (mine["com_cop_rmse"], held["com_cop_rmse"])
    assert norm(mine["velocity_rmse"]) <= 0.6 * norm(zero["velocity_rmse"]), (mine["velocity_rmse"],
                                                                              zero["velocity_rmse"])
    assert max(mine["velocity_rmse"]) <= 0.25 and max(mine["com_cop_rmse"]) <= 0.15, mine
