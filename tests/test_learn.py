"""The learner: networks, the concurrent estimator loss, checkpoints, export, and short training
runs (a stand-in env for the runner's bookkeeping, the real MuJoCo env for the end-to-end run)."""
from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tumbler_app.learn import checkpoint as ckpt
from tumbler_app.learn.config import train_config
from tumbler_app.learn.networks import TumblerNet
from tumbler_app.learn.ppo import TumblerPPO, combine_losses
from tumbler_app.learn.runner import TumblerRunner, list_checkpoints
from tumbler_app.learn.train import UsageError, add_train_args, resolve_settings, run_train

CRITIC_DIM = 84


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    # These batches are tiny: a second thread only adds barrier waits (costly on a busy machine).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


class StandInEnv:
    """rsl-rl VecEnv with the real env's observation groups and trivial dynamics: reward for
    actions near zero, random terminations, estimator target a function of the history."""

    num_actions = 12

    def __init__(self, num_envs: int = 32, seed: int = 0, critic_dim: int = CRITIC_DIM, estimate_dim: int = 6):
        self.num_envs = num_envs
        self.critic_dim = critic_dim
        self.estimate_dim = estimate_dim
        self.max_episode_length = 50
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.device = "cpu"
        self.cfg = {"stand_in": True, "num_envs": num_envs}
        self.gen = torch.Generator().manual_seed(seed)

    def get_observations(self) -> TensorDict:
        n, g = self.num_envs, self.gen
        history = torch.randn(n, 180, generator=g)
        return TensorDict({
            "policy": history[:, -45:].clone(),
            "history": history,
            "critic": torch.randn(n, self.critic_dim, generator=g),
            "estimator_target": history[:, :self.estimate_dim] * 0.5,
        }, batch_size=[n])

    def step(self, actions: torch.Tensor):
        self.episode_length_buf += 1
        time_outs = self.episode_length_buf >= self.max_episode_length
        dones = time_outs | (torch.rand(self.num_envs, generator=self.gen) < 0.02)
        self.episode_length_buf[dones] = 0
        rewards = torch.exp(-actions.square().mean(dim=1))
        return self.get_observations(), rewards, dones, {"time_outs": time_outs, "log": {"/stand_in": 1.0}}


def make_alg(env, beta=0.5, ablation="none", seed=0) -> TumblerPPO:
    torch.manual_seed(seed)
    cfg = train_config(ablation=ablation, beta=beta)
    cfg["multi_gpu"] = None
    return TumblerPPO.construct_algorithm(env.get_observations(), env, cfg, "cpu")


def fill_rollout(alg, env, steps=24):
    with torch.inference_mode():
        obs = env.get_observations()
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)


def params(module):
    return [p.detach().clone() for p in module.parameters()]


def changed(before, module):
    return any(not torch.equal(a, b.detach()) for a, b in zip(before, module.parameters()))


# ---------------------------------------------------------------- networks and losses

def test_network_shapes():
    net = TumblerNet()
    actions, estimate = net(torch.zeros(5, 45), torch.zeros(5, 180))
    assert actions.shape == (5, 12) and estimate.shape == (5, 6)
    assert net.mlp[0].in_features == 51 and net.estimator[0].in_features == 180
    assert [m.out_features for m in net.mlp if isinstance(m, torch.nn.Linear)] == [512, 256, 128, 12]
    assert [m.out_features for m in net.estimator if isinstance(m, torch.nn.Linear)] == [256, 128, 6]
    vanilla = TumblerNet(use_estimator=False)
    actions, estimate = vanilla(torch.zeros(3, 45), torch.zeros(3, 180))
    assert vanilla.mlp[0].in_features == 45 and actions.shape == (3, 12) and torch.isnan(estimate).all()

    env = StandInEnv(8)
    alg = make_alg(env)
    assert alg.actor.mlp[0].in_features == 51 and alg.critic.mlp[0].in_features == CRITIC_DIM
    assert alg.actor(env.get_observations()).shape == (8, 12)
    assert make_alg(env, ablation="vanilla").actor.mlp[0].in_features == 45


def test_policy_gradient_reaches_estimator():
    env = StandInEnv(16)
    actor = make_alg(env).actor
    obs = env.get_observations()
    actor(obs, stochastic_output=True)
    policy_loss = -actor.get_output_log_prob(torch.randn(16, 12)).mean()   # a policy-gradient-shaped loss
    policy_loss.backward()
    grads = [p.grad for p in actor.estimator.parameters()]
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0


def test_actor_never_reads_the_estimator_target():
    env = StandInEnv(4)
    actor = make_alg(env).actor
    obs = env.get_observations()
    before = actor(obs)
    obs["estimator_target"] = obs["estimator_target"] + 100.0
    assert torch.equal(before, actor(obs))


def test_estimator_loss_is_eq15():
    env = StandInEnv(6)
    actor = make_alg(env).actor
    obs = env.get_observations()
    actor(obs)
    losses = actor.estimator_losses(obs)
    err = (actor.last_estimate - obs["estimator_target"]).square()
    assert torch.allclose(losses["estimator"], err[:, :3].mean() + err[:, 3:].mean())


def test_beta_weighting():
    p, r = torch.tensor(2.0), torch.tensor(6.0)
    assert combine_losses(p, r, 0.5) == 4.0
    assert combine_losses(p, r, 0.25) == 0.25 * 6 + 0.75 * 2
    assert combine_losses(p, None, 0.5) == 2.0          # vanilla: plain PPO

    env = StandInEnv(32)
    # beta = 1: the regression loss alone; only the estimator learns.
    alg = make_alg(env, beta=1.0)
    head, critic, estimator = params(alg.actor.mlp), params(alg.critic), params(alg.actor.estimator)
    fill_rollout(alg, env)
    losses = alg.update()
    assert not changed(head, alg.actor.mlp) and not changed(critic, alg.critic)
    assert changed(estimator, alg.actor.estimator)
    assert {"estimator", "estimator_velocity", "estimator_com_cop", "surrogate", "value"} <= set(losses)
    assert all(math.isfinite(v) for v in losses.values())
    # beta = 0: the policy loss alone still moves the estimator (the estimate is not detached).
    alg = make_alg(env, beta=0.0)
    estimator = params(alg.actor.estimator)
    fill_rollout(alg, env)
    alg.update()
    assert changed(estimator, alg.actor.estimator)


def test_mixed_precision_update_runs():
    env = StandInEnv(32)
    torch.manual_seed(0)
    cfg = train_config()
    cfg["multi_gpu"] = None
    cfg["algorithm"]["use_mixed_precision"] = True
    alg = TumblerPPO.construct_algorithm(env.get_observations(), env, cfg, "cpu")
    fill_rollout(alg, env)
    assert alg.storage.values.dtype == torch.float32
    losses = alg.update()
    assert all(math.isfinite(v) for v in losses.values())
    assert all(p.dtype == torch.float32 for p in alg.actor.parameters())



def test_auto_precision_takes_bf16_only_from_a_cpu_with_native_bf16():
    from tumbler_app.learn.config import cpu_has_fast_bf16, resolve_precision
    amd = "processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma\n"
    sapphire = "processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"
    assert not cpu_has_fast_bf16(amd)
    assert cpu_has_fast_bf16(sapphire)
    assert resolve_precision("fp32") == "fp32" and resolve_precision("bf16") == "bf16"
    assert resolve_precision("auto") == ("bf16" if cpu_has_fast_bf16() else "fp32")
    with pytest.raises(ValueError, match="unknown precision"):
        resolve_precision("fp8")


# ---------------------------------------------------------------- checkpoints

def saved_policy(tmp_path, ablation="none"):
    env = StandInEnv(4)
    actor = make_alg(env, ablation=ablation).actor
    path = ckpt.save_policy(tmp_path / f"{ablation}.pt", actor.state_dict(), {"mode": "hind", "ablation": ablation})
    return actor, path, env


def test_checkpoint_round_trip(tmp_path):
    actor, path, env = saved_policy(tmp_path)
    policy = ckpt.load_policy(path)
    assert (policy.mode, policy.ablation, policy.has_estimator) == ("hind", "none", True)
    obs = env.get_observations()
    actions, estimate = policy(obs["policy"].numpy(), obs["history"].numpy())
    assert actions.shape == (4, 12) and estimate.shape == (4, 6) and actions.dtype == np.float32
    with torch.no_grad():
        expected = actor(obs)
    np.testing.assert_allclose(actions, expected.numpy(), atol=1e-6)
    np.testing.assert_allclose(estimate, actor.last_estimate.numpy(), atol=1e-6)
    card = ckpt.write_model_card(path, {"mode": "hind", "iterations": np.int64(3)})
    assert card == path.with_suffix(".json") and json.loads(card.read_text())["iterations"] == 3
    with pytest.raises(ValueError, match=r"\(B, 45\)"):
        policy(np.zeros((1, 44), np.float32), np.zeros((1, 180), np.float32))

    vanilla = ckpt.load_policy(saved_policy(tmp_path, "vanilla")[1])
    actions, estimate = vanilla(np.zeros((1, 45), np.float32), np.zeros((1, 180), np.float32))
    assert not vanilla.has_estimator and actions.shape == (1, 12) and np.isnan(estimate).all()


def test_checkpoint_refusals(tmp_path):
    with pytest.raises(ckpt.CheckpointError, match="no such"):
        ckpt.load_policy(tmp_path / "missing.pt")

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(os.urandom(2048))
    with pytest.raises(ckpt.CheckpointError, match="corrupt.pt"):
        ckpt.load_policy(corrupt)

    _, good, _ = saved_policy(tmp_path)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(ckpt.CheckpointError, match="truncated.pt"):
        ckpt.load_policy(truncated)

    state = TumblerNet().state_dict()
    state["mlp.0.weight"] = torch.zeros(512, 50)       # actor input 50 instead of 51
    wrong = tmp_path / "wrong_shape.pt"
    torch.save({"format": ckpt.FORMAT, "version": 1, "actor_state": state, "meta": {"mode": "hind"}}, wrong)
    with pytest.raises(ckpt.CheckpointError, match="wrong_shape.pt.*actor input 50"):
        ckpt.load_policy(wrong)

    torch.save({"format": ckpt.FORMAT, "version": 1, "actor_state": TumblerNet().state_dict(),
                "meta": {"mode": "moonwalk"}}, tmp_path / "mode.pt")
    with pytest.raises(ckpt.CheckpointError, match="moonwalk"):
        ckpt.load_policy(tmp_path / "mode.pt")

    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    with pytest.raises(ckpt.CheckpointError, match="expected a dict"):
        ckpt.load_policy(tmp_path / "tensor.pt")


class _RunsCodeWhenUnpickled:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))   # unpickling would create the marker file


def test_pickled_code_is_never_run(tmp_path):
    marker = tmp_path / "code_ran"
    evil = tmp_path / "evil.pt"
    torch.save({"format": ckpt.FORMAT, "version": 1, "actor_state": TumblerNet().state_dict(),
                "meta": {"mode": "hind"}, "payload": _RunsCodeWhenUnpickled(marker)}, evil)
    with pytest.raises(ckpt.CheckpointError, match="evil.pt.*refused"):
        ckpt.load_policy(evil)
    assert not marker.exists()


# ---------------------------------------------------------------- export

@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
def test_export_reproduces_torch(tmp_path):
    from tumbler_app.learn.export import export_policy
    for ablation in ("none", "vanilla"):
        _, path, _ = saved_policy(tmp_path, ablation)
        report = export_policy(path, tmp_path / "export")
        assert report["ok"], report
        assert max(report["max_abs_difference"].values()) < 1e-5
    scripted = torch.jit.load(str(tmp_path / "export" / "none.torchscript.pt"))
    actions, estimate = scripted(torch.zeros(2, 45), torch.zeros(2, 180))
    assert actions.shape == (2, 12) and estimate.shape == (2, 6)


# ---------------------------------------------------------------- runner and CLI

def parse(*argv):
    parser = argparse.ArgumentParser()
    add_train_args(parser)
    return parser.parse_args(list(argv))


def test_runner_checkpoints_resume_and_prune(tmp_path):
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 16, "terrain": "plane", "seed": 0,
            "iterations": 4}
    env = StandInEnv(16)
    runner = TumblerRunner(env, train_config(), tmp_path, meta, 4, save_minutes=0.0, keep=2)
    runner.learn(3)
    runner.save_checkpoint()
    assert [i for i, _ in list_checkpoints(tmp_path)] == [2, 3]     # saved every iteration, newest 2 kept
    training = ckpt.load_training_checkpoint(tmp_path / "model_3.pt")   # weights_only, optimizer included
    assert training["iter"] == 3 and training["infos"]["mode"] == "hind"
    assert ckpt.load_policy(tmp_path / "model_3.pt").mode == "hind"

    resumed = TumblerRunner(StandInEnv(16), train_config(), tmp_path, meta, 4, save_minutes=0.0, keep=2)
    resumed.load(str(tmp_path / "model_2.pt"))      # an older one: iteration 3 is trained again
    assert resumed.current_learning_iteration == 2
    assert resumed.alg.learning_rate == pytest.approx(training_lr(tmp_path / "model_2.pt"))
    resumed.learn(2)
    resumed.save_checkpoint()
    history = [json.loads(line)["iteration"] for line in (tmp_path / "history.jsonl").read_text().splitlines()]
    assert history == [1, 2, 3, 4]
    assert json.loads((tmp_path / "progress.json").read_text())["iteration"] == 4
    assert list_checkpoints(tmp_path)[-1][0] == 4


def test_init_from_another_run(tmp_path):
    meta = {"mode": "quad", "ablation": "none", "beta": 0.5, "num_envs": 8, "terrain": "plane", "seed": 0,
            "iterations": 1}
    torch.manual_seed(1)
    source = TumblerRunner(StandInEnv(8), train_config(), tmp_path / "quad", meta, 1)
    source.logger.iterations_done = 1
    training_file = source.save_checkpoint()
    policy_file = source.save_deploy_policy(tmp_path / "quad.pt")
    for path, loaded in ((policy_file, "actor"), (training_file, "actor and critic")):
        torch.manual_seed(2)
        target = TumblerRunner(StandInEnv(8), train_config(), tmp_path / "hind", {**meta, "mode": "hind"}, 1)
        assert target.init_from(path) == loaded
        assert all(torch.equal(a, b) for a, b in zip(source.alg.actor.parameters(), target.alg.actor.parameters()))
        assert target.current_learning_iteration == 0
    torch.manual_seed(3)      # a policy file has no critic: it can come from a training checkpoint
    both = TumblerRunner(StandInEnv(8), train_config(), tmp_path / "both", meta, 1)
    assert not all(torch.equal(a, b) for a, b in zip(source.alg.critic.parameters(), both.alg.critic.parameters()))
    assert both.init_from(policy_file, critic_from=training_file) == "actor and critic"
    assert all(torch.equal(a, b) for a, b in zip(source.alg.critic.parameters(), both.alg.critic.parameters()))
    with pytest.raises(ckpt.CheckpointError, match="no critic"):
        both.init_from(policy_file, critic_from=policy_file)
    shipped = ckpt.read_checkpoint_file(policy_file)     # `tumbler ship` keeps the network without its std
    ckpt.save_policy(tmp_path / "shipped.pt", {k: v for k, v in shipped["actor_state"].items()
                                               if k != "distribution.std_param"}, shipped["meta"])
    assert both.init_from(tmp_path / "shipped.pt") == "actor (without its action std)"
    assert all(torch.equal(a, b) for a, b in zip(source.alg.actor.mlp.parameters(), both.alg.actor.mlp.parameters()))
    vanilla = TumblerRunner(StandInEnv(8), train_config(ablation="vanilla"), tmp_path / "v", meta, 1)
    with pytest.raises(ckpt.CheckpointError, match="does not fit"):
        vanilla.init_from(policy_file)


def test_a_friction_estimate_starts_from_a_paper_estimator_unchanged(tmp_path):
    """A run whose estimator also learns the floor friction starts from a 6-output policy with the
    new output and actor input at zero weight: the same actions, a friction guess of 0, and then
    the regression loss counts the friction term, and training moves both off zero."""
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 16, "terrain": "plane", "seed": 0,
            "iterations": 1}
    torch.manual_seed(1)
    source = TumblerRunner(StandInEnv(16), train_config(), tmp_path / "paper", meta, 1)
    policy_file = source.save_deploy_policy(tmp_path / "paper.pt")
    env = StandInEnv(16, estimate_dim=7)
    target = TumblerRunner(env, train_config(), tmp_path / "friction", meta, 3, save_minutes=0.0)
    assert "zero weight" in target.init_from(policy_file)
    obs = env.get_observations()
    paper, friction = ckpt.load_policy(policy_file), target.alg.get_policy()
    with torch.no_grad():
        mean = friction(obs)
    action, estimate = paper(obs["policy"].numpy(), obs["history"].numpy())
    np.testing.assert_allclose(mean.numpy(), action, atol=1e-5)
    np.testing.assert_allclose(friction.last_estimate[:, :6].numpy(), estimate, atol=1e-5)
    assert torch.all(friction.last_estimate[:, 6] == 0)
    losses = friction.estimator_losses(obs)
    err = (friction.last_estimate - obs["estimator_target"]).square()
    assert torch.allclose(losses["estimator_friction"], err[:, 6].mean())
    assert torch.allclose(losses["estimator"], err[:, :3].mean() + err[:, 3:6].mean() + err[:, 6].mean())
    target.learn(3)
    target.save_checkpoint()
    assert friction.estimator[-1].weight[6].abs().sum() > 0 and friction.mlp[0].weight[:, -1].abs().sum() > 0
    logged = json.loads((tmp_path / "friction" / "history.jsonl").read_text().splitlines()[-1])
    assert "estimator_friction" in logged["losses"]
    shipped = ckpt.load_policy(tmp_path / "friction" / "model_3.pt")     # and it deploys with 7 outputs
    assert shipped(obs["policy"].numpy(), obs["history"].numpy())[1].shape == (16, 7)
    # a critic with fewer privileged inputs widens the same way: the same values
    older = TumblerRunner(StandInEnv(16, critic_dim=CRITIC_DIM - 2), train_config(), tmp_path / "older", meta, 1)
    older.logger.iterations_done = 1
    widened = TumblerRunner(StandInEnv(16, estimate_dim=7), train_config(), tmp_path / "widened", meta, 1)
    assert widened.init_from(older.save_checkpoint()).endswith("and critic (new privileged inputs start at zero weight)")
    with torch.no_grad():
        fewer = TensorDict({"critic": obs["critic"][:, :-2]}, batch_size=[16])
        assert torch.allclose(widened.alg.critic(obs), older.alg.critic(fewer))


def test_a_soup_stage_averages_its_checkpoints_once(tmp_path, capsys):
    """A 0-iteration stage with `average` writes the mean of init's and its members' weights as its
    result; run again it is done, and resumed it keeps that result rather than averaging it anew."""
    sim_env = pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.cli import main
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 8, "terrain": "plane", "seed": 0,
            "iterations": 1}
    members = []
    for seed in (1, 2, 3):
        torch.manual_seed(seed)
        runner = TumblerRunner(StandInEnv(8, critic_dim=sim_env.CRITIC_DIM), train_config(), tmp_path / f"m{seed}",
                               meta, 1)
        runner.logger.iterations_done = 1
        members.append((runner.save_checkpoint(), runner))
    common = ["train", "--recipe", "hind-robust", "--stage", "soup", "--run-dir", str(tmp_path / "run"),
              "--threads", "1", "--set", "num_envs=16", "--set", f"soup.init={members[0][0]}",
              "--set", f"soup.average=['{members[1][0]}', '{members[2][0]}']"]
    for run in range(3):
        if run == 2:   # without its policy.pt the stage is not done: it resumes from model_0
            (tmp_path / "run" / "soup" / "policy.pt").unlink()
        assert main(common) == 0
        soup = ckpt.read_checkpoint_file(tmp_path / "run" / "soup" / "policy.pt")["actor_state"]
        for key, value in soup.items():
            mean = sum(r.alg.get_policy().state_dict()[key] for _, r in members) / 3
            assert torch.allclose(value, mean, atol=1e-6), key
        critic = ckpt.load_training_checkpoint(tmp_path / "run" / "soup" / "model_0.pt")["critic_state_dict"]
        for key, value in critic.items():
            assert torch.allclose(value, sum(r.alg.critic.state_dict()[key] for _, r in members) / 3, atol=1e-6)
    out = capsys.readouterr().out
    assert "averaged with 2 checkpoints" in out and "stage soup is done" in out and "resumed from model_0.pt" in out
    stored = json.loads((tmp_path / "run" / "soup" / "run.json").read_text())
    assert stored["average"] == [str(members[1][0]), str(members[2][0])]
    vanilla = TumblerRunner(StandInEnv(8, critic_dim=sim_env.CRITIC_DIM), train_config(ablation="vanilla"),
                            tmp_path / "v", meta, 1)
    vanilla.logger.iterations_done = 1
    bad = ["train", "--recipe", "hind-robust", "--stage", "soup", "--run-dir", str(tmp_path / "bad"), "--threads", "1",
           "--set", "num_envs=16", "--set", f"soup.init={members[0][0]}",
           "--set", f"soup.average=['{vanilla.save_checkpoint()}']"]
    assert main(bad) == 1
    assert "does not fit this run's, so it cannot be averaged" in capsys.readouterr().err


def test_a_soup_share_weights_the_members_and_an_older_critic_leaves_inits(tmp_path, capsys):
    """average_share gives the members that share of the actor's mean; a member whose critic has
    another input width (an older privileged input) still gives its actor, and init's critic stays."""
    sim_env = pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.cli import main
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 8, "terrain": "plane", "seed": 0,
            "iterations": 1}
    made = []
    for seed, critic_dim in ((1, sim_env.CRITIC_DIM), (2, sim_env.CRITIC_DIM - 5)):
        torch.manual_seed(seed)
        runner = TumblerRunner(StandInEnv(8, critic_dim=critic_dim), train_config(), tmp_path / f"m{seed}", meta, 1)
        runner.logger.iterations_done = 1
        made.append((runner.save_checkpoint(), runner))
    (init, first), (older, second) = made
    argv = ["train", "--recipe", "hind-robust", "--stage", "soup", "--run-dir", str(tmp_path / "run"), "--threads", "1",
            "--set", "num_envs=16", "--set", f"soup.init={init}", "--set", f"soup.average=['{older}']",
            "--set", "soup.average_share=0.25"]
    assert main(argv) == 0
    assert "actor averaged with 1 checkpoint 0.25 of it theirs (the critic kept" in capsys.readouterr().out
    trained = ckpt.load_training_checkpoint(tmp_path / "run" / "soup" / "model_0.pt")
    for key, value in trained["actor_state_dict"].items():
        mix = 0.75 * first.alg.get_policy().state_dict()[key] + 0.25 * second.alg.get_policy().state_dict()[key]
        assert torch.allclose(value, mix, atol=1e-6), key
    for key, value in trained["critic_state_dict"].items():
        assert torch.equal(value, first.alg.critic.state_dict()[key]), key
    assert json.loads((tmp_path / "run" / "soup" / "run.json").read_text())["average_share"] == 0.25


def training_lr(path):
    return ckpt.load_training_checkpoint(path)["optimizer_state_dict"]["param_groups"][0]["lr"]


@pytest.mark.parametrize("schedule", ["adaptive", "fixed"])
def test_a_fixed_schedule_keeps_the_learning_rate(tmp_path, schedule):
    """The adaptive-KL schedule moves a fresh network's small step at once; a fixed one never does."""
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 16, "terrain": "plane", "seed": 0,
            "iterations": 3}
    runner = TumblerRunner(StandInEnv(16), train_config(learning_rate=1e-5, schedule=schedule), tmp_path, meta, 3,
                           save_minutes=0.0, keep=1)
    runner.learn(3)
    runner.save_checkpoint()
    rates = [json.loads(line)["learning_rate"] for line in (tmp_path / "history.jsonl").read_text().splitlines()]
    if schedule == "fixed":
        assert rates == [1e-5] * 3 and training_lr(tmp_path / "model_3.pt") == 1e-5
    else:
        assert rates[-1] != 1e-5, rates


def test_train_cli_rejects_bad_values(tmp_path, capsys):
    for argv in (["--num-envs", "0"], ["--iterations", "-3"], ["--beta", "1.5"], ["--threads", "0"],
                 ["--save-minutes", "0"], ["--keep", "0"]):
        assert run_train(parse(*argv, "--run-dir", str(tmp_path / "r"))) == 2
        assert "error" in capsys.readouterr().err
    assert run_train(parse("--resume", "--run-dir", str(tmp_path / "nothing"))) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert run_train(parse("--device", "tpu-9", "--run-dir", str(tmp_path / "r"))) == 2
    assert "not a torch device" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert run_train(parse("--device", "cuda", "--run-dir", str(tmp_path / "r"))) == 2
        assert "sees no CUDA GPU" in capsys.readouterr().err
    bad_mode = parse("--run-dir", str(tmp_path / "r"))
    bad_mode.mode = "moonwalk"
    assert run_train(bad_mode) == 2
    assert "unknown mode 'moonwalk'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse("--mode", "moonwalk")
    with pytest.raises(UsageError, match="--init"):
        resolve_settings(parse("--init", str(tmp_path / "none.pt"), "--run-dir", str(tmp_path / "r")))


def test_the_old_experiment_flags_point_to_their_recipe_fields(capsys):
    """They became recipe fields (tumbler train --recipe NAME --set ...); a plain run refuses them
    with the field's name rather than 'unrecognized arguments'."""
    for flag, value, field in (("--mirror", "0.1", "ppo.mirror"), ("--reset-shares", "0.5", "env.reset_shares"),
                               ("--learning-rate", "1e-4", "ppo.learning_rate")):
        with pytest.raises(SystemExit) as exit_:
            parse(flag, value)
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert f"{flag} is a recipe field now" in err and f"[STAGE.]{field}=VALUE" in err


def test_entropy_bonus_per_mode_and_action_std_override(tmp_path):
    """Two legs default to the smaller entropy bonus (config.ENTROPY_COEF); set_action_std writes
    the Gaussian's std that the next rollout samples with."""
    for mode, expected in (("quad", 0.01), ("hind", 0.003), ("front", 0.003)):
        assert resolve_settings(parse("--mode", mode, "--run-dir", str(tmp_path / mode)))["entropy_coef"] == expected
    meta = {"mode": "hind", "ablation": "none", "beta": 0.5, "num_envs": 8, "terrain": "plane", "seed": 0,
            "iterations": 1}
    runner = TumblerRunner(StandInEnv(8), train_config(entropy_coef=0.003), tmp_path / "run", meta, 1)
    assert runner.alg.entropy_coef == 0.003
    runner.set_action_std(0.4)
    torch.testing.assert_close(runner.alg.get_policy().distribution.std_param.detach(), torch.full((12,), 0.4))


def test_std_schedule_caps_the_action_std_on_a_falling_line():
    """The ceiling falls linearly from start to final over the stage and holds there; an update
    never leaves the std above it, where the same updates without a schedule barely move it."""
    env = StandInEnv(64)
    free, capped = make_alg(env), make_alg(env)
    capped.std_schedule = (0.8, 0.4, 4)
    ceilings = []
    for _ in range(6):
        ceilings.append(capped.std_ceiling())
        for alg in (free, capped):
            fill_rollout(alg, env)
            alg.update()
        assert float(capped.get_policy().distribution.std_param.detach().max()) <= ceilings[-1] + 1e-7
    assert ceilings == pytest.approx([0.8, 0.7, 0.6, 0.5, 0.4, 0.4])
    assert float(free.get_policy().distribution.std_param.detach().min()) > 0.9   # init_std 1.0


def test_short_training_on_the_real_env(tmp_path, capsys):
    pytest.importorskip("tumbler_app.sim.env")
    run_dir = tmp_path / "hind"
    common = ["--num-envs", "64", "--threads", "1", "--run-dir", str(run_dir)]
    assert run_train(parse(*common, "--iterations", "2")) == 0
    out = capsys.readouterr().out
    assert "it     2/2" in out and "est loss" in out
    assert list_checkpoints(run_dir)[-1][0] == 2
    # --resume with a raised target continues the iteration count, optimizer included.
    assert run_train(parse(*common, "--iterations", "3", "--resume")) == 0
    assert "resumed from model_2.pt" in capsys.readouterr().out
    history = [json.loads(line) for line in (run_dir / "history.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in history] == [1, 2, 3]
    assert all(math.isfinite(v) for r in history for v in r["losses"].values())
    assert history[-1]["samples"] == 3 * 24 * 64
    assert list_checkpoints(run_dir)[-1][0] == 3
    policy = ckpt.load_policy(run_dir / "policy.pt")
    assert policy.mode == "hind" and json.loads((run_dir / "policy.json").read_text())["iterations"] == 3
    assert (run_dir / "learning_curves.png").stat().st_size > 10_000
    assert any(p.name.startswith("events.out.tfevents") for p in run_dir.iterdir())
    # a fresh run into a dir with checkpoints is refused rather than overwriting them
    assert run_train(parse(*common, "--iterations", "3")) == 2


def test_start_settings_reach_the_env_and_stay_on_resume(tmp_path, capsys):
    """A recipe stage's start and PPO fields (here the quad comedown stage, started fresh) land in
    run.json, the env and the PPO config, and a resumed stage keeps them."""
    pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.cli import main
    common = ["train", "--recipe", "quad", "--stage", "comedown", "--run-dir", str(tmp_path), "--threads", "1",
              "--set", "num_envs=16", "--set", "comedown.init=fresh", "--set", "env.reset_shares=[0.5, 0.4, 0.1]",
              "--set", "env.biped_tilt=[0.3, 1.0]", "--set", "env.fallen_tilt=[0.5, 1.0]", "--set", "env.episode_s=6",
              "--set", "ppo.learning_rate=2e-4", "--set", "env.righting=2", "--set", "ppo.mirror=0.1",
              "--set", "ppo.schedule=fixed", "--set", "env.tracking_sigma=0.3",
              "--set", "env.terrain=mixed", "--set", "env.uneven_tracking=0.5"]
    assert main([*common, "--set", "iterations=1"]) == 0
    run_dir = tmp_path / "comedown"
    stored = json.loads((run_dir / "run.json").read_text())
    assert stored["mirror"] == 0.1 and stored["train_cfg"]["algorithm"]["mirror_coef"] == 0.1
    history = json.loads((run_dir / "history.jsonl").read_text().splitlines()[-1])
    assert math.isfinite(history["losses"]["mirror"])
    assert stored["righting"] == 2.0 and stored["env_cfg"]["righting"] == 2.0
    assert stored["learning_rate"] == 2e-4 and stored["train_cfg"]["algorithm"]["learning_rate"] == 2e-4
    assert stored["schedule"] == "fixed" and stored["train_cfg"]["algorithm"]["schedule"] == "fixed"
    assert stored["tracking_sigma"] == 0.3 and stored["env_cfg"]["tracking_sigma"] == 0.3
    assert stored["uneven_tracking"] == 0.5 and stored["env_cfg"]["uneven_tracking"] == 0.5
    assert stored["reset_shares"] == [0.5, 0.4, 0.1] and stored["biped_tilt"] == [0.3, 1.0]
    assert stored["env_cfg"]["reset_shares"] == [0.5, 0.4, 0.1] and stored["env_cfg"]["biped_tilt"] == [0.3, 1.0]
    assert stored["fallen_tilt"] == [0.5, 1.0] and stored["env_cfg"]["fallen_tilt"] == [0.5, 1.0]
    assert stored["episode_s"] == 6.0 and stored["env_cfg"]["episode_s"] == 6.0
    # the plain CLI resumes the stage's run dir with the settings it stored
    resumed = resolve_settings(parse("--run-dir", str(run_dir), "--iterations", "2", "--resume"))
    assert resumed["episode_s"] == 6.0 and resumed["mode"] == "quad"
    assert resumed["reset_shares"] == [0.5, 0.4, 0.1] and resumed["biped_tilt"] == [0.3, 1.0]
    assert resumed["learning_rate"] == 2e-4 and resumed["mirror"] == 0.1 and resumed["schedule"] == "fixed"
    assert resumed["tracking_sigma"] == 0.3 and resumed["uneven_tracking"] == 0.5
    assert main([*common, "--set", "iterations=2"]) == 0
    assert "resumed from model_1.pt" in capsys.readouterr().out
    assert json.loads((run_dir / "run.json").read_text())["episode_s"] == 6.0


def test_a_resumed_stage_continues_its_std_schedule(tmp_path, capsys):
    """The ceiling is a function of the stage's iteration, so a resumed stage picks it up where
    the checkpoint left it rather than starting the line again."""
    pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.cli import main
    common = ["train", "--recipe", "quad", "--stage", "comedown", "--run-dir", str(tmp_path), "--threads", "1",
              "--set", "num_envs=16", "--set", "comedown.init=fresh", "--set", "ppo.action_std=0.6",
              "--set", "ppo.action_std_final=0.3"]
    assert main([*common, "--set", "iterations=1"]) == 0
    assert "action std at most 0.6 -> 0.3 over 1 iterations" in capsys.readouterr().out
    assert main([*common, "--set", "iterations=3"]) == 0
    assert "resumed from model_1.pt" in capsys.readouterr().out
    history = [json.loads(line) for line in (tmp_path / "comedown" / "history.jsonl").read_text().splitlines()]
    # logged after each update: the ceilings at iterations 0, 1, 2 of a 3-iteration line
    stds = [r["action_std"] for r in history]
    assert 0.55 < stds[0] <= 0.6 + 1e-6
    assert stds[1] <= 0.5 + 1e-6 and stds[2] <= 0.4 + 1e-6   # 0.6 again, had the line restarted


def test_ablations_command_trains_and_ships_each_variant(tmp_path):
    """One real (tiny) PPO iteration per variant, shipped with a card that records the budget;
    a second call keeps what is already shipped."""
    from tumbler_app.cli import main
    argv = ["ablations", "--iterations", "1", "--num-envs", "8", "--seeds", "1", "--variants", "vanilla", "no-r5",
            "--runs", str(tmp_path / "runs"), "--dest", str(tmp_path / "ablation"), "--precision", "fp32"]
    assert main(argv) == 0
    for variant, ablation, has_estimator in (("vanilla", "vanilla", False), ("no-r5", "no-r5", True)):
        policy = ckpt.load_policy(tmp_path / "ablation" / f"{variant}_s1.pt")
        assert (policy.ablation, policy.has_estimator) == (ablation, has_estimator)
        card = json.loads((tmp_path / "ablation" / f"{variant}_s1.json").read_text())
        assert card["iterations"] == 1 and f"--ablation {ablation} --seed 1 --iterations 1" in card["command"]
    before = (tmp_path / "ablation" / "vanilla_s1.pt").stat().st_mtime_ns
    assert main(argv) == 0
    assert (tmp_path / "ablation" / "vanilla_s1.pt").stat().st_mtime_ns == before


def test_handover_bank_is_recorded_from_walking_policies_and_kept_on_resume(tmp_path, monkeypatch, capsys):
    """A stage's handover_from records the shipped front policy walking (real rollouts) into the
    run dir: front stances only, nose down; a resumed stage reuses the file; bad sources are refused."""
    pytest.importorskip("tumbler_app.sim.env")
    from tumbler_app.cli import main
    from tumbler_app.learn import train
    monkeypatch.setattr(train, "HANDOVER_AGENTS", 8)
    front = os.path.join(os.path.dirname(__file__), "..", "checkpoints", "front.pt")
    common = ["train", "--recipe", "quad", "--stage", "handover", "--run-dir", str(tmp_path), "--threads", "1",
              "--set", "num_envs=16", "--set", "handover.init=fresh"]
    bank = ["--set", f"env.handover_from=['{front}']", "--set", "env.bank_share=0.8"]
    assert main([*common, *bank, "--set", "iterations=1"]) == 0
    run_dir = tmp_path / "handover"
    bank_file = run_dir / train.HANDOVER_BANK
    with np.load(bank_file, allow_pickle=False) as recorded:
        states, modes, history = recorded["states"], recorded["modes"], recorded["history"]
    assert len(states) > 100 and set(modes) == {"front"}
    frames = history.reshape(len(states), 3, 45)       # the three frames before each state's own
    assert (frames[:, :, 3] > 0.4).all()               # their gravity: already nose down on the front legs
    assert (np.abs(frames[:, :, 33:45]).max(axis=2) > 0).all()   # with the front policy's actions in them
    env_quat = states[:, 4:8]                          # FULLPHYSICS: time, then the base qpos
    from tumbler_app.sim.observations import quat_to_rot
    nose = quat_to_rot(env_quat)[:, 2, 0]              # world-z of the body x axis
    assert (nose < -0.5).all()                         # every recorded state stands on the front legs
    stored = json.loads((run_dir / "run.json").read_text())
    assert stored["handover_from"] == [os.path.abspath(front)] or stored["handover_from"] == [front]
    assert stored["env_cfg"]["start_bank"] == str(bank_file)
    assert stored["bank_share"] == 0.8 and stored["env_cfg"]["start_bank_share"] == 0.8
    before = bank_file.stat().st_mtime_ns
    assert main([*common, *bank, "--set", "iterations=2"]) == 0
    assert bank_file.stat().st_mtime_ns == before
    capsys.readouterr()
    for argv, message in (
            (["--recipe", "quad", "--set", "handover.env.handover_from=None"], "bank_share needs handover_from"),
            (["--recipe", "quad", "--set", "handover.env.bank_share=1.5"], "bank_share must lie in [0, 1]"),
            (["--recipe", "quad", "--set", f"handover.env.handover_from=['{tmp_path / 'x.pt'}']"], "no such file")):
        assert main(["train", *argv, "--dry-run"]) == 2
        assert message in capsys.readouterr().err
    quad = os.path.join(os.path.dirname(__file__), "..", "checkpoints", "quad.pt")
    assert main([*common, "--set", f"env.handover_from=['{quad}']", "--set", "iterations=1",
                 "--run-dir", str(tmp_path / "q2")]) == 2
    assert "the quad run's handover bank records the hind and front policies" in capsys.readouterr().err
    assert main(["train", "--recipe", "hind", "--stage", "getup", "--run-dir", str(tmp_path / "h"), "--threads", "1",
                 "--set", "num_envs=16", "--set", "getup.init=fresh", "--set", "iterations=1",
                 "--set", f"env.handover_from=['{front}']"]) == 2
    assert "the hind run's handover bank records the quad policy" in capsys.readouterr().err


def test_a_handover_bank_gives_each_mode_the_same_share_however_many_files_it_has():
    from tumbler_app.learn.handover import balance_by_mode
    rng = np.random.default_rng(0)
    kept = balance_by_mode([60, 100, 80], ["front", "hind", "hind"], rng)
    assert [len(k) for k in kept] == [60, 30, 30]          # front 60 = hind 30 + 30
    assert np.array_equal(kept[0], np.arange(60))          # the smallest mode keeps all it has
    assert len(np.unique(kept[1])) == 30 and kept[2].max() < 80   # distinct, within its own file
    one_each = balance_by_mode([60, 100], ["front", "hind"], rng)
    assert [len(k) for k in one_each] == [60, 60]
