"""Front-leg recipes, laid out as the hind ones (hind.py): `front` from scratch, `front-robust`
from the kept resume state of the flat-ground front policy."""
from __future__ import annotations

from . import FINETUNE_PPO, ROBUST_GROUND, EnvStage, Recipe, Stage

# the stand-up is practised more often with short episodes (docs/decisions.md, front-ft1)
STANDUP_ENV = dict(reset_shares=(0.7, 0.3, 0.0), episode_s=6.0)
ROBUST_ENV = EnvStage(**ROBUST_GROUND, reset_shares=(0.5, 0.5, 0.0))
ROBUST_PPO = FINETUNE_PPO
# the shipped front.pt is this stage at 2165, with late falls keeping the level from 1987 on (its
# card's command; checkpoints/train/front-robust has run on since)
ROBUST_ITERATIONS = 2165


def default_config() -> Recipe:
    return Recipe("front", "front", (
        Stage("flat", 1100, init="fresh"),
        Stage("standup", 400, env=EnvStage(**STANDUP_ENV), ppo=FINETUNE_PPO),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
    ))
