"""Front-leg recipes, laid out as the hind ones (hind.py): `front` from scratch, `front-robust`
from the kept resume state of the flat-ground front policy, then all-levels, which made front.pt."""
from __future__ import annotations

from dataclasses import replace

from . import ALL_LEVELS_START, FINETUNE_PPO, ROBUST_GROUND, EnvStage, Recipe, Stage

# the stand-up is practised more often with short episodes (docs/decisions.md, front-ft1)
STANDUP_ENV = dict(reset_shares=(0.7, 0.3, 0.0), episode_s=6.0)
ROBUST_ENV = EnvStage(**ROBUST_GROUND, reset_shares=(0.5, 0.5, 0.0))
ROBUST_PPO = FINETUNE_PPO
# the front.pt before all-levels was this stage at 2165, with late falls keeping the level from
# 1987 on (docs/decisions.md; checkpoints/train/front-robust has run on since)
ROBUST_ITERATIONS = 2165
# As quad-robust's all-levels stage: envs start on every curriculum level and episodes are 10 s,
# twice the level moves per sample; from the robust state at 2165 (the earlier front.pt), kept
# beside the robust stage's resume state.  front.pt is this stage at 338; its resume state,
# checkpoints/train/front-robust-all-levels, has run on to 483.
ALL_LEVELS_ITERATIONS = 338
ALL_LEVELS = Stage("all-levels", ALL_LEVELS_ITERATIONS, init="checkpoints/train/front-robust/model_2165.pt",
                   env=replace(ROBUST_ENV, **ALL_LEVELS_START, curriculum_keep_after=0.5),
                   ppo=ROBUST_PPO)
ROBUST_THEN = (ALL_LEVELS,)


def default_config() -> Recipe:
    return Recipe("front", "front", (
        Stage("flat", 1100, init="fresh"),
        Stage("standup", 400, env=EnvStage(**STANDUP_ENV), ppo=FINETUNE_PPO),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
    ))
