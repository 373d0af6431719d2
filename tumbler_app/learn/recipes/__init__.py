"""Training recipes: a mode's training as a list of named stages, each a frozen dataclass, in the
style of MuJoCo Playground's `default_config()` per task.  One module per mode holds its recipes;
`tumbler train --recipe NAME` runs them (learn/train.py).

A stage's `init` is "fresh" (random weights), "previous" (the stage before it in the recipe) or a
path relative to the repository (a kept training checkpoint, never a shipped file that a recipe
overwrites); `critic_init` names a training checkpoint for the critic when `init` is a policy file;
`average` names training checkpoints whose weights are averaged with init's before the stage trains
(a weight soup; with 0 iterations the average is the stage's result), in equal shares or with
`average_share` theirs together."""
from __future__ import annotations

import ast
import dataclasses
from dataclasses import dataclass, field, fields, replace

from ...robot.terrain import MIXED


@dataclass(frozen=True)
class EnvStage:
    """The env of a stage: sim/env.py EnvConfig fields of the same names."""
    terrain: str = "plane"
    randomization: str = "narrow"
    push_interval_range: tuple | None = None
    reset_shares: tuple | None = None
    biped_tilt: tuple | None = None
    fallen_tilt: tuple | None = None
    handover_from: tuple | None = None
    bank_share: float | None = None
    righting: float | None = None
    shin_clearance: float | None = None
    swing_height: float | None = None
    touchdown_speed: float | None = None
    fall_penalty: float | None = None
    friction_demand: float | None = None
    still_start: float | None = None
    tracking_sigma: float | None = None
    uneven_tracking: float | None = None
    episode_s: float | None = None
    curriculum_init_level: int | None = None
    curriculum_keep_after: float | None = None
    tile_weights: tuple | None = None
    command_range: tuple | None = None
    uneven_cm: tuple | None = None
    estimate_friction: bool | None = None


@dataclass(frozen=True)
class PPOStage:
    learning_rate: float = 1e-3
    entropy_coef: float | None = None      # None: the mode's (learn/config.py ENTROPY_COEF)
    mirror: float = 0.0
    beta: float = 0.5
    action_std: float | None = None        # set at the stage's start (None: the init policy's)
    action_std_final: float | None = None  # a ceiling falling linearly from action_std to this
    precision: str = "auto"          # learn/config.py resolve_precision: bf16 only where native
    schedule: str = "adaptive"       # "fixed": learning_rate throughout, for a fine-tune that must stay near its init


@dataclass(frozen=True)
class Stage:
    name: str
    iterations: int
    init: str = "previous"
    critic_init: str | None = None     # a training checkpoint whose critic replaces init's (a policy file has none)
    average: tuple = ()                # training checkpoints sharing init's start, averaged with init's weights
    average_share: float | None = None  # the members' share of the mean together, init's the rest (None: equal shares)
    env: EnvStage = field(default_factory=EnvStage)
    ppo: PPOStage = field(default_factory=PPOStage)
    num_envs: int = 1024
    seed: int = 0


@dataclass(frozen=True)
class Recipe:
    name: str
    mode: str
    stages: tuple
    note: str = ""

    def __post_init__(self):
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):      # a stage's name is its run folder
            raise ValueError(f"recipe {self.name}: stage names repeat: {', '.join(names)}")

    def stage(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise ValueError(f"recipe {self.name} has no stage {name!r}; its stages: "
                         f"{', '.join(s.name for s in self.stages)}")


# the robust stages' ground: the mixed tiles with their curriculum, wide randomisation, and a
# kick of up to 1 m/s every 5-15 s (legged_gym and the authors push every 15 s)
ROBUST_GROUND = dict(terrain="mixed", randomization="wide", push_interval_range=(5.0, 15.0), curriculum_init_level=3)
# the all-levels stages: envs start on every curriculum level, as legged_gym's max_init_terrain_level
# allows, and 10 s episodes give twice the level moves per sample (docs/decisions.md, "The quad on
# every curriculum level")
ALL_LEVELS_START = dict(curriculum_init_level=MIXED.levels - 1, episode_s=10.0)
# a fine-tune starts PPO low (docs/decisions.md, "Fine-tune learning rate"), with the mirror loss
FINETUNE_PPO = PPOStage(learning_rate=1e-4, mirror=0.1)


def robust_recipe(mode: str, env: EnvStage, ppo: PPOStage, iterations: int = 3000, then: tuple = ()) -> Recipe:
    """`<mode>-robust`: the robust stage, from the kept resume state of the mode's flat-ground
    policy (checkpoints/base/<mode>-flat.pt, a copy that shipping never overwrites), then the
    mode's follow-up stages `then`, each from the one before."""
    return Recipe(f"{mode}-robust", mode, (
        Stage("robust", iterations, init=f"checkpoints/base/{mode}-flat.pt", env=env, ppo=ppo), *then,
    ), note=f"starts from the flat-ground {mode} policy's kept resume state")


def recipes() -> dict:
    """Each mode module holds its from-scratch `default_config()` and its robust stage's env and
    PPO (ROBUST_ENV, ROBUST_PPO), optionally its length and follow-up stages (ROBUST_ITERATIONS,
    ROBUST_THEN); the `<mode>-robust` recipe is built from those."""
    from . import front, hind, quad
    found = {}
    for module in (hind, front, quad):
        full = module.default_config()
        found[full.name] = full
        robust = robust_recipe(full.mode, module.ROBUST_ENV, module.ROBUST_PPO,
                               getattr(module, "ROBUST_ITERATIONS", 3000), getattr(module, "ROBUST_THEN", ()))
        found[robust.name] = robust
    return found


def get_recipe(name: str) -> Recipe:
    known = recipes()
    if name not in known:
        raise ValueError(f"unknown recipe {name!r}; choose from {', '.join(sorted(known))}")
    return known[name]


def _parse_value(text: str, current):
    """A --set value in the type of the field it replaces."""
    if text in ("None", "none", "null"):
        return None
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        value = text
    if isinstance(current, bool) or isinstance(value, bool):
        if not isinstance(value, bool):
            raise ValueError(f"expected True or False, got {text!r}")
        return value
    if isinstance(current, float) and isinstance(value, int):
        return float(value)
    if isinstance(value, list):
        value = tuple(value)
    if current is not None and not isinstance(value, type(current)):
        raise ValueError(f"expected a {type(current).__name__}, got {text!r}")
    return value


def override(recipe: Recipe, assignment: str) -> Recipe:
    """Apply one `--set [STAGE.]path=value`, e.g. `iterations=10`, `robust.ppo.learning_rate=3e-4`,
    `env.terrain=plane` (a path without a stage applies to every stage)."""
    if "=" not in assignment:
        raise ValueError(f"--set {assignment!r}: expected key=value")
    key, text = assignment.split("=", 1)
    parts = key.strip().split(".")
    names = [s.name for s in recipe.stages]
    targets = names
    if parts[0] in names:
        targets, parts = [parts[0]], parts[1:]
    if not parts:
        raise ValueError(f"--set {assignment!r}: no field named")
    stages = []
    for s in recipe.stages:
        stages.append(_set_path(s, parts, text, assignment) if s.name in targets else s)
    return replace(recipe, stages=tuple(stages))


def _set_path(obj, parts: list, text: str, assignment: str):
    known = {f.name for f in fields(obj)}
    if parts[0] not in known:
        raise ValueError(f"--set {assignment!r}: {type(obj).__name__} has no field {parts[0]!r}; "
                         f"its fields: {', '.join(sorted(known))}")
    current = getattr(obj, parts[0])
    if len(parts) > 1:
        if not dataclasses.is_dataclass(current):
            raise ValueError(f"--set {assignment!r}: {parts[0]} has no fields")
        return replace(obj, **{parts[0]: _set_path(current, parts[1:], text, assignment)})
    if dataclasses.is_dataclass(current):
        raise ValueError(f"--set {assignment!r}: {parts[0]} is a group; name one of its fields")
    try:
        return replace(obj, **{parts[0]: _parse_value(text, current)})
    except ValueError as exc:
        raise ValueError(f"--set {assignment!r}: {exc}") from None


def as_dict(recipe: Recipe) -> dict:
    return dataclasses.asdict(recipe)
