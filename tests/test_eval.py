"""`tumbler eval` end to end on small versions of the suites: the shipped quad policy against an
untrained network (a real difference the suite must see), the ablation suite's per-file model
cards, and the bad-input messages."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import write_untrained_checkpoint
from tumbler_app.cli import main

SHIPPED_QUAD = Path(__file__).resolve().parents[1] / "checkpoints" / "quad.pt"
SHIPPED_ROBUST_HIND = SHIPPED_QUAD.with_name("hind-robust.pt")


def run_paper(tmp_path, checkpoint, name) -> dict:
    out = tmp_path / f"{name}.json"
    rc = main(["eval", "--suite", "paper", "--mode", "quad", "--checkpoint", str(checkpoint), "--agents", "16",
               "--steps", "200", "--repeats", "1", "--terrain", "plane", "--out", str(tmp_path / "results"),
               "--json", str(out)])
    assert rc == 0
    return json.loads(out.read_text())


@pytest.mark.skipif(not SHIPPED_QUAD.is_file(), reason="no shipped quad policy")
@pytest.mark.artifacts
def test_paper_suite_tells_a_trained_walker_from_random_weights(tmp_path):
    trained = run_paper(tmp_path, SHIPPED_QUAD, "trained")
    untrained = run_paper(tmp_path, write_untrained_checkpoint(tmp_path, "quad"), "untrained")
    assert set(trained) >= {"suite", "mode", "checkpoint", "agents", "steps", "repeats", "terrains"}
    assert trained["floor_friction"] == 1.0
    plane, random_plane = trained["terrains"]["plane"], untrained["terrains"]["plane"]
    assert plane["success_mean"]["200"] >= 0.9
    # walking forward on the 0.8 m/s command, against a random network that falls or drifts
    assert 0.4 < plane["vx_mean"] < 1.2
    assert random_plane["vx_mean"] is None or abs(random_plane["vx_mean"] - 0.8) > abs(plane["vx_mean"] - 0.8)
    assert (tmp_path / "results" / "paper_quad.png").stat().st_size > 1000
    # the failures are accounted for: as many as the success rate says, each with the bodies that touched
    causes = random_plane["causes"]
    assert causes["failed"] == round((1 - random_plane["success_mean"]["200"]) * 16)
    assert causes["failed"] == 0 or sum(causes["first_contacts"].values()) >= causes["failed"]
    assert set(causes["first_contacts"]) <= {"trunk", *(f"{leg}_{part}" for leg in ("FL", "FR", "RL", "RR")
                                                         for part in ("hip", "thigh", "calf"))}


@pytest.mark.skipif(not SHIPPED_QUAD.is_file(), reason="no shipped quad policy")
@pytest.mark.artifacts
def test_come_down_suite_tells_the_shipped_quad_policy_from_random_weights():
    """From half-way-up bipedal stances the shipped quad policy lands on four feet (measured 1.00
    on front and hind at tilt 0.6 with 100 agents); a random network falls onto its hips."""
    from tumbler_app.eval.survival import come_down
    from tumbler_app.learn.checkpoint import load_policy

    trained = come_down(load_policy(SHIPPED_QUAD), agents=20, tilts=(0.6,))["rates"]
    assert trained["front"]["0.6"] >= 0.8 and trained["hind"]["0.6"] >= 0.8


def test_come_down_suite_fails_a_random_network(tmp_path):
    from tumbler_app.eval.survival import come_down
    from tumbler_app.learn.checkpoint import load_policy

    untrained = come_down(load_policy(write_untrained_checkpoint(tmp_path, "quad")), agents=20, tilts=(0.6,))
    assert untrained["rates"]["front"]["0.6"] <= 0.3


def test_ablation_suite_writes_each_files_own_card(tmp_path):
    folder = tmp_path / "ablation"
    folder.mkdir()
    for name, seed in (("tumbler_s1", 1), ("tumbler_s2", 2)):
        shutil.move(write_untrained_checkpoint(tmp_path, "quad", seed), folder / f"{name}.pt")
        shutil.move(tmp_path / "quad.json", folder / f"{name}.json")
    rc = main(["eval", "--suite", "ablation", "--mode", "quad", "--ablation-dir", str(folder), "--agents", "4",
               "--steps", "30", "--terrain", "uneven4", "--out", str(tmp_path / "results"), "--update-card"])
    assert rc == 0
    result = json.loads((tmp_path / "results" / "ablation_quad.json").read_text())
    summary = result["variants"]["tumbler"]["uneven4"]
    # the seeds' figures are the mean and population std of the two files' rates, each a count of 4 agents
    a, b = (result["variants"]["tumbler"]["files"][str(folder / f"{n}.pt")]["uneven4"]["success"]
            for n in ("tumbler_s1", "tumbler_s2"))
    assert a * 4 == round(a * 4) and b * 4 == round(b * 4)
    assert summary["seeds"] == 2 and summary["mean"] == pytest.approx((a + b) / 2)
    assert summary["std"] == pytest.approx(abs(a - b) / 2)
    for name in ("tumbler_s1", "tumbler_s2"):
        card = json.loads((folder / f"{name}.json").read_text())
        own = card["eval"]["ablation"]["success_at_last_step"]["uneven4"]["success"]
        assert own == result["variants"]["tumbler"]["files"][str(folder / f"{name}.pt")]["uneven4"]["success"]
        assert card["untrained"] is True           # the rest of the card is kept


def test_ablation_defaults_point_at_the_350_iteration_set():
    """`tumbler ablations` ships to, and `tumbler eval --suite ablation` reads, checkpoints/ablation-350:
    every variant for seeds 1-3, each card saying 350 iterations and its own ablation."""
    import argparse

    from tumbler_app.eval.cli import add_eval_args
    from tumbler_app.learn.ablations import VARIANTS, add_ablations_args
    parser = argparse.ArgumentParser()
    add_eval_args(parser)
    evaluated = parser.parse_args(["--suite", "ablation"]).ablation_dir
    parser = argparse.ArgumentParser()
    add_ablations_args(parser)
    trained = parser.parse_args([])
    assert evaluated == trained.dest == "checkpoints/ablation-350" and trained.iterations == 350
    folder = SHIPPED_QUAD.parents[1] / evaluated
    for variant, ablation in VARIANTS.items():
        for seed in trained.seeds:
            card = json.loads((folder / f"{variant}_s{seed}.json").read_text())
            assert (folder / f"{variant}_s{seed}.pt").is_file()
            assert card["iterations"] == 350 and card["ablation"] == ablation, card["checkpoint"]


@pytest.mark.parametrize("argv, message", [
    (["--suite", "paper", "--mode", "hind", "--terrain", "lava"], "lava"),
    (["--suite", "survival", "--mode", "front"], "'quad' policy, but --mode is 'front'"),
    (["--suite", "survival", "--mode", "quad", "--agents", "0"], "--agents must be positive"),
    (["--suite", "ablation", "--mode", "quad", "--ablation-dir", "nowhere"], "no ablation checkpoints"),
    (["--suite", "comedown", "--mode", "hind"], "use --mode quad"),
    (["--suite", "paper", "--mode", "quad", "--friction", "icy"], "--friction must be a number"),
    (["--suite", "paper", "--mode", "quad", "--friction", "3", "--repeats", "1", "--terrain", "plane"],
     "floor_friction must lie in [0.05, 2]"),
    (["--suite", "survival", "--mode", "quad", "--friction", "0.5"], "--friction applies to --suite paper only"),
    (["--suite", "robustness", "--mode", "quad", "--condition", "lava"], "unknown condition lava"),
    (["--suite", "survival", "--mode", "quad", "--condition", "kd0.5"],
     "--condition applies to --suite robustness only"),
])
def test_bad_input_is_one_clear_line(tmp_path, capsys, argv, message):
    ckpt = write_untrained_checkpoint(tmp_path, "quad")
    rc = main(["eval", *argv, "--checkpoint", str(ckpt), "--out", str(tmp_path / "results")])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_merge_adds_terrains_to_a_paper_result_measured_the_same_way(tmp_path, capsys):
    """Two terrains run apart and merged hold the figures of each run; a file measured with other
    settings is refused before anything runs, and is left as it was."""
    ckpt = write_untrained_checkpoint(tmp_path, "quad")
    out = tmp_path / "paper.json"
    base = ["eval", "--suite", "paper", "--mode", "quad", "--checkpoint", str(ckpt), "--agents", "8", "--steps", "60",
            "--repeats", "1", "--out", str(tmp_path / "results"), "--json"]
    assert main([*base, str(tmp_path / "alone.json"), "--terrain", "rough8"]) == 0
    assert main([*base, str(out), "--terrain", "plane"]) == 0
    plane = json.loads(out.read_text())["terrains"]["plane"]
    assert main([*base, str(out), "--terrain", "rough8", "--merge"]) == 0
    merged = json.loads(out.read_text())
    alone = json.loads((tmp_path / "alone.json").read_text())["terrains"]["rough8"]
    assert list(merged["terrains"]) == ["plane", "rough8"]
    for key in ("success_mean", "causes"):    # (vx traces may hold NaN, which never compares equal)
        assert merged["terrains"]["plane"][key] == plane[key] and merged["terrains"]["rough8"][key] == alone[key]
    before = out.read_text()
    capsys.readouterr()
    assert main([*base, str(out), "--terrain", "uneven4", "--merge", "--seed", "5"]) == 2
    assert "measured differently: seed 0 (now 5)" in capsys.readouterr().err and out.read_text() == before
    assert main([*base, str(tmp_path / "none.json"), "--terrain", "uneven4", "--merge"]) == 2
    assert "--merge needs the earlier paper result" in capsys.readouterr().err


def test_a_fixed_floor_friction_changes_nothing_else_the_randomisation_draws():
    from tumbler_app.sim.rollout import eval_env
    drawn, fixed = eval_env("quad", 8, seed=3, threads=1), eval_env("quad", 8, seed=3, threads=1, floor_friction=1.0)
    assert np.ptp(drawn.dr.friction) > 0.1 and (fixed.dr.friction == 1.0).all()
    floor = fixed.dr.floor
    assert all((m.geom_friction[floor, 0] == 1.0).all() for m in fixed.physics.models)
    for name in ("trunk_mass_offset", "kp_factor", "motor_strength", "joint_offset", "latency"):
        np.testing.assert_array_equal(getattr(drawn.dr, name), getattr(fixed.dr, name))
    np.testing.assert_array_equal(drawn.physics.state, fixed.physics.state)
    # on the nominal robot too (the robustness suite's icy floor)
    icy = eval_env("quad", 4, seed=3, threads=1, randomize=False, floor_friction=0.25)
    assert all((m.geom_friction[icy.dr.floor, 0] == 0.25).all() for m in icy.physics.models)
    assert len({m.body_mass[1] for m in icy.physics.models}) == 1
    drawn.close(), fixed.close(), icy.close()


def test_each_robustness_condition_is_the_change_the_issue_names():
    """Applied to the nominal robot, each condition changes its one quantity by the named amount
    (Nms/rad, Nm, kg, floor friction, gain factors, 20 ms of latency) and nothing else of those."""
    from tumbler_app.eval.robustness import CONDITIONS
    from tumbler_app.sim.rollout import eval_env
    from tumbler_app.sim.timing import CONTROL_DT, SUBSTEPS

    def state(env):
        m, act = env.physics.models[0], env.index.actuator_ids
        return {"damping": m.dof_damping[env.dr.dofs].copy(), "frictionloss": m.dof_frictionloss[env.dr.dofs].copy(),
                "trunk_kg": m.body_mass[env.dr.trunk], "robot_kg": m.body_subtreemass[env.dr.trunk], "floor": m.geom_friction[env.dr.floor, 0].copy(),
                "kp": m.actuator_gainprm[act, 0].copy(), "kd": -m.actuator_biasprm[act, 2].copy(),
                "latency_s": env.dr.latency[0] * CONTROL_DT / SUBSTEPS}
    nominal = state(eval_env("quad", 2, seed=0, randomize=False))
    expect = {"damping1.0": {"damping": nominal["damping"] + 1.0},
              "frictionloss0.3": {"frictionloss": nominal["frictionloss"] + 0.3},
              # the robot's mass too, which the CoM sensor divides by
              "payload3kg": {"trunk_kg": nominal["trunk_kg"] + 3.0, "robot_kg": nominal["robot_kg"] + 3.0},
              "floor_friction0.25": {"floor": np.full_like(nominal["floor"], 0.25)},
              "kd0.5": {"kd": nominal["kd"] * 0.5}, "kd2": {"kd": nominal["kd"] * 2.0},
              "motor0.8": {"kp": nominal["kp"] * 0.8, "kd": nominal["kd"] * 0.8}, "latency20ms": {"latency_s": 0.020},
              "nominal": {}}
    assert set(expect) == set(CONDITIONS)
    for name, changed in expect.items():
        env = eval_env("quad", 2, seed=0, randomize=False)
        CONDITIONS[name](env)
        got = state(env)
        for key, value in {**nominal, **changed}.items():
            np.testing.assert_allclose(got[key], value, rtol=1e-9, atol=1e-12, err_msg=f"{name}: {key}")
        env.close()


@pytest.mark.skipif(not SHIPPED_ROBUST_HIND.is_file(), reason="no shipped hind-robust policy")
@pytest.mark.artifacts
def test_robustness_suite_tells_the_shipped_hind_policy_from_random_weights(tmp_path):
    """Two conditions, 8 agents, the full 20 s with both kicks: the shipped hind-robust policy stands
    up and stays up, an untrained network never stands up, and every agent that is not upright has
    exactly one cause."""
    results = {}
    for name, ckpt in (("trained", SHIPPED_ROBUST_HIND), ("untrained", write_untrained_checkpoint(tmp_path, "hind"))):
        out = tmp_path / f"{name}.json"
        assert main(["eval", "--suite", "robustness", "--mode", "hind", "--checkpoint", str(ckpt), "--agents", "8",
                     "--condition", "nominal", "--condition", "kd0.5", "--out", str(tmp_path / "results"),
                     "--json", str(out)]) == 0
        results[name] = json.loads(out.read_text())
    trained, untrained = results["trained"], results["untrained"]
    assert {k: trained[k] for k in ("suite", "mode", "agents")} == {"suite": "robustness", "mode": "hind", "agents": 8}
    assert list(trained["conditions"]) == ["nominal", "kd0.5"]
    assert (tmp_path / "results" / "robustness_hind.png").is_file()
    for result in (trained, untrained):
        for c in result["conditions"].values():
            assert sum(c["causes"].values()) == round((1 - c["upright_rate"]) * 8)
    nominal = trained["conditions"]["nominal"]
    assert nominal["upright_rate"] >= 7 / 8 and nominal["vx_error"] < 0.3
    assert all(c["upright_rate"] == 0.0 and c["causes"]["no_stand_up"] == 8 for c in untrained["conditions"].values())
    assert untrained["passed"] is False


def test_unknown_suite_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["eval", "--suite", "dance"])
    assert exc.value.code == 2 and "invalid choice: 'dance'" in capsys.readouterr().err


def test_a_flight_phase_is_standing_but_a_launch_is_not():
    """PostureTracker: front-leg stance, base upright at 0.45 m; both front feet leave the ground.
    Up to 0.3 s in the air (a hop) still counts as standing, longer does not."""
    import numpy as np

    from tumbler_app.sim.rollout import FLIGHT_STEPS, PostureTracker

    rot = np.array([[[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]])   # nose down: body -x is up
    def state(front_feet_down: bool) -> dict:
        contact = np.array([[front_feet_down, front_feet_down, False, False]])
        return {"rot": rot, "base_height": np.array([0.45]), "feet_contact": contact,
                "trunk_contact": np.array([False]), "limb_contacts": np.array([0]),
                "body_contacts": np.zeros((1, 13), bool)}
    track = PostureTracker("front", 1)
    track.update(state(True), 0)
    assert track.standing(state(True))[0] and track.stand_step[0] == 0
    for t in range(1, FLIGHT_STEPS + 1):
        track.update(state(False), t)
    assert track.standing(state(False))[0]
    track.update(state(False), FLIGHT_STEPS + 1)
    assert not track.standing(state(False))[0]
    track.update(state(True), FLIGHT_STEPS + 2)
    assert track.standing(state(True))[0]


def test_eval_envs_never_reset_an_agent_on_the_ground():
    """The suites judge contacts themselves; the env must not restart a robot that lies on its
    thighs (it did: the recovery and after-kick figures re-dropped such agents into fresh starts)."""
    import numpy as np
    import torch
    from tumbler_app.sim.rollout import eval_env
    env = eval_env("hind", 8, start="fallen", threads=1)
    touched = np.zeros(8, bool)
    for _ in range(100):
        env.step(torch.zeros(8, 12))
        touched |= env.measure()["limb_contacts"] > 0
    assert touched.any()                       # lying on its side, legs on the ground
    assert (env._episode_length == 100).all()  # and still the same episode
    env.close()


SHIPPED_HIND = Path(__file__).resolve().parents[1] / "checkpoints" / "hind.pt"


@pytest.mark.skipif(not SHIPPED_HIND.is_file(), reason="no shipped hind policy")
@pytest.mark.artifacts
def test_recovery_roll_option_starts_part_of_the_way_over(tmp_path):
    """--roll F starts the robot rolled only a fraction F of the way onto a side or the back: the
    body's up axis stays near vertical at 0.2 and points sideways or down at 1."""
    from tumbler_app.sim.rollout import eval_env
    up = {}
    for roll in (0.2, 1.0):
        env = eval_env("hind", 30, start="fallen", fallen_tilt=(roll, roll))
        up[roll] = env.measure()["rot"][:, 2, 2]          # body z . world z
        env.close()
    assert up[0.2].min() > 0.5 and up[1.0].max() < 0.5 and (up[1.0] < -0.5).any()
    for roll in ("0.2", "1"):
        out = tmp_path / f"rec_{roll}.json"
        assert main(["eval", "--suite", "recovery", "--mode", "hind", "--checkpoint", str(SHIPPED_HIND),
                     "--agents", "30", "--roll", roll, "--out", str(tmp_path), "--json", str(out)]) == 0
        result = json.loads(out.read_text())
        assert result["roll"] == float(roll) and "after_kicks" not in result
        # measured 0.97 at 0.2 and 1.00 at 1 (30 agents, seed 0)
        assert result["recovered_rate"] >= 0.8, result
    # holding the default pose never rears up onto the hind legs, however little it was rolled
    from conftest import hold_pose_policy
    from tumbler_app.eval.survival import recovery
    assert recovery(hold_pose_policy, "hind", agents=30, roll=0.2)["recovered_rate"] == 0.0
    for bad in (["--roll", "1.5"], ["--roll", "0"], ["--roll", "0.5", "--update-card"]):
        assert main(["eval", "--suite", "recovery", "--mode", "hind", "--checkpoint", str(SHIPPED_HIND),
                     "--out", str(tmp_path), *bad]) != 0
    assert main(["eval", "--suite", "survival", "--mode", "hind", "--roll", "0.5", "--out", str(tmp_path)]) != 0


@pytest.mark.skipif(not all((SHIPPED_QUAD.parent / f"{m}.pt").is_file() for m in ("hind", "front")),
                    reason="needs the shipped hind, front and quad policies")
@pytest.mark.artifacts
def test_transitions_suite_switches_the_shipped_policies(tmp_path):
    out = tmp_path / "transitions.json"
    assert main(["eval", "--suite", "transitions", "--mode", "quad", "--checkpoints", str(SHIPPED_QUAD.parent),
                 "--agents", "16", "--json", str(out), "--out", str(tmp_path / "results")]) == 0
    result = json.loads(out.read_text())
    assert set(result["rates"]) == {"quad->hind", "hind->quad", "quad->front", "front->quad"}
    assert all(rate >= 0.8 for rate in result["rates"].values()), result["rates"]
    # the bipedal policies never learned to take over from each other; via quad they can
    via, direct = result["via_quad"]["rates"], result["via_quad"]["direct_rates"]
    assert via["hind->front"] >= direct["hind->front"] + 0.4 and via["front->hind"] >= direct["front->hind"] + 0.4
