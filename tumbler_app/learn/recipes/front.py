"""Front-leg recipes, laid out as the hind ones (hind.py): `front` from scratch, `front-robust`
from the kept resume state of the flat-ground front policy."""
from __future__ import annotations

from . import EnvStage, PPOStage, Recipe, Stage

# the stand-up is practised more often with short episodes (docs/decisions.md, front-ft1)
STANDUP_ENV = dict(reset_shares=(0.7, 0.3, 0.0), episode_s=6.0)
ROBUST_ENV = EnvStage(terrain="mixed", randomization="wide", push_interval_range=(5.0, 15.0),
                      curriculum_init_level=3, reset_shares=(0.5, 0.5, 0.0))
ROBUST_PPO = PPOStage(learning_rate=1e-4, mirror=0.1)


def default_config() -> Recipe:
    return Recipe("front", "front", (
        Stage("flat", 1100, init="fresh"),
        Stage("standup", 400, env=EnvStage(**STANDUP_ENV), ppo=PPOStage(learning_rate=1e-4, mirror=0.1)),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
    ))


def robust_config() -> Recipe:
    return Recipe("front-robust", "front", (
        Stage("robust", 3000, init="checkpoints/base/front-flat.pt", env=ROBUST_ENV, ppo=ROBUST_PPO),
    ), note="starts from the flat-ground front policy's kept resume state")


def RECIPES():
    return default_config(), robust_config()
