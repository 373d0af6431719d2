"""Hind-leg recipes.  `hind`: from scratch, flat ground first, then getting up, then the robust
stage on the mixed ground with wide randomisation, then a refine stage with less action noise.
`hind-robust`: the robust and refine stages, from
the kept resume state of the flat-ground hind policy (checkpoints/base/hind-flat.pt, the weights
of the hind.pt shipped before the robust recipes; a kept copy, so shipping a new hind.pt does not
change what this recipe starts from)."""
from __future__ import annotations

from dataclasses import replace

from . import FINETUNE_PPO, ROBUST_GROUND, EnvStage, Recipe, Stage

# Getting up and standing are practised every episode: a share of the starts are fallen poses,
# with the righting shaping (rewards.roll_potential) and the mirror loss that taught hind.pt to
# get up (docs/decisions.md).
GETUP_ENV = dict(reset_shares=(0.3, 0.4, 0.3), fallen_tilt=(0.5, 1.0), righting=4.0)
ROBUST_ENV = EnvStage(**ROBUST_GROUND, **GETUP_ENV)
ROBUST_PPO = FINETUNE_PPO
# hind-robust's robust stage as it ran (its resume state: checkpoints/train/hind-robust)
ROBUST_ITERATIONS = 1220
# Refine: the robust stage's action noise grew while its curriculum stalled, so the noise is cut
# and the entropy bonus lowered; more starts on four legs, where most uneven-ground falls began
# (docs/decisions.md, "Refine stage for the robust hind policy").
REFINE = Stage("refine", 1500, env=replace(ROBUST_ENV, reset_shares=(0.45, 0.35, 0.2)),
               ppo=replace(FINETUNE_PPO, entropy_coef=0.001, action_std=0.3))
ROBUST_THEN = (REFINE,)


def default_config() -> Recipe:
    return Recipe("hind", "hind", (
        Stage("flat", 1500, init="fresh"),
        Stage("getup", 1500, env=EnvStage(**GETUP_ENV), ppo=FINETUNE_PPO),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
        REFINE,
    ))
