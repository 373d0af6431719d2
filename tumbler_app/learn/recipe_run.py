"""`tumbler train --recipe NAME`: run a recipe's stages (learn/recipes/) one after the other in
<run dir>/<stage>, each a normal run dir (run.json, model_*.pt, progress.json).  A finished stage
is skipped, an unfinished one resumed, so the whole recipe is one resumable run."""
from __future__ import annotations

import json
import os
from pathlib import Path

from tumbler_app.learn.config import ENTROPY_COEF, PRECISIONS, SCHEDULES
from tumbler_app.learn.progress import read_progress
from tumbler_app.learn.recipes import Recipe, Stage, as_dict, get_recipe, override
from tumbler_app.learn.runner import list_checkpoints, newest_checkpoint
from tumbler_app.learn.train import UsageError, _device, _train, git_commit

REPO = Path(__file__).resolve().parents[2]
CLI_ONLY = ("mode", "num_envs", "iterations", "seed", "ablation", "beta", "terrain", "precision", "init", "resume")


def resolve_recipe(args) -> tuple[Recipe, list[Stage]]:
    given = [f"--{k.replace('_', '-')}" for k in CLI_ONLY if getattr(args, k, None) not in (None, False)]
    if given:
        raise UsageError(f"{', '.join(given)}: a recipe sets these itself; change them with --set")
    try:
        recipe = get_recipe(args.recipe)
        for assignment in args.overrides:
            recipe = override(recipe, assignment)
        stages = [recipe.stage(args.stage)] if args.stage else list(recipe.stages)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    for stage in recipe.stages:
        _validate(recipe, stage)
    return recipe, stages


def _validate(recipe: Recipe, stage: Stage) -> None:
    from tumbler_app.sim.env import EnvConfig
    if stage.iterations < (0 if stage.average else 1) or stage.num_envs <= 0:
        raise UsageError(f"stage {stage.name}: iterations and num_envs must be positive "
                         f"(iterations may be 0 in a stage that averages checkpoints)")
    if stage.ppo.precision not in PRECISIONS:
        raise UsageError(f"stage {stage.name}: precision must be one of {', '.join(PRECISIONS)}, "
                         f"got {stage.ppo.precision!r}")
    ppo, env_stage = stage.ppo, stage.env
    if ppo.schedule not in SCHEDULES:
        raise UsageError(f"stage {stage.name}: schedule must be one of {', '.join(SCHEDULES)}, got {ppo.schedule!r}")
    bounded = (("learning_rate", ppo.learning_rate, 1e-6, 1e-2), ("entropy_coef", ppo.entropy_coef, 0, 1),
               ("mirror", ppo.mirror, 0, 100), ("beta", ppo.beta, 0, 1), ("righting", env_stage.righting, 0, 10),
               ("shin_clearance", env_stage.shin_clearance, 0, 10), ("swing_height", env_stage.swing_height, 0, 100),
               ("touchdown_speed", env_stage.touchdown_speed, 0, 100),
               ("fall_penalty", env_stage.fall_penalty, 0, 100),
               ("episode_s", env_stage.episode_s, 2, 60), ("bank_share", env_stage.bank_share, 0, 1),
               ("curriculum_keep_after", env_stage.curriculum_keep_after, 0, 1))
    for name, value, lo, hi in bounded:
        if value is not None and not lo <= value <= hi:
            raise UsageError(f"stage {stage.name}: {name} must lie in [{lo:g}, {hi:g}], got {value}")
    if ppo.action_std is not None and not 0.0 < ppo.action_std <= 3.0:
        raise UsageError(f"stage {stage.name}: action_std must lie in (0, 3], got {ppo.action_std}")
    if ppo.action_std_final is not None and (ppo.action_std is None or not 0.0 < ppo.action_std_final <= ppo.action_std):
        raise UsageError(f"stage {stage.name}: action_std_final needs an action_std to fall from and must lie "
                         f"in (0, action_std], got {ppo.action_std_final} (action_std {ppo.action_std})")
    if env_stage.biped_tilt is not None and recipe.mode != "quad":
        raise UsageError(f"stage {stage.name}: biped_tilt applies to quad recipes only (their bipedal starts)")
    if env_stage.bank_share is not None and not env_stage.handover_from:
        raise UsageError(f"stage {stage.name}: bank_share needs handover_from (the recording it draws from)")
    for source in env_stage.handover_from or ():
        if not _path(source).is_file():
            raise UsageError(f"stage {stage.name}: handover_from {source}: no such file")
    env = {k: v for k, v in vars(stage.env).items() if v is not None and k not in ("handover_from", "bank_share")}
    try:
        EnvConfig(mode=recipe.mode, num_envs=stage.num_envs, **env).validate()
    except (ValueError, TypeError) as exc:
        raise UsageError(f"stage {stage.name}: {exc}") from None
    if stage.init not in ("fresh", "previous") and not _path(stage.init).is_file():
        raise UsageError(f"stage {stage.name}: init {stage.init}: no such file")
    if stage.critic_init is not None and stage.init in ("fresh", "previous"):
        # it only stands in for the critic a policy file lacks; elsewhere it would silently replace one
        raise UsageError(f"stage {stage.name}: critic_init needs init to be a file, not {stage.init!r}")
    if stage.critic_init is not None and not _path(stage.critic_init).is_file():
        raise UsageError(f"stage {stage.name}: critic_init {stage.critic_init}: no such file")
    if stage.average and stage.init in ("fresh", "previous"):
        # the soup's members and its init must share one start; a file names it
        raise UsageError(f"stage {stage.name}: average needs init to be a training checkpoint, not {stage.init!r}")
    for member in stage.average:
        if not _path(member).is_file():
            raise UsageError(f"stage {stage.name}: average {member}: no such file")
    share = stage.average_share
    if share is not None and (not stage.average or isinstance(share, bool) or not isinstance(share, (int, float))
                              or not 0.0 < share < 1.0):
        raise UsageError(f"stage {stage.name}: average_share must be a number in (0, 1) and needs average, "
                         f"got {share!r}")
    if stage.init == "previous" and recipe.stages.index(stage) == 0:
        raise UsageError(f"stage {stage.name}: the first stage cannot start from a previous one")


def _path(text: str) -> Path:
    p = Path(text)
    return p if p.is_absolute() or p.exists() else REPO / p


def _done(stage_dir: Path, stage: Stage) -> bool:
    # a 0-iteration (soup) stage never trains, so it has no progress.json: its policy.pt is enough
    progress = (read_progress(stage_dir) if stage_dir.is_dir() else None) or {}
    return progress.get("iteration", 0) >= stage.iterations and (stage_dir / "policy.pt").is_file()


def stage_settings(args, recipe: Recipe, stage: Stage, base: Path) -> dict:
    stage_dir = base / stage.name
    resume = bool(list_checkpoints(stage_dir))
    init = None
    if not resume and stage.init == "previous":
        previous = recipe.stages[recipe.stages.index(stage) - 1]
        init = newest_checkpoint(base / previous.name)
        if init is None:
            raise UsageError(f"stage {stage.name} starts from stage {previous.name}, which has no checkpoint in "
                             f"{base / previous.name}; run it first, or --set {stage.name}.init=PATH")
    elif not resume and stage.init != "fresh":
        init = _path(stage.init)
    env = {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(stage.env).items()}
    if env["handover_from"]:
        env["handover_from"] = [str(_path(p)) for p in env["handover_from"]]
    return {
        "run_dir": stage_dir, "threads": args.threads or os.cpu_count() or 1, "save_minutes": args.save_minutes,
        "keep": args.keep, "resume": resume, "device": _device(getattr(args, "device", "cpu")),
        "init": init, "checkpoint": newest_checkpoint(stage_dir) if resume else None,
        "critic_init": _path(stage.critic_init) if stage.critic_init and not resume else None,
        "average": [_path(p) for p in stage.average] if not resume else [],
        "average_share": stage.average_share if not resume else None,
        "action_std": stage.ppo.action_std if not resume else None,
        "std_schedule": ((stage.ppo.action_std, stage.ppo.action_std_final, stage.iterations)
                         if stage.ppo.action_std_final is not None else None),
        "mode": recipe.mode, "num_envs": stage.num_envs, "iterations": stage.iterations, "seed": stage.seed,
        "ablation": "none", "beta": stage.ppo.beta, "terrain": stage.env.terrain, "precision": stage.ppo.precision,
        "entropy_coef": stage.ppo.entropy_coef if stage.ppo.entropy_coef is not None else ENTROPY_COEF[recipe.mode],
        "learning_rate": stage.ppo.learning_rate, "schedule": stage.ppo.schedule, "mirror": stage.ppo.mirror,
        **{k: v for k, v in env.items() if k != "terrain"},
        "recipe": {"name": recipe.name, "stage": stage.name, "stages": as_dict(recipe)["stages"]},
        "commit": git_commit(),
    }


def run_recipe(args) -> int:
    recipe, stages = resolve_recipe(args)
    base = args.run_dir or Path("runs") / recipe.name
    if args.dry_run:
        print(json.dumps({"recipe": recipe.name, "mode": recipe.mode, "run_dir": str(base),
                          "stages": [as_dict(recipe)["stages"][recipe.stages.index(s)] for s in stages]}, indent=2))
        return 0
    say = print if int(os.environ.get("RANK", "0")) == 0 else (lambda *a, **k: None)   # rank 0 speaks
    for stage in stages:
        stage_dir = base / stage.name
        if _done(stage_dir, stage):
            say(f"recipe {recipe.name}: stage {stage.name} is done ({stage_dir}); skipped", flush=True)
            continue
        say(f"recipe {recipe.name}: stage {stage.name}, {stage.iterations} iterations, in {stage_dir}", flush=True)
        code = _train(stage_settings(args, recipe, stage, Path(base)))
        if code != 0:
            return code
    return 0
