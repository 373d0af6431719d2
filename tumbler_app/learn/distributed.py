"""Training on several processes ("ranks") with torch.distributed: `tumbler train --nproc N`, or the
same command started by torchrun (which sets WORLD_SIZE / RANK / LOCAL_RANK / MASTER_ADDR / MASTER_PORT).

Each rank steps its own envs (--num-envs per rank) with its own seed (seed + rank) and computes
PPO gradients on its own rollout; the gradients are averaged over the ranks before every optimizer
step, so the weights stay identical everywhere.  Only rank 0 writes files (checkpoints,
progress.json / history.jsonl, tensorboard, policy.pt, model card, curves).

rsl-rl-lib 5.5 has this path for GPUs only (OnPolicyRunner._configure_multi_gpu insists on NCCL and
cuda:LOCAL_RANK, and TumblerPPO's rewritten update has no all-reduce).  This module supplies:

  - `setup`, `configure_runner`: the process group, gloo on the CPU, nccl on CUDA (one GPU per rank,
    cuda:LOCAL_RANK), with a timeout (TUMBLER_DIST_TIMEOUT_S, default 300 s), so that a rank that
    dies or hangs makes the others stop with one clear line instead of waiting for ever;
  - `DistributedTumblerPPO`: TumblerPPO plus rsl-rl's gradient all-reduce and its averaged-KL
    learning-rate schedule;
  - `launch`: the --nproc launcher (spawned processes running the same command as ranks 0..N-1).
"""
from __future__ import annotations

import datetime
import hashlib
import json
import math
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist
import torch.nn as nn

from tumbler_app.learn.ppo import TumblerPPO

TIMEOUT_ENV = "TUMBLER_DIST_TIMEOUT_S"
DEFAULT_TIMEOUT_S = 300.0
# Test hooks, read once per process; unset in normal training.
WEIGHTS_DIR_ENV = "TUMBLER_TEST_WEIGHTS_DIR"  # each rank appends rank<r>.jsonl: a weight hash per update
RANK_STOP_ENV = "TUMBLER_TEST_RANK_STOP"      # "RANK:UPDATES:kill|exit|hang": that rank dies / hangs
PPO_CLASS = "tumbler_app.learn.ppo:TumblerPPO"
DISTRIBUTED_PPO_CLASS = "tumbler_app.learn.distributed:DistributedTumblerPPO"
GRACE_S = 10.0                               # launcher: after a rank failed, wait timeout + this for the rest


class DistributedError(Exception):
    """A collective failed: another rank stopped or stopped answering."""


@dataclass(frozen=True)
class World:
    rank: int = 0
    local_rank: int = 0
    world_size: int = 1
    local_world_size: int = 1

    @property
    def is_distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def world() -> World:
    """This process's place, from torchrun's environment variables (one process when unset)."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size <= 1:
        return World()
    return World(rank=int(os.environ.get("RANK", "0")), local_rank=int(os.environ.get("LOCAL_RANK", "0")),
                 world_size=size, local_world_size=int(os.environ.get("LOCAL_WORLD_SIZE", str(size))))


def timeout_s() -> float:
    text = os.environ.get(TIMEOUT_ENV)
    if not text:
        return DEFAULT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{TIMEOUT_ENV}={text!r}: give the timeout in seconds, a positive number")
    return value


def launch_error(nproc: int | None, device: str) -> str | None:
    """What is wrong with --nproc N for this device (None: nothing); the CLI exits 2 with it."""
    if nproc is None or nproc < 1:
        return f"--nproc must be a positive integer, got {nproc}"
    try:
        timeout_s()
    except ValueError as exc:
        return str(exc)
    if nproc == 1:
        return None
    try:
        parsed = torch.device(device)
    except RuntimeError:
        return None   # resolve_settings says what is wrong with it
    if parsed.type == "cuda":
        if parsed.index is not None:
            return (f"--device {device} with --nproc {nproc}: give --device cuda; rank r uses cuda:r "
                    f"(one GPU per rank)")
        found = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if nproc > found:
            return f"--nproc {nproc} --device cuda needs {nproc} GPUs (one per rank); {found} visible"
    elif parsed.type != "cpu":
        return f"--nproc runs on cpu (gloo) or cuda (nccl), not on {device}"
    return None


def rank_threads(threads: int, w: World) -> int:
    """--threads is for the whole machine: split it over the ranks on this node (physics always
    runs on the CPU, so also with --device cuda); the first ranks take the remainder."""
    share, extra = divmod(threads, w.local_world_size)
    return max(1, share + (1 if w.local_rank < extra else 0))


def rank_device(device: str, w: World) -> str:
    parsed = torch.device(device)
    if parsed.type != "cuda":
        return device
    found = torch.cuda.device_count()
    if w.local_rank >= found:
        raise ValueError(f"rank {w.rank} (local rank {w.local_rank}) needs cuda:{w.local_rank}; {found} GPUs visible")
    if parsed.index is not None and parsed.index != w.local_rank:
        raise ValueError(f"--device {device}: in a distributed run each rank uses cuda:LOCAL_RANK; give --device cuda")
    return f"cuda:{w.local_rank}"


def init_process_group(device: str) -> None:
    """Join the process group (once per process; a recipe's stages share it)."""
    if dist.is_initialized():
        return
    w = world()
    cuda = torch.device(device).type == "cuda"
    if cuda:
        torch.cuda.set_device(w.local_rank)
    seconds = timeout_s()
    try:
        dist.init_process_group(backend="nccl" if cuda else "gloo", rank=w.rank, world_size=w.world_size,
                                timeout=datetime.timedelta(seconds=seconds))
    except (RuntimeError, ValueError) as exc:   # torch's DistStoreError etc. are RuntimeErrors
        raise DistributedError(f"rank {w.rank} of {w.world_size}: could not join the other ranks within "
                               f"{seconds:g} s ({_first_line(exc)})") from None


def setup(settings: dict) -> World:
    """For `_train`: this rank's device and threads in `settings`, and the process group.  A no-op
    without WORLD_SIZE > 1."""
    w = world()
    if not w.is_distributed:
        return w
    settings["device"] = rank_device(settings["device"], w)
    settings["threads"] = rank_threads(settings["threads"], w)
    init_process_group(settings["device"])
    return w


def summary(w: World, settings: dict, seed: int) -> str:
    """The header line of a distributed run (rank 0's settings and seed)."""
    backend = "nccl" if torch.device(settings["device"]).type == "cuda" else "gloo"
    threads = settings["threads"]
    return (f"distributed: {w.world_size} ranks x {settings['num_envs']} envs, {backend}, "
            f"{threads} thread{'s' if threads != 1 else ''} on rank 0, seeds {seed}..{seed + w.world_size - 1}, "
            f"timeout {timeout_s():g} s")


def configure_runner(runner) -> None:
    """OnPolicyRunner._configure_multi_gpu for this project: the same attributes and cfg["multi_gpu"],
    gloo or nccl, and the PPO class that all-reduces.  Replaces runner.cfg by a copy when distributed."""
    w = world()
    runner.gpu_world_size = w.world_size
    runner.is_distributed = w.is_distributed
    runner.gpu_local_rank = w.local_rank
    runner.gpu_global_rank = w.rank
    if not w.is_distributed:
        runner.cfg["multi_gpu"] = None
        return
    if torch.device(runner.device).type == "cuda" and runner.device != f"cuda:{w.local_rank}":
        raise ValueError(f"rank {w.rank}: device {runner.device} is not this rank's cuda:{w.local_rank}")
    init_process_group(runner.device)
    algorithm = dict(runner.cfg["algorithm"])
    if algorithm["class_name"] == PPO_CLASS:
        algorithm["class_name"] = DISTRIBUTED_PPO_CLASS
    elif algorithm["class_name"] != DISTRIBUTED_PPO_CLASS:
        raise ValueError(f"distributed training needs {PPO_CLASS}, not {algorithm['class_name']}")
    runner.cfg = {**runner.cfg, "algorithm": algorithm,
                  "multi_gpu": {"global_rank": w.rank, "local_rank": w.local_rank, "world_size": w.world_size}}


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    text = lines[0] if lines else type(exc).__name__
    if text.startswith("[") and "] " in text:   # gloo's "[/path/to/pair.cc:537] Read error ..."
        text = text.split("] ", 1)[1]
    return text[:200]


def lost_message(exc: BaseException) -> str:
    w = world()
    other = f"rank {1 - w.rank} of 2" if w.world_size == 2 else f"another of the {w.world_size} ranks"
    return (f"rank {w.rank} of {w.world_size}: {other} stopped or stopped answering (timeout {timeout_s():g} s); "
            f"giving up: {_first_line(exc)}")


def collective(fn, *args, **kwargs):
    """Run a torch.distributed call; a failure (peer gone, timeout) becomes DistributedError."""
    try:
        return fn(*args, **kwargs)
    except RuntimeError as exc:
        raise DistributedError(lost_message(exc)) from None


def barrier() -> None:
    if dist.is_initialized():
        collective(dist.barrier)


def weights_hash(*states: dict) -> str:
    """sha256 of state dicts (names and values), to compare the ranks' weights."""
    digest = hashlib.sha256()
    for state in states:
        for name, tensor in state.items():
            digest.update(name.encode())
            digest.update(tensor.detach().to("cpu", copy=True).contiguous().numpy().tobytes())
    return digest.hexdigest()


class DistributedTumblerPPO(TumblerPPO):
    """TumblerPPO that averages gradients and the KL over the ranks, as rsl-rl's PPO does on GPUs.

    TumblerPPO.update clips each network's gradient right after backward, but the average has to
    come first (rsl-rl: all-reduce, then clip).  So the update's own clipping is given an infinite
    bound (a multiplication by 1) and the all-reduce and the real clipping run in an optimizer
    step pre-hook, i.e. between backward and step.  The learning rate follows the KL averaged over
    the ranks, decided on rank 0 and broadcast, so every rank steps with the same one."""

    def __init__(self, actor, critic, storage, multi_gpu_cfg: dict | None = None, **kwargs) -> None:
        super().__init__(actor, critic, storage, **kwargs)   # TumblerPPO itself refuses multi_gpu_cfg
        self.is_multi_gpu = multi_gpu_cfg is not None
        self.gpu_global_rank = multi_gpu_cfg["global_rank"] if multi_gpu_cfg else 0
        self.gpu_world_size = multi_gpu_cfg["world_size"] if multi_gpu_cfg else 1
        self.clip_norm = self.max_grad_norm
        self.max_grad_norm = math.inf
        self.optimizer.register_step_pre_hook(self._reduce_then_clip)
        self.updates_done = 0
        self._weights_log = os.environ.get(WEIGHTS_DIR_ENV) or None
        self._stop = _parse_stop(os.environ.get(RANK_STOP_ENV))

    def _reduce_then_clip(self, optimizer, args, kwargs) -> None:
        if self.is_multi_gpu:
            collective(self.reduce_parameters)   # rsl-rl's bucketed all-reduce, divided by world size
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.clip_norm)
        nn.utils.clip_grad_norm_(self.critic.parameters(), self.clip_norm)

    def broadcast_parameters(self) -> None:
        collective(super().broadcast_parameters)

    def _adapt_learning_rate(self, old_params, new_params) -> None:
        if not self.is_multi_gpu:
            return super()._adapt_learning_rate(old_params, new_params)
        if self.desired_kl is None or self.schedule != "adaptive":
            return
        with torch.no_grad():
            kl = self.actor.get_kl_divergence(old_params, tuple(p.detach() for p in new_params)).mean().float()
        collective(dist.all_reduce, kl, op=dist.ReduceOp.SUM)
        if self.gpu_global_rank == 0:   # TumblerPPO's thresholds and bounds
            kl_mean = kl.item() / self.gpu_world_size
            if kl_mean > 2.0 * self.desired_kl:
                self.learning_rate = max(1e-5, self.learning_rate / 1.5)
            elif 0.0 < kl_mean < 0.5 * self.desired_kl:
                self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        rate = torch.tensor(self.learning_rate, dtype=torch.float64, device=self.device)
        collective(dist.broadcast, rate, src=0)
        self.learning_rate = rate.item()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def update(self) -> dict[str, float]:
        losses = super().update()
        self.updates_done += 1
        if self._weights_log:
            with open(Path(self._weights_log) / f"rank{self.gpu_global_rank}.jsonl", "a") as f:
                f.write(json.dumps({"update": self.updates_done, "learning_rate": self.learning_rate,
                                    "weights": weights_hash(self._raw_actor.state_dict(),
                                                            self._raw_critic.state_dict())}) + "\n")
        if self._stop and self._stop[0] == self.gpu_global_rank and self._stop[1] == self.updates_done:
            _stop_here(self._stop[2])
        return losses


def _parse_stop(text: str | None) -> tuple[int, int, str] | None:
    if not text:
        return None
    rank, updates, how = text.split(":")
    if how not in ("kill", "exit", "hang"):
        raise ValueError(f"{RANK_STOP_ENV}={text!r}: the last field is kill, exit or hang")
    return int(rank), int(updates), how


def _stop_here(how: str) -> None:
    """Test hook: die like a crashed rank (SIGKILL, or exit 3 without cleanup) or stop answering."""
    sys.stdout.flush()
    if how == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if how == "exit":
        os._exit(3)
    while True:
        time.sleep(60)


# -- the --nproc launcher ---------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _rank_main(args, env: dict) -> None:
    """One rank: the parent's `tumbler train` arguments, with torchrun's variables set."""
    os.environ.update(env)
    os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
    signal.signal(signal.SIGTERM, _raise_interrupt)   # as in cli.main: a stop saves a checkpoint
    signal.signal(signal.SIGINT, _raise_interrupt)
    from tumbler_app.learn.train import run_train
    try:
        code = run_train(args)
    except KeyboardInterrupt:
        code = 130
    except (ValueError, OSError) as exc:   # cli.main's one-line errors
        print(f"tumbler train: error: {exc}", file=sys.stderr, flush=True)
        code = 2
    sys.stdout.flush()
    sys.exit(code)


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def launch(args, nproc: int) -> int:
    """Run `args` as ranks 0..nproc-1 on this machine and wait for them.  When one fails, the
    others get the process group's timeout (plus a grace) to stop by themselves, then are ended.
    Returns 0, the first failed rank's exit code (128 + signal when killed), or 130 on Ctrl-C."""
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    base = {"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(_free_port()), "WORLD_SIZE": str(nproc),
            "LOCAL_WORLD_SIZE": str(nproc)}
    procs = [ctx.Process(target=_rank_main, name=f"tumbler-rank{rank}",
                         args=(args, {**base, "RANK": str(rank), "LOCAL_RANK": str(rank)}))
             for rank in range(nproc)]
    failed: tuple[int, int] | None = None
    deadline = None
    try:
        for proc in procs:
            proc.start()
        pending = list(procs)
        while pending:
            wait([p.sentinel for p in pending], timeout=1.0)
            # a rank killed by a signal first: the ranks it left behind end in the same moment
            for proc in sorted((p for p in pending if p.exitcode is not None), key=lambda p: p.exitcode >= 0):
                pending.remove(proc)
                if proc.exitcode != 0 and failed is None:
                    failed = (procs.index(proc), proc.exitcode)
                    deadline = time.monotonic() + timeout_s() + GRACE_S
                    if pending:
                        print(f"tumbler train: error: rank {failed[0]} of {nproc} stopped "
                              f"({_describe_exit(proc.exitcode)}); the other ranks stop too", file=sys.stderr,
                              flush=True)
            if pending and deadline is not None and time.monotonic() > deadline:
                print(f"tumbler train: error: ending ranks {', '.join(str(procs.index(p)) for p in pending)}, "
                      f"still running {timeout_s() + GRACE_S:g} s after rank {failed[0]} stopped",
                      file=sys.stderr, flush=True)
                _end(pending)
                pending = []
    except KeyboardInterrupt:
        # Ctrl-C reaches the ranks too (same process group); SIGTERM reaches only us: pass it on.
        for proc in procs:
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGTERM)
        _end(procs, patience=60.0)
        return 130
    if failed is None:
        return 0
    code = failed[1]
    return code if code > 0 else 128 - code


def _end(procs, patience: float = 5.0) -> None:
    """Wait up to `patience` s, then SIGTERM, then SIGKILL."""
    deadline = time.monotonic() + patience
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(5.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
