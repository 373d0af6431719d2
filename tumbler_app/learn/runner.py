"""rsl-rl's OnPolicyRunner with this project's run-dir conventions:

  - checkpoints model_<iterations done>.pt on wall time (every few minutes) and at the end, the
    newest few kept; their "infos" carry the run metadata (mode, ablation, ...);
  - resume and --init read files with weights_only=True only (rsl-rl's own load unpickles freely);
  - progress through `TrainingLog` (one line per iteration, JSON files, tensorboard).

"iter" in these checkpoints counts completed iterations, so resuming continues exactly where the
file left off.
"""
from __future__ import annotations

import contextlib
import io
import re
import time
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

import tumbler_app
from tumbler_app.learn import distributed
from tumbler_app.learn.checkpoint import (CheckpointError, FORMAT, atomic_torch_save, load_training_checkpoint,
                                          plain_data, read_checkpoint_file, save_policy)
from tumbler_app.learn.progress import TrainingLog, read_history, truncate_history

_CHECKPOINT_NAME = re.compile(r"^model_(\d+)\.pt$")
STD_KEY = "distribution.std_param"


def list_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(iterations done, path) of the training checkpoints in run_dir, oldest first."""
    found = []
    for path in Path(run_dir).glob("model_*.pt"):
        match = _CHECKPOINT_NAME.match(path.name)
        if match:
            found.append((int(match.group(1)), path))
    return sorted(found)


def newest_checkpoint(run_dir: Path) -> Path | None:
    found = list_checkpoints(run_dir)
    return found[-1][1] if found else None


class TumblerRunner(OnPolicyRunner):
    def __init__(self, env, train_cfg: dict, run_dir: Path, run_meta: dict, target_iterations: int,
                 save_minutes: float = 3.0, keep: int = 3, device: str = "cpu") -> None:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        # rsl-rl prints full model reprs and its obs-set table here; `describe()` says it in a line.
        with contextlib.redirect_stdout(io.StringIO()):
            super().__init__(env, train_cfg, log_dir=str(run_dir), device=device)
        self.run_dir = Path(run_dir)
        self.run_meta = run_meta
        self.target_iterations = target_iterations
        self.save_seconds = save_minutes * 60.0
        self.keep = keep
        self.logger = TrainingLog(str(run_dir), self.cfg, self.env.cfg, self.env.num_envs, self.is_distributed,
                                  self.gpu_world_size, self.gpu_global_rank, self.device, run_dir=self.run_dir,
                                  run_meta=run_meta, target_iterations=target_iterations,
                                  curriculum=getattr(self.env, "curriculum", None))
        self.logger.git_status_repos = [tumbler_app.__file__]   # record this project's diff, not rsl-rl's
        self._last_save_time = time.monotonic()
        self._saved_iterations: int | None = None

    def _configure_multi_gpu(self) -> None:
        """rsl-rl's own insists on NCCL and cuda:LOCAL_RANK; distributed.py also runs gloo on the CPU
        and swaps in the PPO that all-reduces (WORLD_SIZE > 1: torchrun or --nproc)."""
        distributed.configure_runner(self)

    def describe(self) -> str:
        """Layer widths of the networks, e.g. 'estimator 180-256-128-6, actor 51-512-256-128-12, ...'."""
        def widths(mlp):
            linears = [m for m in mlp.modules() if isinstance(m, torch.nn.Linear)]
            return "-".join(str(n) for n in [linears[0].in_features] + [m.out_features for m in linears])
        actor = self.alg.get_policy()
        parts = [f"estimator {widths(actor.estimator)}"] if getattr(actor, "use_estimator", False) else []
        parts += [f"actor {widths(actor.mlp)}", f"critic {widths(self.alg.critic.mlp)}"]
        return ", ".join(parts)

    # -- checkpoints ------------------------------------------------------------------------
    def save(self, path: str, infos: dict | None = None) -> None:
        """OnPolicyRunner offers a checkpoint every iteration; write one every save_minutes."""
        if time.monotonic() - self._last_save_time >= self.save_seconds:
            self.save_checkpoint()

    def save_checkpoint(self, untrained: bool = False) -> Path | None:
        """model_<iterations done>.pt now (unless already written for this iteration); prune old ones.
        Before any iteration only when `untrained` (an averaged start is a result of its own)."""
        done = self.logger.iterations_done
        if done == self._saved_iterations or (done == 0 and not untrained):
            return None
        if self.gpu_global_rank != 0:   # rank 0 writes
            return None
        data = self.alg.save()
        data["iter"] = done
        curriculum = getattr(self.env, "curriculum", None)
        if curriculum is not None:   # levels travel with the weights, so a resume starts where it stopped
            data["curriculum"] = {k: torch.from_numpy(v) for k, v in curriculum.state().items()}
        data["infos"] = plain_data({**self.run_meta, "iterations": done, "samples": self.logger.samples_done,
                                    "wall_s": self.logger.wall_done_s})
        path = self.run_dir / f"model_{done}.pt"
        atomic_torch_save(data, path)
        self._saved_iterations = done
        self._last_save_time = time.monotonic()
        for _, old in list_checkpoints(self.run_dir)[:-self.keep]:
            old.unlink(missing_ok=True)
        return path

    def load(self, path: str, load_cfg=None, strict: bool = True, map_location=None) -> dict:
        """Resume: weights, optimizer (incl. adaptive learning rate) and iteration count."""
        data = load_training_checkpoint(path)
        try:
            self.alg.load(data, load_cfg, strict)
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{path}: does not fit this run's networks: {str(exc).splitlines()[0]}") from None
        done = int(data["iter"])
        curriculum = getattr(self.env, "curriculum", None)
        if curriculum is not None and "curriculum" in data:
            try:
                curriculum.load({k: v.numpy() for k, v in data["curriculum"].items()})
            except ValueError as exc:
                raise CheckpointError(f"{path}: {exc}") from None
        self.current_learning_iteration = done
        if self.gpu_global_rank == 0:
            kept = truncate_history(self.run_dir, done)
        else:   # only rank 0 writes; the others read the same records
            kept = [r for r in read_history(self.run_dir) if r["iteration"] <= done]
        self.logger.iterations_done = done
        self.logger.samples_done = kept[-1]["samples"] if kept else 0
        self.logger.wall_done_s = kept[-1]["wall_s"] if kept else 0.0
        self._saved_iterations = done
        return data.get("infos") or {}

    def init_from(self, path: str | Path, critic_from: str | Path | None = None) -> str:
        """Start from another run's weights (e.g. quad -> hind): actor, and critic when it fits;
        neither optimizer nor iteration count.  `critic_from`, a training checkpoint, gives the
        critic instead (a policy file has none).  Returns what was loaded, for the log."""
        data = read_checkpoint_file(path)
        if data.get("format") == FORMAT:
            actor_state, critic_state = data.get("actor_state"), None
        elif "actor_state_dict" in data:
            actor_state, critic_state = data["actor_state_dict"], data.get("critic_state_dict")
        else:
            raise CheckpointError(f"{path}: neither a policy file nor a training checkpoint")
        if critic_from is not None:
            critic_state = read_checkpoint_file(critic_from).get("critic_state_dict")
            if critic_state is None:
                raise CheckpointError(f"{critic_from}: not a training checkpoint, so it has no critic")
        policy = self.alg.get_policy()
        # a shipped file keeps the actor's network only (learn/ship.py): the run's own action std stays
        without_std = data.get("format") == FORMAT and STD_KEY not in actor_state and STD_KEY in policy.state_dict()
        actor_state = {**actor_state, STD_KEY: policy.state_dict()[STD_KEY]} if without_std else actor_state
        widened_actor = False
        try:
            policy.load_state_dict(actor_state, strict=True)
        except RuntimeError as exc:
            # a narrower network (an estimator without the friction output): grown at zero weight
            padded = _zero_padded(actor_state, policy.state_dict())
            if padded is None:
                first = str(exc).splitlines()[0]
                raise CheckpointError(f"{path}: actor does not fit this run's actor: {first}") from None
            policy.load_state_dict(padded, strict=True)
            widened_actor = True
        loaded = "actor" + (" (without its action std)" if without_std else "")
        loaded += " (widened: new outputs and inputs start at zero weight)" if widened_actor else ""
        if critic_state is None:
            return loaded
        try:
            self.alg.critic.load_state_dict(critic_state, strict=True)
        except RuntimeError:
            padded = _zero_padded(critic_state, self.alg.critic.state_dict())
            if padded is None:
                return f"{loaded} (critic shapes differ; fresh critic)"
            self.alg.critic.load_state_dict(padded, strict=True)
            return f"{loaded} and critic (new privileged inputs start at zero weight)"
        return f"{loaded} and critic"

    def average_with(self, paths, share: float | None = None) -> str:
        """A weight soup (Wortsman et al. 2022, "Model soups"): actor and critic become the mean of
        their weights and those of each training checkpoint in paths, in equal shares, or with the
        members holding `share` of it together.  Fine-tunes of one start lie in one basin, where the
        mean of their weights is a policy between theirs.  A member whose critic does not fit (an
        older privileged input) leaves init's critic as it is; its actor must fit."""
        n = len(paths)
        own, each = (1.0 / (n + 1), 1.0 / (n + 1)) if share is None else (1.0 - share, share / n)
        models = {"actor_state_dict": self.alg.get_policy(), "critic_state_dict": self.alg.critic}
        sums = {key: {k: own * v.detach().clone() for k, v in m.state_dict().items()} for key, m in models.items()}
        critic_from = []
        for path in paths:
            data = read_checkpoint_file(path)
            for key, total in sums.items():
                state = data.get(key)
                part = key.split("_")[0]
                if state is None:
                    raise CheckpointError(f"{path}: not a training checkpoint (averaging needs its {part})")
                if set(state) != set(total) or any(state[k].shape != v.shape for k, v in total.items()):
                    if part == "critic":
                        critic_from.append(path)
                        continue
                    raise CheckpointError(f"{path}: its {part} does not fit this run's, so it cannot be averaged")
                for k in total:
                    total[k] += each * state[k]
        averaged = ["actor_state_dict"] + ([] if critic_from else ["critic_state_dict"])
        for key in averaged:
            models[key].load_state_dict(sums[key], strict=True)
        shares = "in equal shares" if share is None else f"{share:g} of it theirs"
        what = "actor and critic" if not critic_from else "actor"
        done = f"{what} averaged with {n} checkpoint{'s' if n != 1 else ''} {shares}"
        if critic_from:
            done += f" (the critic kept: {', '.join(Path(p).name for p in critic_from)} has one that does not fit)"
        return done

    def set_action_std(self, std: float) -> float:
        """Overwrite the Gaussian's std parameter (scalar parameterisation, config.py)."""
        distribution = self.alg.get_policy().distribution
        with torch.no_grad():
            distribution.std_param.fill_(std)
        return std

    def save_deploy_policy(self, path: Path, extra_meta: dict | None = None) -> Path:
        meta = {**self.run_meta, "iterations": self.logger.iterations_done, "samples": self.logger.samples_done,
                "wall_s": self.logger.wall_done_s, **(extra_meta or {})}
        return save_policy(path, self.alg.get_policy().state_dict(), meta)


def _zero_padded(state: dict, own: dict) -> dict | None:
    """state grown to own's shapes with zeros, or None where a tensor would have to shrink.  New
    inputs (privileged ones, an extra estimate) appended last then carry zero weight and new
    outputs give zero, so the network computes what it did."""
    if set(state) != set(own):
        return None
    padded = {}
    for key, value in state.items():
        target = own[key]
        if value.dim() != target.dim() or any(a > b for a, b in zip(value.shape, target.shape)):
            return None
        grown = torch.zeros_like(target)
        grown[tuple(slice(0, n) for n in value.shape)] = value
        padded[key] = grown
    return padded
