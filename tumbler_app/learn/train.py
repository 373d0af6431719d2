"""`tumbler train`: train a TumblerNet policy with PPO on the batched MuJoCo environment.

A run dir holds run.json (the settings), model_<iterations>.pt checkpoints (newest few),
progress.json / history.jsonl, tensorboard events, and at the end policy.pt (deploy format),
policy.json (model card) and learning_curves.png.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import torch

from tumbler_app.learn import distributed
from tumbler_app.learn.checkpoint import CheckpointError, plain_data, write_model_card
from tumbler_app.learn.config import (ABLATIONS, ENTROPY_COEF, MODES, PRECISIONS, env_ablation, resolve_precision,
                                      train_config)
from tumbler_app.learn.curves import plot_learning_curves
from tumbler_app.learn.progress import read_history, read_progress, write_json_atomic
from tumbler_app.learn.runner import TumblerRunner, list_checkpoints, newest_checkpoint

DEFAULTS = {"mode": "hind", "num_envs": 1024, "iterations": 1500, "seed": 0, "ablation": "none", "beta": 0.5,
            "terrain": "plane"}
RUN_FILE = "run.json"
# Where episodes start (EnvConfig fields of the same names; None: the env's defaults).  Kept on resume.
START_SETTINGS = ("reset_shares", "biped_tilt", "fallen_tilt", "handover_from", "bank_share", "righting",
                  "shin_clearance", "swing_height", "touchdown_speed", "fall_penalty", "friction_demand", "episode_s",
                  "randomization",
                  "push_interval_range", "curriculum_init_level", "curriculum_keep_after", "tile_weights",
                  "command_range", "uneven_cm", "still_start", "tracking_sigma", "uneven_tracking",
                  "estimate_friction")
HANDOVER_BANK = "handover_bank.npz"   # in the run dir: recorded once, reused on resume
HANDOVER_AGENTS = 256                 # agents per recorded policy (docs/decisions.md, "Handover bank size")
# Settings that define a run; a resumed run keeps them (the iteration target may be raised).
FIXED_ON_RESUME = ("mode", "ablation", "beta", "num_envs", "terrain", "seed")


class UsageError(Exception):
    pass


# The experiment flags of earlier sessions, now fields of a recipe's stages (learn/recipes/).
RECIPE_FIELDS = {"--entropy-coef": "ppo.entropy_coef", "--learning-rate": "ppo.learning_rate",
                 "--mirror": "ppo.mirror", "--action-std": "ppo.action_std", "--reset-shares": "env.reset_shares",
                 "--biped-tilt": "env.biped_tilt", "--fallen-tilt": "env.fallen_tilt",
                 "--handover-from": "env.handover_from", "--bank-share": "env.bank_share",
                 "--righting": "env.righting", "--episode-s": "env.episode_s"}


class _RecipeField(argparse.Action):
    """A removed experiment flag: say which recipe field replaced it instead of 'unrecognized'."""

    def __init__(self, *args, field: str, **kwargs):
        self.field = field
        super().__init__(*args, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is a recipe field now: tumbler train --recipe NAME --set "
                     f"[STAGE.]{self.field}=VALUE (recipes in tumbler_app/learn/recipes/)")


def add_train_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recipe", default=None,
                        help="run a training recipe (learn/recipes/): all its stages as one resumable run in "
                             "--run-dir (default runs/<recipe>), one folder per stage")
    parser.add_argument("--stage", default=None, help="with --recipe: run this stage only")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="with --recipe: override a field, e.g. iterations=10, robust.ppo.learning_rate=3e-4, "
                             "env.terrain=plane (repeatable)")
    parser.add_argument("--dry-run", action="store_true", help="with --recipe: print the resolved stages and exit")
    parser.add_argument("--mode", choices=MODES, default=None,
                        help="hind / front leg bipedal or quadruped (default hind)")
    parser.add_argument("--num-envs", type=int, default=None, help="parallel environments (default 1024)")
    parser.add_argument("--iterations", type=int, default=None,
                        help="total PPO iterations of the run, 24 steps x num-envs each (default 1500)")
    parser.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    parser.add_argument("--run-dir", type=Path, default=None, help="output folder (default runs/<mode>[-<ablation>])")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the newest checkpoint in the run dir towards the same iteration target")
    parser.add_argument("--ablation", choices=ABLATIONS, default=None,
                        help="vanilla: no estimator; no-r3 / no-r5: without smoothness / stability rewards")
    parser.add_argument("--beta", type=float, default=None, help="estimator loss weight in [0, 1] (default 0.5)")
    parser.add_argument("--terrain", default=None, help="training terrain (default plane)")
    parser.add_argument("--precision", choices=PRECISIONS, default=None,
                        help="bf16: bfloat16 autocast for the networks, faster on CPUs with AMX/AVX512-BF16 and "
                             "far slower without; auto (default) picks bf16 only where the hardware has it")
    parser.add_argument("--threads", type=int, default=None, help="CPU threads for physics and torch (default all)")
    parser.add_argument("--device", default="cpu",
                        help="torch device of the networks and PPO, e.g. cuda (physics always runs on the CPU)")
    parser.add_argument("--nproc", type=int, default=1,
                        help="train on N processes (ranks) with torch.distributed: each steps --num-envs envs "
                             "with seed + rank, gradients are averaged, rank 0 writes the files; gloo on cpu, "
                             "with --device cuda one GPU per rank (default 1; under torchrun, leave it out)")
    parser.add_argument("--save-minutes", type=float, default=3.0, help="checkpoint every M minutes of wall time")
    parser.add_argument("--keep", type=int, default=3, help="how many newest checkpoints to keep")
    parser.add_argument("--init", type=Path, default=None,
                        help="start from another run's weights (policy file or model_*.pt), e.g. quad -> hind")
    for flag, field in RECIPE_FIELDS.items():   # experiment settings live in recipes now
        parser.add_argument(flag, nargs="*", action=_RecipeField, field=field, help=argparse.SUPPRESS)


def _read_run_file(run_dir: Path) -> dict:
    path = run_dir / RUN_FILE
    if not path.is_file():
        raise UsageError(f"{run_dir} has no {RUN_FILE}; nothing to resume")
    return json.loads(path.read_text())


def resolve_settings(args: argparse.Namespace) -> dict:
    """CLI arguments (+ run.json on resume) -> validated settings; UsageError on bad values."""
    given = {k: getattr(args, k, None) for k in DEFAULTS}
    if given["mode"] is not None and given["mode"] not in MODES:
        raise UsageError(f"unknown mode {given['mode']!r}; choose from {', '.join(MODES)}")
    if given["ablation"] is not None and given["ablation"] not in ABLATIONS:
        raise UsageError(f"unknown ablation {given['ablation']!r}; choose from {', '.join(ABLATIONS)}")
    for name in ("num_envs", "iterations", "threads", "keep"):
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            raise UsageError(f"--{name.replace('_', '-')} must be a positive integer, got {value}")
    if getattr(args, "save_minutes", 3.0) <= 0:
        raise UsageError(f"--save-minutes must be positive, got {args.save_minutes}")
    if given["beta"] is not None and not 0.0 <= given["beta"] <= 1.0:
        raise UsageError(f"--beta must lie in [0, 1], got {given['beta']}")
    if args.resume and args.init is not None:
        raise UsageError("--resume continues a run from its own checkpoint; it cannot be combined with --init")

    mode = given["mode"] or DEFAULTS["mode"]
    ablation = given["ablation"] or DEFAULTS["ablation"]
    run_dir = args.run_dir or Path("runs") / (mode if ablation == "none" else f"{mode}-{ablation}")
    precision = getattr(args, "precision", None)
    if precision is not None and precision not in PRECISIONS:
        raise UsageError(f"unknown precision {precision!r}; choose from {', '.join(PRECISIONS)}")
    settings = {"run_dir": Path(run_dir), "threads": args.threads or os.cpu_count() or 1,
                "save_minutes": args.save_minutes, "keep": args.keep, "resume": args.resume,
                "device": _device(getattr(args, "device", "cpu")),
                "init": args.init, "checkpoint": None, "action_std": None}

    if args.resume:
        stored = _read_run_file(settings["run_dir"])
        for key in FIXED_ON_RESUME:
            if given[key] is not None and given[key] != stored[key]:
                raise UsageError(f"--{key.replace('_', '-')} {given[key]} differs from the run's {stored[key]}; "
                                 f"a resumed run keeps its settings")
        settings.update({k: stored[k] for k in FIXED_ON_RESUME})
        settings["iterations"] = given["iterations"] or stored["iterations"]
        # not the stored one: a run resumed on another machine takes that machine's precision
        settings["precision"] = precision or "auto"
        # runs from before the option trained with the authors' 0.01
        settings["entropy_coef"] = stored.get("entropy_coef", 0.01)
        settings["learning_rate"] = stored.get("learning_rate", 1e-3)
        settings["schedule"] = stored.get("schedule", "adaptive")
        settings["mirror"] = stored.get("mirror", 0.0)
        settings.update({key: stored.get(key) for key in START_SETTINGS})
        settings["checkpoint"] = newest_checkpoint(settings["run_dir"])
        if settings["checkpoint"] is None:
            raise UsageError(f"{settings['run_dir']} holds no model_*.pt checkpoint to resume from")
    else:
        if list_checkpoints(settings["run_dir"]):
            raise UsageError(f"{settings['run_dir']} already holds checkpoints; pass --resume to continue it "
                             f"or choose another --run-dir")
        if args.init is not None and not Path(args.init).is_file():
            raise UsageError(f"--init {args.init}: no such file")
        settings.update({k: (given[k] if given[k] is not None else DEFAULTS[k]) for k in DEFAULTS})
        settings["mode"], settings["ablation"] = mode, ablation
        settings["precision"] = precision or "auto"
        settings["entropy_coef"] = ENTROPY_COEF[mode]
        settings["learning_rate"] = 1e-3
        settings["schedule"] = "adaptive"
        settings["mirror"] = 0.0
        settings.update({key: None for key in START_SETTINGS})
    return settings


def _versions() -> dict:
    found = {}
    for package in ("torch", "rsl-rl-lib", "mujoco", "tumbler-app"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    return found


def make_env(settings: dict, seed: int):
    try:
        from tumbler_app.sim.env import EnvConfig, TumblerEnv
    except ImportError as exc:
        raise UsageError(f"the training environment is not available ({exc})") from None
    config = EnvConfig(mode=settings["mode"], num_envs=settings["num_envs"], terrain=settings["terrain"], seed=seed,
                       threads=settings["threads"], ablation=env_ablation(settings["ablation"]),
                       reset_shares=tuple(settings["reset_shares"]) if settings.get("reset_shares") else None,
                       biped_tilt=tuple(settings.get("biped_tilt") or (1.0, 1.0)),
                       fallen_tilt=tuple(settings.get("fallen_tilt") or (1.0, 1.0)),
                       start_bank=str(settings["run_dir"] / HANDOVER_BANK) if settings.get("handover_from") else None,
                       start_bank_share=settings["bank_share"] if settings.get("bank_share") is not None else 0.5,
                       righting=settings.get("righting") or 0.0,
                       shin_clearance=settings.get("shin_clearance") or 0.0,
                       swing_height=settings.get("swing_height") or 0.0,
                       touchdown_speed=settings.get("touchdown_speed") or 0.0,
                       fall_penalty=settings.get("fall_penalty") or 0.0,
                       friction_demand=settings.get("friction_demand") or 0.0,
                       still_start=settings.get("still_start") or 0.0,
                       tracking_sigma=settings.get("tracking_sigma"),
                       uneven_tracking=settings.get("uneven_tracking"),
                       episode_s=settings.get("episode_s") or 20.0,
                       randomization=settings.get("randomization") or "narrow",
                       push_interval_range=tuple(settings["push_interval_range"])
                       if settings.get("push_interval_range") else None,
                       curriculum_init_level=settings.get("curriculum_init_level") or 0,
                       curriculum_keep_after=settings.get("curriculum_keep_after"),
                       tile_weights=tuple(settings["tile_weights"]) if settings.get("tile_weights") else None,
                       command_range=tuple(map(tuple, settings["command_range"])) if settings.get("command_range") else None,
                       uneven_cm=tuple(settings["uneven_cm"]) if settings.get("uneven_cm") else None,
                       estimate_friction=bool(settings.get("estimate_friction")))
    try:
        return TumblerEnv(config)
    except ValueError as exc:   # the env validates its config (terrain names, ...)
        raise UsageError(f"environment: {exc}") from None


def randomize_episode_progress(env) -> None:
    """Spread the envs over their episodes so timeouts do not arrive in lockstep.  In place,
    because the env's episode_length_buf may share memory with its own counter (rsl-rl's
    init_at_random_ep_len rebinds the attribute instead)."""
    high = int(env.max_episode_length)
    env.episode_length_buf[:] = torch.randint_like(env.episode_length_buf, high=high)


def _recent_mean(history: list[dict], key: str, n: int = 10) -> float | None:
    values = [r[key] for r in history[-n:] if r.get(key) is not None]
    return statistics.mean(values) if values else None


def build_model_card(run_dir: Path, run_meta: dict, train_cfg: dict) -> dict:
    """What a reader of a checkpoint wants to know: how it was trained and how far it got."""
    history = read_history(run_dir)
    progress = read_progress(run_dir) or {}
    algorithm = {k: v for k, v in train_cfg["algorithm"].items() if k != "class_name"}
    return {
        **{k: run_meta.get(k) for k in ("mode", "ablation", "beta", "seed", "num_envs", "terrain", "precision")},
        "world_size": run_meta.get("world_size", 1),   # ranks; num_envs is per rank
        "recipe": run_meta.get("recipe"),
        "commit": run_meta.get("commit"),
        "iterations": progress.get("iteration", 0),
        "target_iterations": run_meta["iterations"],
        "samples": progress.get("samples", 0),
        "wall_s": progress.get("wall_s"),
        "final (mean of last 10 iterations)": {
            "mean_reward": _recent_mean(history, "mean_reward"),
            "mean_episode_length": _recent_mean(history, "mean_episode_length"),
            "estimator_loss": _recent_mean(history, "estimator_loss"),
            "samples_per_s": _recent_mean(history, "samples_per_s"),
        },
        "ppo": {**algorithm, "num_steps_per_env": train_cfg["num_steps_per_env"]},
        "networks": {"actor": train_cfg["actor"]["hidden_dims"], "critic": train_cfg["critic"]["hidden_dims"],
                     "estimator": train_cfg["actor"]["estimator_hidden_dims"] if run_meta["ablation"] != "vanilla"
                     else None},
        "env_cfg": run_meta.get("env_cfg"),
        "init": run_meta.get("init"),
        "critic_init": run_meta.get("critic_init"),
        "versions": run_meta.get("versions"),
        "run_dir": str(run_dir),
        "created": datetime.datetime.now().isoformat(timespec="seconds"),
    }


def _record_bank(settings: dict, seed: int) -> str:
    from tumbler_app.learn.handover import record_handover_bank
    started = time.monotonic()
    try:
        got = record_handover_bank(settings["handover_from"], settings["run_dir"] / HANDOVER_BANK,
                                   for_mode=settings["mode"], agents=HANDOVER_AGENTS, seed=seed + 1000,
                                   threads=settings["threads"])
    except (CheckpointError, ValueError) as exc:
        raise UsageError(f"--handover-from: {exc}") from None
    counts = ", ".join(f"{n} {mode}" for mode, n in got["states"].items())
    return f"handover bank: {counts} states recorded into {got['path']} in {time.monotonic() - started:.0f} s"


def _header(settings: dict, runner: TumblerRunner, loaded: str) -> str:
    start = runner.current_learning_iteration
    return (f"tumbler train: mode {settings['mode']}, ablation {settings['ablation']}, beta {settings['beta']}, "
            f"{settings['num_envs']} envs x {runner.cfg['num_steps_per_env']} steps, {settings['precision']}, "
            f"iterations {start} -> "
            f"{settings['iterations']}, threads {settings['threads']}, run dir {settings['run_dir']}{loaded}\n"
            f"networks: {runner.describe()}")


def _device(name: str) -> str:
    """The networks' device; a GPU that is not there is a usage error, not a CUDA traceback."""
    try:
        device = torch.device(name)
    except RuntimeError:
        raise UsageError(f"--device {name!r} is not a torch device (cpu, cuda, cuda:0, ...)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"--device {name}: this torch build sees no CUDA GPU")
    return str(device)


def _train(settings: dict) -> int:
    run_dir = settings["run_dir"]
    try:   # WORLD_SIZE > 1 (torchrun, --nproc): this rank's threads and device, the process group
        world = distributed.setup(settings)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    run_dir.mkdir(parents=True, exist_ok=True)
    settings["precision"] = resolve_precision(settings["precision"], settings["device"])
    torch.set_num_threads(settings["threads"])
    start_iteration = 0
    if settings["resume"]:
        start_iteration = int(settings["checkpoint"].stem.split("_")[1])
    # A resumed segment gets a fresh random stream rather than replaying the first one.
    seed = settings["seed"] + start_iteration + world.rank   # each rank its own stream
    torch.manual_seed(seed)
    np.random.seed(seed)

    if settings.get("handover_from") and not (run_dir / HANDOVER_BANK).is_file() and world.is_main:
        print(_record_bank(settings, seed), flush=True)
    distributed.barrier()   # the others wait for rank 0's bank
    env = make_env(settings, seed)
    train_cfg = train_config(ablation=settings["ablation"], beta=settings["beta"], precision=settings["precision"],
                             entropy_coef=settings["entropy_coef"], learning_rate=settings["learning_rate"],
                             mirror_coef=settings["mirror"], schedule=settings["schedule"])
    run_meta = {k: settings[k] for k in FIXED_ON_RESUME}
    run_meta.update(recipe=settings.get("recipe"), commit=settings.get("commit") or git_commit(),
                    iterations=settings["iterations"], precision=settings["precision"], device=settings["device"],
                    entropy_coef=settings["entropy_coef"], learning_rate=settings["learning_rate"],
                    schedule=settings["schedule"], mirror=settings["mirror"],
                    **{k: settings.get(k) for k in START_SETTINGS},
                    env_cfg=plain_data(getattr(env, "cfg", {})), versions=_versions(),
                    init=str(settings["init"]) if settings["init"] else None, world_size=world.world_size,
                    critic_init=str(settings["critic_init"]) if settings.get("critic_init") else None,
                    average=[str(p) for p in settings.get("average") or []],
                    average_share=settings.get("average_share"))
    if settings["resume"]:
        stored = _read_run_file(run_dir)
        run_meta.update(init=stored.get("init"), critic_init=stored.get("critic_init"),
                        average=stored.get("average", []), average_share=stored.get("average_share"))
    if world.is_main:   # atomic: on a resume the other ranks read this file while rank 0 rewrites it
        write_json_atomic(run_dir / RUN_FILE, {**run_meta, "train_cfg": train_cfg})

    runner = TumblerRunner(env, train_cfg, run_dir, run_meta, settings["iterations"],
                           save_minutes=settings["save_minutes"], keep=settings["keep"], device=settings["device"])
    loaded = ""
    if settings["resume"]:
        runner.load(str(settings["checkpoint"]))
        loaded = f", resumed from {settings['checkpoint'].name}"
    elif settings["init"] is not None:
        critic = settings.get("critic_init")
        loaded = f", {runner.init_from(settings['init'], critic)} from {settings['init']}"
        if critic is not None:
            loaded += f", the critic from {critic}"
        if settings.get("average"):
            loaded += f", {runner.average_with(settings['average'], settings.get('average_share'))}"
    if settings["action_std"] is not None:
        loaded += f", action std set to {runner.set_action_std(settings['action_std'])}"
    runner.alg.iteration = runner.current_learning_iteration
    if settings.get("std_schedule"):
        runner.alg.std_schedule = tuple(settings["std_schedule"])
        start, final, iterations = runner.alg.std_schedule
        loaded += f", action std at most {start:g} -> {final:g} over {iterations} iterations"
    if world.is_main:
        print(_header(settings, runner, loaded), flush=True)
    if world.is_distributed and world.is_main:
        print(distributed.summary(world, settings, seed), flush=True)

    remaining = settings["iterations"] - runner.current_learning_iteration
    interrupted = False
    started = time.monotonic()
    if remaining > 0:
        try:
            if train_cfg["init_at_random_ep_len"]:
                randomize_episode_progress(env)
            runner.learn(remaining, init_at_random_ep_len=False)
        except KeyboardInterrupt:
            interrupted = True
            if world.is_main:
                print("\ninterrupted: saving a checkpoint", flush=True)
        except distributed.DistributedError as exc:   # a rank stopped: rank 0 keeps its progress, then fails
            saved = runner.save_checkpoint() if world.is_main else None
            if runner.logger.writer is not None:
                runner.logger.writer.close()
            raise distributed.DistributedError(f"{exc}" + (f" (saved {saved}; continue with --resume)"
                                                           if saved else "")) from None
    elif run_meta["average"] and not settings["resume"]:
        print("no iterations to run: the averaged weights are the stage's result", flush=True)
    else:
        print("the run already reached its iteration target", flush=True)
    if not world.is_main:   # rank 0 writes the checkpoint, policy, card and curves
        if not interrupted:
            distributed.barrier()
        return 130 if interrupted else 0
    checkpoint = runner.save_checkpoint(untrained=bool(run_meta["average"])) or newest_checkpoint(run_dir)
    if runner.logger.writer is not None:
        runner.logger.writer.close()

    policy_path = runner.save_deploy_policy(run_dir / "policy.pt")
    card = write_model_card(policy_path, build_model_card(run_dir, run_meta, train_cfg))
    curves = plot_learning_curves(run_dir)
    print(f"done in {time.monotonic() - started:.0f} s: checkpoint {checkpoint}, policy {policy_path}, "
          f"card {card}, curves {curves}", flush=True)
    if not interrupted:
        distributed.barrier()   # all ranks leave together (a recipe's next stage reads these files)
    return 130 if interrupted else 0


def git_commit() -> str | None:
    """The commit of this checkout, "+dirty" when it has uncommitted changes; None outside git."""
    import subprocess
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def run_train(args: argparse.Namespace) -> int:
    try:
        nproc = getattr(args, "nproc", 1)
        error = distributed.launch_error(nproc, getattr(args, "device", "cpu"))
        if error:
            raise UsageError(error)
        if nproc > 1 and "WORLD_SIZE" not in os.environ and not getattr(args, "dry_run", False):
            _validate(args)   # once, here, before any rank starts
            return distributed.launch(args, nproc)
        if getattr(args, "recipe", None) is not None:
            from tumbler_app.learn.recipe_run import run_recipe
            return run_recipe(args)
        if getattr(args, "stage", None) or getattr(args, "overrides", None) or getattr(args, "dry_run", False):
            raise UsageError("--stage, --set and --dry-run need --recipe")
        settings = resolve_settings(args)
        return _train(settings)
    except UsageError as exc:
        print(f"tumbler train: error: {exc}", file=sys.stderr)
        return 2
    except (CheckpointError, distributed.DistributedError) as exc:
        print(f"tumbler train: error: {exc}", file=sys.stderr, flush=True)
        return 1


def _validate(args: argparse.Namespace) -> None:
    """What the ranks would refuse (UsageError), checked before --nproc starts them."""
    if getattr(args, "recipe", None) is not None:
        from tumbler_app.learn.recipe_run import resolve_recipe
        resolve_recipe(args)
    elif getattr(args, "stage", None) or getattr(args, "overrides", None):
        raise UsageError("--stage, --set and --dry-run need --recipe")
    else:
        resolve_settings(args)
