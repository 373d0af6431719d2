"""Quadruped recipes: `quad` from scratch (walking, then coming down from every bipedal tilt,
then taking over mid-stride from recorded hind and front policies), `quad-robust` from the kept
resume state of the flat-ground quad policy, with fallen starts so it learns to get up.  Both end
with the handover starts again, on the mixed ground; quad-robust then runs rehandover and terrain,
each from robust-handover's weights (neither shipped), all-levels from terrain's, shins and fall
from all-levels, fall-368 from all-levels 368's weights, calm, mirror, bumpy, quarter and swing
from fall-368, swingsoup (a fall-368 save and a swing save averaged), takeover, high, mend and
touchdown from the swingsoup's weights, estimate-mix, estimate and firm from touchdown 65, and
firmsoup (firm 34 and touchdown 65 averaged)."""
from __future__ import annotations

from dataclasses import replace

from . import ALL_LEVELS_START, ROBUST_GROUND, EnvStage, PPOStage, Recipe, Stage

HANDOVER = ("checkpoints/front.pt", "checkpoints/hind.pt")
COMEDOWN_ENV = dict(reset_shares=(0.5, 0.4, 0.1), biped_tilt=(0.8, 1.0))
ROBUST_ENV = EnvStage(**ROBUST_GROUND, reset_shares=(0.4, 0.3, 0.3), biped_tilt=(0.3, 1.0),
                      fallen_tilt=(0.5, 1.0), righting=2.0)
ROBUST_PPO = PPOStage(learning_rate=1e-4)
# quad-robust's robust stage as it ran (its resume state: checkpoints/train/quad-robust)
ROBUST_ITERATIONS = 629
# The robust stage never met the front policy's states, and quad-robust could not take over from
# it (docs/decisions.md, "Handover on the mixed ground"): its starts again, on the robust ground.
ROBUST_HANDOVER = Stage("robust-handover", 300, env=replace(ROBUST_ENV, reset_shares=(0.3, 0.4, 0.3),
                                                     handover_from=HANDOVER, bank_share=0.8), ppo=ROBUST_PPO)
# The handover again on banks that keep the recorded targets, from the three bipedal files the app
# offers, with twice the banked starts and the fallen share kept (docs/decisions.md, "Banked starts
# keep the recorded targets"); not shipped yet, its resume state: checkpoints/train/quad-robust-rehandover.
REHANDOVER = Stage("rehandover", 300, env=replace(ROBUST_HANDOVER.env, reset_shares=(0.1, 0.6, 0.3), bank_share=1.0,
                                                  handover_from=(*HANDOVER, "checkpoints/hind-robust.pt")),
                   ppo=ROBUST_PPO)
# The handover stage's starts and shares on banks with targets, with late falls keeping the level so
# the curriculum climbs (docs/decisions.md, "Late falls keep the curriculum level"); from the kept
# robust-handover state that made quad.pt, in fp32 as that state was made: fine-tuned in bf16 its
# forward tracking drifted (docs/decisions.md, "... fine-tunes in fp32").  Not shipped yet; its
# resume state: checkpoints/train/quad-robust-terrain.
TERRAIN = Stage("terrain", 700, init="checkpoints/train/quad-robust-handover/model_300.pt",
                env=replace(REHANDOVER.env, reset_shares=ROBUST_HANDOVER.env.reset_shares,
                            bank_share=ROBUST_HANDOVER.env.bank_share, curriculum_keep_after=0.5),
                ppo=replace(ROBUST_PPO, precision="fp32"))
# The terrain stage's curriculum climbed half a level per 100 iterations, far below the paper's
# slope20 and uneven8: here envs start on every level, episodes are 10 s (twice the level moves per
# sample), and a quarter of the envs train without added joint damping, as the suites' robot runs.
# From the terrain stage's model_200 (its best check).  quad.pt was this stage at 368 until fall-368;
# its resume state, checkpoints/train/quad-robust-all-levels, has run on to 630.
ALL_LEVELS_ITERATIONS = 368
ALL_LEVELS = Stage("all-levels", ALL_LEVELS_ITERATIONS, init="checkpoints/train/quad-robust-terrain/model_200.pt",
                   env=replace(TERRAIN.env, **ALL_LEVELS_START, randomization="wide-undamped"),
                   ppo=TERRAIN.ppo)
# On uneven8 most of the quad's falls are a front calf on a bump (docs/decisions.md, "Shin
# clearance"): the all-levels stage with the shin penalty, from its state at 630.  Not shipped:
# after 202 iterations uneven8 was below its init's; resume state checkpoints/train/quad-robust-shins.
SHINS = Stage("shins", 400, init="checkpoints/train/quad-robust-all-levels/model_630.pt",
              env=replace(ALL_LEVELS.env, shin_clearance=2.0), ppo=ALL_LEVELS.ppo)
# The hind fall stage's penalty on the step an episode ends in a fall (rewards.termination) slowed
# its walk and cut its falls on the bumps (learn/recipes/hind.py); the quad walks faster than
# its command and falls on them too.  The all-levels stage with that penalty, from its state at 630.
# Not shipped; its resume state, checkpoints/train/quad-robust-fall, stopped at 128, with model_67
# kept (docs/decisions.md, "The fall penalty on the quad").
FALL = Stage("fall", 400, init="checkpoints/train/quad-robust-all-levels/model_630.pt",
             env=replace(ALL_LEVELS.env, fall_penalty=5.0), ppo=ALL_LEVELS.ppo)
# The fall stage's tracking failed its survival bar because its init, all-levels 630, already had:
# all-levels 368, the quad.pt before, still tracks.  That run kept only its state at 630, so the
# fall-368 stage takes 368's actor from a kept copy of that file (checkpoints/base/
# quad-all-levels-368.pt, which shipping never overwrites) and the critic from 630, the nearest
# value function of that run; a shipped file keeps no action std, so the stage sets the one that
# run logged near 368.  quad.pt was this stage at 63 until touchdown; its resume state,
# checkpoints/train/quad-robust-fall-368, stopped at 135, with model_63 kept (docs/decisions.md,
# "quad.pt from quad.pt's own weights with the fall penalty").
FALL_368 = Stage("fall-368", 400, init="checkpoints/base/quad-all-levels-368.pt",
                 critic_init="checkpoints/train/quad-robust-all-levels/model_630.pt", env=FALL.env,
                 ppo=replace(FALL.ppo, action_std=0.93))
# fall-368's action std rose from 0.93 past 1.0 as its walk slowed: the suites run the mean action,
# and the policy was learning to hold up under noise it never meets there.  The calm stage is
# fall-368 with the std's ceiling falling from 0.7 to 0.4, from its state at 63.  Not shipped: the
# walk sped up and fell more on the bumps; its resume state, checkpoints/train/quad-robust-calm,
# stopped at 92 (docs/decisions.md, "The calm and grip stages").
CALM = Stage("calm", 300, init="checkpoints/train/quad-robust-fall-368/model_63.pt", env=FALL_368.env,
             ppo=replace(FALL_368.ppo, action_std=0.7, action_std_final=0.4))
# quad.pt's falls on 8 cm bumps are a calf touching first, three in four on one diagonal (FL and
# RR), and no quad stage trained with the mirror loss the bipedal fine-tunes use: the mirror
# stage is fall-368 with it, from its state at 63.  Not shipped: the gait turned symmetric but
# uneven8 stayed at or below 63's; its resume state, checkpoints/train/quad-robust-mirror, stopped
# at 90 (docs/decisions.md, "The mirror stage").
MIRROR = Stage("mirror", 300, init="checkpoints/train/quad-robust-fall-368/model_63.pt", env=FALL_368.env,
               ppo=replace(FALL_368.ppo, action_std=None, mirror=0.1))
# Every quad save that held more of the 8 cm bumps walked slower on flat ground too, past the
# survival bar's forward RMSE (docs/decisions.md, "The mirror stage"); the hind bumpy stage showed
# that a lower tracking weight on the uneven tiles slows the walk there (learn/recipes/hind.py).
# The bumpy stage is fall-368 with half the linear tracking weight on the uneven tiles, from its
# state at 63.  Not shipped: the walk on the bumps did not slow, uneven8 fell and forward
# tracking too; its resume state, checkpoints/train/quad-robust-bumpy, stopped at 34
# (docs/decisions.md, "The quad bumpy and quarter stages").
BUMPY = Stage("bumpy", 300, init="checkpoints/train/quad-robust-fall-368/model_63.pt",
              env=replace(FALL_368.env, uneven_tracking=0.5), ppo=replace(FALL_368.ppo, action_std=None))
# At half the weight the hind walk on the bumps sped up too, and at a quarter it held slow, which
# averaged with its init made hind-robust.pt (learn/recipes/hind.py, the soup stage): the quarter
# stage is bumpy at a quarter, from fall-368 63, to find a slow walk on the bumps to average with
# 63.  Not shipped: the walk on the bumps did not slow and uneven8 fell; its resume state,
# checkpoints/train/quad-robust-quarter, stopped at 57 (docs/decisions.md, "The quad bumpy and
# quarter stages").
QUARTER = Stage("quarter", 300, init=BUMPY.init, env=replace(BUMPY.env, uneven_tracking=0.25), ppo=BUMPY.ppo)
# quad.pt's falls on 8 cm bumps begin at a calf, a swinging foot caught on a bump, and no quad
# stage has paid for swing height: the swing stage is fall-368 with the swing-height penalty
# (rewards.swing_height) at half the hind swing stage's weight, from its state at 63.  Not
# shipped: the walk sped up and uneven8 stayed under 63's; its resume state,
# checkpoints/train/quad-robust-swing, stopped at 185 (docs/decisions.md, "The quad swing stage").
SWING = Stage("swing", 300, init=BUMPY.init, env=replace(FALL_368.env, swing_height=4.0), ppo=BUMPY.ppo)
# fall-368 130 held the 8 cm bumps best of the quad saves and walked too slowly on flat ground;
# swing 74 tracked best and fell on the bumps: the swingsoup stage is 130's weights with 0.15 of
# swing 74's, with no training.  Not shipped: uneven8 0.972 on seed 0, over quad.pt's but under
# its bar, and front->quad falls under the switch bar (docs/decisions.md, "The quad swingsoup").
SWINGSOUP = Stage("swingsoup", 0, init="checkpoints/train/quad-robust-fall-368/model_130.pt",
                  average=("checkpoints/train/quad-robust-swing/model_74.pt",), average_share=0.15,
                  env=FALL_368.env, ppo=BUMPY.ppo)
# The swingsoup's slow walk took over from the front stance less surely than quad.pt; in fall-368's
# starts a sixth of the envs begin in a recorded front stance.  The takeover stage trains the
# swingsoup's weights with the rehandover stage's shares, every bipedal start drawn from the bank
# of the three bipedal files (half of it front), so three in ten envs begin in a front stance.
# Not shipped: front->quad rose by 14 iterations, but uneven8 fell and the walk slowed to a near
# stand; its resume state, checkpoints/train/quad-robust-takeover, stopped at 314
# (docs/decisions.md, "The quad takeover and high stages").
TAKEOVER = Stage("takeover", 400, init=SWINGSOUP.init, average=SWINGSOUP.average, average_share=SWINGSOUP.average_share,
                 env=replace(FALL_368.env, reset_shares=REHANDOVER.env.reset_shares, bank_share=1.0),
                 ppo=BUMPY.ppo)
# On uneven8 the swingsoup's falls begin where the calf capsule ends, just above a foot landing on
# a bump's face, and 8 cm is the uneven tiles' top level, where envs that pass are sent back to a
# random level.  The high stage is fall-368's env with uneven tiles of 4-10 cm (the hind high
# stage's), so 8 cm is a middle level, from the swingsoup's weights.  Not shipped: the walk
# slowed and uneven8 fell as in the takeover stage; its resume state,
# checkpoints/train/quad-robust-high, stopped at 159 (docs/decisions.md, "The quad takeover and
# high stages").
HIGH = Stage("high", 400, init=SWINGSOUP.init, average=SWINGSOUP.average, average_share=SWINGSOUP.average_share,
             env=replace(FALL_368.env, uneven_cm=(4.0, 10.0)), ppo=BUMPY.ppo)
# In both runs from the swingsoup front->quad rose within 15 iterations (fall-368 130 itself took
# over in 0.92 on seed 1), and the bumps were lost later, as the action std rose.  The mend stage is
# fall-368 from the swingsoup's weights at a fixed learning rate of a third of the adaptive one's
# usual, to take the first step and not the rest.  Not shipped: front->quad rose, but the walk on
# flat ground slowed past the survival bar's forward RMSE at every save; its resume state,
# checkpoints/train/quad-robust-mend, stopped at 51 (docs/decisions.md, "The quad mend stage").
MEND = Stage("mend", 100, init=SWINGSOUP.init, average=SWINGSOUP.average, average_share=SWINGSOUP.average_share,
             env=FALL_368.env, ppo=replace(BUMPY.ppo, learning_rate=3e-5, schedule="fixed"))
# The swingsoup's falls on the bumps begin at the calf just above a foot that lands on a bump's
# face (docs/decisions.md, "The quad takeover and high stages"): the touchdown stage is fall-368's
# env with the touchdown-speed penalty (rewards.touchdown_speed), so feet come down from above and
# not while still swinging forward, from the swingsoup's weights.  At weight 2.0 its first
# iterations paid three times the linear tracking reward for it; at 0.5 it weighs about as the
# fall penalty does.  Save 65 was quad.pt for an hour and is 0.8 of quad.pt's weights now (firmsoup);
# its resume state, checkpoints/train/quad-robust-touchdown, stopped at 97, with model_65 kept
# (docs/decisions.md, "The quad touchdown stage", "quad.pt is touchdown 65").
TOUCHDOWN = Stage("touchdown", 300, init=SWINGSOUP.init, average=SWINGSOUP.average,
                  average_share=SWINGSOUP.average_share, env=replace(FALL_368.env, touchdown_speed=0.5), ppo=BUMPY.ppo)
# Touchdown 65's estimator guesses the sideways speed on flat ground a third worse than quad.pt's
# before it (docs/decisions.md, "The quad touchdown stage"): the estimate-mix stage is the touchdown
# stage from its save 65 with the estimator's loss weighted nine times the policy's (beta 0.9) at a
# fixed learning rate.  Not shipped: by 12 iterations the walk had slowed past the survival bar's
# forward RMSE; the estimate stage trains the estimator alone (beta 1: the actor and critic get no
# gradient), from 65 too.  Not shipped: the estimator's error on flat ground rose.  Neither run's
# state was kept (docs/decisions.md, "The quad estimate stages").
TOUCHDOWN_65 = "checkpoints/train/quad-robust-touchdown/model_65.pt"
ESTIMATE_MIX = Stage("estimate-mix", 100, init=TOUCHDOWN_65, env=TOUCHDOWN.env,
                     ppo=replace(TOUCHDOWN.ppo, beta=0.9, learning_rate=2e-5, schedule="fixed"))
ESTIMATE = Stage("estimate", 100, init=TOUCHDOWN_65, env=TOUCHDOWN.env,
                 ppo=replace(TOUCHDOWN.ppo, beta=1.0, learning_rate=1e-4, schedule="fixed"))
# Touchdown at 0.5 kept the walk's speed for 70 iterations, and its save 65 holds the bumps best of
# the quad saves, still under uneven8's bar: the firm stage is the touchdown stage at twice the
# weight (at 2.0 it paid three times the tracking reward), from touchdown 65.  Not shipped: save
# 34 held the bumps best and walked too slowly on flat ground; its resume state,
# checkpoints/train/quad-robust-firm, keeps model_34 (docs/decisions.md, "The quad firm stage").
FIRM = Stage("firm", 300, init=TOUCHDOWN_65, env=replace(TOUCHDOWN.env, touchdown_speed=1.0), ppo=TOUCHDOWN.ppo)
# firm 34's weights with 0.8 of touchdown 65's, with no training, as the swingsoup was made: the
# slow walk that holds the bumps and the one that tracks and gets up (firm 34 got up less often).
# quad.pt is this stage (docs/decisions.md, "The quad firm stage", "quad.pt is the firmsoup").
FIRMSOUP = Stage("firmsoup", 0, init="checkpoints/train/quad-robust-firm/model_34.pt", average=(TOUCHDOWN_65,),
                 average_share=0.8, env=FIRM.env, ppo=FIRM.ppo)
# The estimate stage learned CoM-CoP targets that the stale subtree masses had made wrong by up to
# metres (docs/decisions.md, "The CoM sensor under randomised masses"): the recalibrate stage is
# the estimate stage with them right, from the firmsoup's weights.
RECALIBRATE = Stage("recalibrate", 100, init=FIRMSOUP.init, average=FIRMSOUP.average,
                    average_share=FIRMSOUP.average_share, env=FIRM.env, ppo=ESTIMATE.ppo)
# Not shipped: with right estimates the firmsoup's actor, trained on the wrong ones, walked the bumps
# and tracked worse (docs/decisions.md, "The quad recalibrate stage"); its save 49 is kept in
# checkpoints/train/quad-robust-recalibrate.  The readapt stage trains actor and estimator together
# from that save, the firm stage's env and PPO, with the CoM-CoP rewards and targets right.  Not
# shipped: its saves, and their averages, walk the bumps well only as slowly as firm 34 did, or track
# and fall on them; none beats the firmsoup on both.  Resume state checkpoints/train/quad-robust-readapt
# at 300, with 75 and 112 kept (docs/decisions.md, "The quad readapt stage").
RECALIBRATE_49 = "checkpoints/train/quad-robust-recalibrate/model_49.pt"
READAPT = Stage("readapt", 300, init=RECALIBRATE_49, env=FIRM.env, ppo=FIRM.ppo)
# The readapt stage ran on the firm stage's touchdown penalty, under which firm 34 had slowed; the
# retouch stage is the touchdown stage's env and PPO (the penalty at 0.5, under which touchdown 65
# was trained) from readapt 75, the save that kept the pace.  Not shipped: stopped at 224, it slowed
# as readapt had and did not hold the bumps better; no state kept (docs/decisions.md, "The quad
# readapt stage").
READAPT_75 = "checkpoints/train/quad-robust-readapt/model_75.pt"
RETOUCH = Stage("retouch", 300, init=READAPT_75, env=TOUCHDOWN.env, ppo=TOUCHDOWN.ppo)
ROBUST_THEN = (ROBUST_HANDOVER, REHANDOVER, TERRAIN, ALL_LEVELS, SHINS, FALL, FALL_368, CALM, MIRROR, BUMPY,
               QUARTER, SWING, SWINGSOUP, TAKEOVER, HIGH, MEND, TOUCHDOWN, ESTIMATE_MIX, ESTIMATE,
               FIRM, FIRMSOUP, RECALIBRATE, READAPT, RETOUCH)


def default_config() -> Recipe:
    return Recipe("quad", "quad", (
        Stage("walk", 1000, init="fresh", ppo=PPOStage()),
        Stage("comedown", 500, env=EnvStage(**COMEDOWN_ENV), ppo=PPOStage(learning_rate=1e-4)),
        Stage("handover", 300, env=EnvStage(handover_from=HANDOVER, bank_share=0.8, **COMEDOWN_ENV),
              ppo=PPOStage(learning_rate=1e-4)),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
        ROBUST_HANDOVER,
    ))
