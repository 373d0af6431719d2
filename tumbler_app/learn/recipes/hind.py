"""Hind-leg recipes.  `hind`: from scratch, flat ground first, then getting up, then the robust
stage on the mixed ground with wide randomisation, then the rear-up stage on the same ground.
`hind-robust`: the robust and rear-up stages, then all-levels, shins, rise, stride, switch,
bumps, clearance, tiles, taller, swing, lift, long, fall, heavy, gains, settle, still, grip,
resettle, high, plateau, broad, nudge, bumpy, flatter, half, soup (the settle and bumpy states
averaged), rebumpy, resoup (the soup and rebumpy averaged), sturdy, ancestor (a share of
hind.pt's weights mixed in), soft and softsoup (the ancestor and soft saves averaged), slip,
footing, footbumpy, feel (the estimator also guessing the floor friction), careful, cone, steady
and steadysoup (the softsoup and a steady save averaged; shipped), from
the kept resume state of the flat-ground hind policy
(checkpoints/base/hind-flat.pt, the weights of the hind.pt shipped before the robust recipes; a
kept copy, so shipping a new hind.pt does not change what this recipe starts from)."""
from __future__ import annotations

from dataclasses import replace

from ...sim.modes import COMMAND_RANGES
from . import ALL_LEVELS_START, FINETUNE_PPO, ROBUST_GROUND, EnvStage, Recipe, Stage

# Getting up and standing are practised every episode: a share of the starts are fallen poses,
# with the righting shaping (rewards.roll_potential) and the mirror loss that taught hind.pt to
# get up (docs/decisions.md).
GETUP_ENV = dict(reset_shares=(0.3, 0.4, 0.3), fallen_tilt=(0.5, 1.0), righting=4.0)
ROBUST_ENV = EnvStage(**ROBUST_GROUND, **GETUP_ENV)
ROBUST_PPO = FINETUNE_PPO
# the robust stage plateaued here (checkpoints/train/hind-robust); most of its falls on uneven
# ground came in the rear-up from four legs, which only its 0.3 share of quad starts practised
ROBUST_ITERATIONS = 1219
# so the rear-up stage starts most episodes on four legs, with episodes half as long (twice the
# rear-ups per sample) and the curriculum starting up to 4 cm bumps, keeping some fallen starts so
# getting up is not forgotten
REARUP_ENV = replace(ROBUST_ENV, reset_shares=(0.6, 0.25, 0.15), episode_s=10.0, curriculum_init_level=4)
# hind-robust.pt was this stage at 599 until the rise stage (checkpoints/train/hind-robust-rearup ran on)
REARUP_ITERATIONS = 599
# The rear-up stage's curriculum sat at levels 4.3-5.0 for 1300 iterations; as the quad's
# all-levels stage (recipes/quad.py), envs start on every level, in fp32, from the rear-up state at
# 913, its last save before `precision auto` turned to bf16.  Not shipped; in progress.
ALL_LEVELS = Stage("all-levels", 1000, init="checkpoints/train/hind-robust-rearup/model_913.pt",
                   env=replace(REARUP_ENV, **ALL_LEVELS_START), ppo=replace(ROBUST_PPO, precision="fp32"))
# Most falls left on bumps and inclines are a rear shin touching the ground beside a planted foot
# (docs/decisions.md, "Shin clearance"): the all-levels stage with a penalty on shins near the
# ground, from the all-levels state at 308; its resume state, checkpoints/train/hind-robust-shins,
# stopped at 616, where the rise stage starts.
SHINS = Stage("shins", 800, init="checkpoints/train/hind-robust-all-levels/model_308.pt",
              env=replace(ALL_LEVELS.env, shin_clearance=2.0), ppo=ALL_LEVELS.ppo)
# The shins stage's falls on the incline and the bumps mostly come in the rear-up from four legs,
# which its ground gave few chances at: about one env in eighteen is on a slope of 18-20 deg.  The
# rise stage rears up twice as often (5 s episodes, three in four starts on four legs) and puts
# three times the envs on the uneven and slope tiles (MIXED.types order), from the shins state at
# 616.  hind-robust.pt was this stage at 617 until the stride stage; its resume state,
# checkpoints/train/hind-robust-rise, stopped at 706 (docs/decisions.md, "More rear-ups").
RISE = Stage("rise", 1000, init="checkpoints/train/hind-robust-shins/model_616.pt",
             env=replace(SHINS.env, reset_shares=(0.75, 0.1, 0.15), episode_s=5.0, tile_weights=(1, 1, 3, 3, 3, 1)),
             ppo=SHINS.ppo)
# hind-robust.pt falls on 8 cm bumps mostly while walking, and the faster it is told to walk the
# more: 0.8 m/s, the paper's command, is the edge of the hind command range (sim/modes.py), where
# few envs train.  The stride stage trains vx up to 1 m/s, the authors' range, with one more share
# of uneven tiles, from the rise state at 617.  hind-robust.pt was this stage at 625 until the
# tiles stage; its resume state, checkpoints/train/hind-robust-stride, stopped at 892
# (docs/decisions.md, "Faster on the bumps", "The stride stage run on").
STRIDE = Stage("stride", 1000, init="checkpoints/train/hind-robust-rise/model_617.pt",
               env=replace(RISE.env, tile_weights=(1, 1, 4, 3, 3, 1),
                           command_range=((-1.0, 1.0), *COMMAND_RANGES["hind"][1:])),
               ppo=RISE.ppo)
# The quad->hind switch fails mostly in the rear-up from the quad policy's own stance, walking or
# not (docs/decisions.md, "Faster on the bumps"), which the hind runs never start from: the switch
# stage starts half its four-leg episodes from recorded quad.pt states (sim/start_bank.py), from
# the stride state at 625, with the quad.pt it ran with (kept as checkpoints/base/
# quad-all-levels-368.pt).  Not shipped; its resume state, checkpoints/train/hind-robust-switch,
# stopped at 170.
SWITCH = Stage("switch", 500, init="checkpoints/train/hind-robust-stride/model_625.pt",
               env=replace(STRIDE.env, handover_from=("checkpoints/base/quad-all-levels-368.pt",),
                           bank_share=0.5), ppo=STRIDE.ppo)
# hind-robust.pt's falls on 8 cm bumps are nearly all a rear calf touching first, and the stride
# stage's uneven curriculum stopped rising (docs/decisions.md, "The stride stage run on"): the bumps
# stage puts twice the envs on the uneven tiles and one more share uphill, and doubles the
# shin-clearance weight, from the stride state at 625.  Not shipped; its resume state,
# checkpoints/train/hind-robust-bumps, stopped at 640 (docs/decisions.md, "The bumps stage").
BUMPS = Stage("bumps", 1000, init="checkpoints/train/hind-robust-stride/model_625.pt",
              env=replace(STRIDE.env, tile_weights=(1, 1, 8, 4, 3, 1), shin_clearance=4.0), ppo=STRIDE.ppo)
# The bumps stage changed its tiles and its shin weight at once; the clearance stage keeps the
# stride stage's tiles with the bumps stage's shin weight, from the stride state at 625, to tell
# the two apart.  Not shipped; its resume state, checkpoints/train/hind-robust-clearance, stopped at
# 155 (docs/decisions.md, "The bumps stage").
CLEARANCE = Stage("clearance", 1000, init="checkpoints/train/hind-robust-stride/model_625.pt",
                  env=replace(STRIDE.env, shin_clearance=BUMPS.env.shin_clearance), ppo=STRIDE.ppo)
# The other half of that split: the bumps stage's tiles with the stride stage's shin weight, from
# the stride state at 625.  hind-robust.pt was this stage at 778 until the fall stage; its resume
# state, checkpoints/train/hind-robust-tiles, stopped there, with model_700 kept (docs/decisions.md,
# "The tiles stage").
TILES = Stage("tiles", 1000, init="checkpoints/train/hind-robust-stride/model_625.pt",
              env=replace(STRIDE.env, tile_weights=BUMPS.env.tile_weights), ppo=STRIDE.ppo)
# The tiles stage's uneven tiles stopped being hard: their curriculum level sat near where envs
# that pass every episode settle, and 8 cm, the paper's uneven8, is only the top level.  The taller
# stage runs the uneven tiles from 1 to 12 cm, so 8 cm is a middle level, from the tiles state at
# 778.  Not shipped; its run was lost with its machine, so it has no resume state
# (docs/decisions.md, "The taller stage").
TALLER = Stage("taller", 1000, init="checkpoints/train/hind-robust-tiles/model_778.pt",
               env=replace(TILES.env, uneven_cm=(1.0, 12.0)), ppo=TILES.ppo)
# hind-robust.pt's falls on the bumps begin at a rear calf, and its swinging feet stay low for 8 cm
# bumps on a blind robot: the swing stage adds the swing-height penalty (rewards.swing_height) on
# the tiles stage's ground, from the tiles state at 778.  Not shipped; its resume state,
# checkpoints/train/hind-robust-swing, stopped at 358, with model_102 kept (docs/decisions.md,
# "The swing stage").
SWING = Stage("swing", 1000, init="checkpoints/train/hind-robust-tiles/model_778.pt",
              env=replace(TILES.env, swing_height=8.0), ppo=TILES.ppo)
# The swing stage lost slope20 as its walk sped up: the lift stage halves the swing-height weight
# and puts twice the envs uphill, from the tiles state at 778.  Not shipped; its resume state,
# checkpoints/train/hind-robust-lift, stopped at 207 (docs/decisions.md, "The lift, long and fall
# stages").
LIFT = Stage("lift", 1000, init="checkpoints/train/hind-robust-tiles/model_778.pt",
             env=replace(TILES.env, swing_height=4.0, tile_weights=(1, 1, 8, 8, 3, 1)), ppo=TILES.ppo)
# Since the rise stage episodes last 5 s, and an env that stands through one moves a level up: the
# suite walks 17 s at 0.8 m/s, and the uneven tiles' levels sit where envs that pass every episode
# settle.  The long stage is the tiles stage with 10 s episodes, from the tiles state at 778.  Not
# shipped; its resume state, checkpoints/train/hind-robust-long, stopped at 110 (docs/decisions.md,
# "The lift, long and fall stages").
LONG = Stage("long", 1000, init="checkpoints/train/hind-robust-tiles/model_778.pt",
             env=replace(TILES.env, episode_s=10.0), ppo=TILES.ppo)
# Every stage from tiles 778 walked faster and fell more on the bumps: with rewards clipped at 0 a
# fall costs only the reward it stops, about 2 s of it at gamma 0.99, while the suite counts every
# fall in 17 s.  The fall stage is the long stage with a penalty on the step an episode ends in a
# fall (rewards.termination), from the tiles state at 778.  hind-robust.pt was this stage at 176
# until the settle stage; its resume state, checkpoints/train/hind-robust-fall, stopped at 398, with
# model_176 kept (docs/decisions.md, "The lift, long and fall stages", "The fall stage shipped").
FALL = Stage("fall", 1000, init="checkpoints/train/hind-robust-tiles/model_778.pt",
             env=replace(LONG.env, fall_penalty=5.0), ppo=TILES.ppo)
# The fall stage's walk sped up again after its save at 176, falling more on the bumps
# (docs/decisions.md, "The fall stage shipped"): the heavy stage doubles the penalty,
# from the fall state at 176.  Not shipped; its resume state,
# checkpoints/train/hind-robust-heavy, stopped at 167 (docs/decisions.md, "The heavy stage").
HEAVY = Stage("heavy", 1000, init="checkpoints/train/hind-robust-fall/model_176.pt",
              env=replace(FALL.env, fall_penalty=10.0), ppo=FALL.ppo)
# Fall 176 falls under the robustness suite's Kd x0.5, a robot whose every Kd is halved, which the
# wide ranges' per-joint draw never makes (sim/randomization.py): the gains stage is the fall
# stage with the Kp and Kd factors drawn per robot, from the fall state at 176.  Not shipped;
# its resume state, checkpoints/train/hind-robust-gains, stopped at 201 (docs/decisions.md, "The
# gains stage").
GAINS = Stage("gains", 1000, init="checkpoints/train/hind-robust-fall/model_176.pt",
              env=replace(FALL.env, randomization="wide-robot-gains"), ppo=FALL.ppo)
# A quarter of fall 176's falls on 8 cm bumps come before the command, in the rear-up and the
# 3 s stand that the suites and the app begin with; training draws a walking command from the
# first step, so standing still on the bumps is rare (docs/decisions.md, "The heavy stage").  The
# settle stage is the fall stage with half its episodes told to stand for those 3 s first, from
# the fall state at 176.  hind-robust.pt was this stage at 148 until the soup stage; its resume
# state, checkpoints/train/hind-robust-settle, stopped at 158, with model_148 kept
# (docs/decisions.md, "The settle stage").
SETTLE = Stage("settle", 1000, init="checkpoints/train/hind-robust-fall/model_176.pt",
               env=replace(FALL.env, still_start=0.5), ppo=FALL.ppo)
# Run on, the settle stage's walk sped up again and it lost the bumps (docs/decisions.md, "The
# settle stage"): an episode told to stand earns nothing for speed, so the still stage tells three
# in four to stand first, from the settle state at 148, with another seed.  Not shipped; its resume
# state, checkpoints/train/hind-robust-still, stopped at 130 (docs/decisions.md, "The still stage").
STILL = Stage("still", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
              env=replace(SETTLE.env, still_start=0.75), ppo=SETTLE.ppo, seed=1)
# hind-robust.pt falls most on the robustness suite's slippery floor (friction 0.25), which the
# wide ranges draw for one robot in twenty: the grip stage is the settle stage with three in ten
# floors drawn from the bottom of the range (sim/randomization.py WIDE_SLIPPERY), from the settle
# state at 148.  Not shipped; its resume state, checkpoints/train/hind-robust-grip, stopped at 104
# (docs/decisions.md, "The calm and grip stages").
GRIP = Stage("grip", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
             env=replace(SETTLE.env, randomization="wide-slippery"), ppo=SETTLE.ppo)
# Every run from settle 148 (still, grip) swung between a fast and a slow walk within 30
# iterations, the bumps lost in the fast phases (docs/decisions.md, "The still stage"): the
# resettle stage is the settle stage again from its state at 148, with another seed, to be saved
# often and picked among on a seed the bars do not use.  Not shipped: no save came near 148; its
# resume state, checkpoints/train/hind-robust-resettle, stopped at 180 (docs/decisions.md, "The
# resettle stage").
RESETTLE = Stage("resettle", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
                 env=SETTLE.env, ppo=SETTLE.ppo, seed=2)
# In every run from settle 148 the objective's gradient pointed to a faster walk: on the uneven
# tiles the curriculum keeps most envs near 5 cm, where a fast walk rarely falls, and 8 cm, the
# paper's uneven8, is only the top level.  The high stage is the settle stage with uneven tiles of
# 4-10 cm, so 8 cm is a middle level, from the settle state at 148.  Not shipped: flat-ground
# survival fell and the walk sped up by 108; its resume state, checkpoints/train/hind-robust-high,
# stopped at 110 (docs/decisions.md, "The high stage").
HIGH = Stage("high", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
             env=replace(SETTLE.env, uneven_cm=(4.0, 10.0)), ppo=SETTLE.ppo)
# The high stage held the slow walk on the bumps for 40 iterations but lost flat-ground survival,
# with one env in eighteen on flat tiles and none on bumps under 4 cm (docs/decisions.md, "The high
# stage"): the plateau stage is the high stage with four times the flat tiles, from the settle state
# at 148.  Not shipped: the walk sped up by 19 and the bumps were lost; its resume state,
# checkpoints/train/hind-robust-plateau, stopped at 92 (docs/decisions.md, "The plateau stage").
PLATEAU = Stage("plateau", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
                env=replace(HIGH.env, tile_weights=(4, 1, 8, 4, 3, 1)), ppo=SETTLE.ppo)
# Each run from settle 148 sped up its walk on the bumps: at the hind tracking width of 0.1
# (rewards.TRACKING_SIGMA) a slow walk told 0.8 m/s earns a small share of the tracking reward and
# a faster one several times as much.  The broad stage is the settle stage at the authors' width of
# 0.25, where speeding up pays less against a fall, from the settle state at 148.  Not shipped: the
# walk swung fast and slow as before, and forward tracking fell; its resume state,
# checkpoints/train/hind-robust-broad, stopped at 94 (docs/decisions.md, "The broad and nudge stages").
BROAD = Stage("broad", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
              env=replace(SETTLE.env, tracking_sigma=0.25), ppo=SETTLE.ppo)
# A save of the settle, resettle or broad runs a few iterations from 148 already walked the bumps
# differently: the adaptive schedule held the step near 3e-5.  The nudge stage is the settle stage
# at a fixed rate of 1e-5, with another seed, from the settle state at 148, to be saved every
# minute and picked among on a seed the bars do not use.  Not shipped: the first save was already
# worse on the bumps and better on flat ground; its resume state, checkpoints/train/hind-robust-nudge,
# stopped at 38 (docs/decisions.md, "The broad and nudge stages").
NUDGE = Stage("nudge", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt", env=SETTLE.env,
              ppo=replace(SETTLE.ppo, learning_rate=1e-5, schedule="fixed"), seed=3)
# Every save near settle 148 traded the bumps for flat-ground tracking, the gradient of one
# objective for both grounds.  The bumpy stage is the settle stage with the linear tracking weight
# a quarter on the uneven tiles (an env keeps its tile type, and the critic sees it), so that on
# bumps standing pays more than speed and on flat ground tracking still does, from the settle state
# at 148.  Not shipped: slower on the bumps, but the slow walk carried over to flat ground and its
# forward tracking failed the survival bar; its resume state, checkpoints/train/hind-robust-bumpy,
# stopped at 259 (docs/decisions.md, "The bumpy stage").
BUMPY = Stage("bumpy", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
              env=replace(SETTLE.env, uneven_tracking=0.25), ppo=SETTLE.ppo)
# The bumpy stage's slow walk carried over to flat ground, where one env in eighteen trains: the
# flatter stage is the bumpy stage with four times the flat tiles (the plateau stage's weights),
# from the settle state at 148.  Not shipped: fast on the bumps again, and flat survival no better;
# its resume state, checkpoints/train/hind-robust-flatter, stopped at 105 (docs/decisions.md, "The
# flatter stage").
FLATTER = Stage("flatter", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
                env=replace(BUMPY.env, tile_weights=PLATEAU.env.tile_weights), ppo=SETTLE.ppo)
# The bumpy stage held a slow walk on the bumps at a quarter of the tracking weight there, and its
# flat-ground tracking fell: the half stage is the bumpy stage at half, from the settle state at
# 148.  Not shipped: fast on the bumps within 21 iterations; its resume state,
# checkpoints/train/hind-robust-half, stopped at 61 (docs/decisions.md, "The half stage").
HALF = Stage("half", 1000, init="checkpoints/train/hind-robust-settle/model_148.pt",
             env=replace(SETTLE.env, uneven_tracking=0.5), ppo=SETTLE.ppo)
# Every stage from settle 148 traded the bumps for flat-ground tracking or the reverse as it
# trained.  The soup stage averages the weights of 148 and of bumpy 140, a fine-tune of 148, with
# no training (runner.average_with): fine-tunes of one start lie in one basin, and the mean held
# the bumps better than either.  hind-robust.pt was this stage until the resoup stage
# (docs/decisions.md, "The soup stage").
SOUP = Stage("soup", 0, init="checkpoints/train/hind-robust-settle/model_148.pt",
             average=("checkpoints/train/hind-robust-bumpy/model_140.pt",), env=SETTLE.env, ppo=SETTLE.ppo)
# The soup held the bumps better than both its members: the rebumpy stage is the bumpy stage
# from the soup's weights, to find a slower walk on the bumps to average with the soup again.
# Not shipped: its save at 91, kept, held the bumps better than the soup with flat-ground
# tracking inside the bar, but the quad->hind switch fell under its bar; its resume state,
# checkpoints/train/hind-robust-rebumpy, stopped at 107 (docs/decisions.md, "The rebumpy stage").
REBUMPY = Stage("rebumpy", 1000, init="checkpoints/train/hind-robust-soup/model_0.pt", env=BUMPY.env, ppo=BUMPY.ppo)
# Rebumpy 91 held the bumps better than the soup but lost the quad->hind switch: the resoup stage
# averages the soup with it, with no training.  hind-robust.pt was this stage until the ancestor
# stage (docs/decisions.md, "The resoup stage").
RESOUP = Stage("resoup", 0, init="checkpoints/train/hind-robust-soup/model_0.pt",
               average=("checkpoints/train/hind-robust-rebumpy/model_91.pt",), env=SETTLE.env, ppo=SETTLE.ppo)
# The robustness suite's floor friction 0.25 and Kd x0.5 block every hind-robust save, and the grip
# and gains stages each moved one of them a little while losing the bumps: the sturdy stage trains
# on both at once (sim/randomization.py WIDE_STURDY) from the resoup's weights, for saves to average
# back with it.  Not shipped: the walk sped up and lost the bumps, and Kd x0.5 fell; its resume
# state, checkpoints/train/hind-robust-sturdy, stopped at 79 (docs/decisions.md, "The sturdy stage").
STURDY = Stage("sturdy", 1000, init="checkpoints/train/hind-robust-resoup/model_0.pt",
               env=replace(SETTLE.env, randomization="wide-sturdy"), ppo=SETTLE.ppo)
# The resoup falls on the robustness suite's slippery floor and halved Kd, which hind.pt, trained on
# flat ground with narrow randomisation, mostly stands; the two share their first 4737 iterations.
# The ancestor stage mixes a small share of hind.pt's actor (its resume state, hind-flat) into the
# resoup's, with no training; the resoup's critic stays (hind-flat's has fewer privileged inputs).
# hind-robust.pt was this stage until the softsoup stage (docs/decisions.md, "The ancestor stage").
ANCESTOR = Stage("ancestor", 0, init="checkpoints/train/hind-robust-resoup/model_0.pt",
                 average=("checkpoints/base/hind-flat.pt",), average_share=0.1, env=SETTLE.env, ppo=SETTLE.ppo)
# The ancestor's falls under the robustness suite's Kd x0.5 come mostly in the rear-up from four
# legs, on soft servos that the wide per-joint draw never gives a whole robot: the soft stage rears
# up as often as the rise stage (5 s episodes, three in four starts on four legs) with three in ten
# robots' every Kd near halved (sim/randomization.py WIDE_SOFT), from the ancestor's weights, for
# saves to average back with it.  Not shipped itself: its saves stood the soft servos better and the
# slippery floor worse, each differently; its resume state, checkpoints/train/hind-robust-soft,
# stopped at 179, with the softsoup stage's members kept (docs/decisions.md, "The soft stage").
SOFT = Stage("soft", 1000, init="checkpoints/train/hind-robust-ancestor/model_0.pt",
             env=replace(SETTLE.env, randomization="wide-soft", reset_shares=RISE.env.reset_shares,
                         episode_s=RISE.env.episode_s), ppo=SETTLE.ppo)
# The soft stage's best saves stood the soft servos better than the ancestor but fell more on the
# slippery floor, and saves 9 iterations apart differed: the softsoup stage is the ancestor's
# weights half and half with the mean of three soft saves, with no training.  hind-robust.pt was
# this stage until the steadysoup stage (docs/decisions.md, "The soft stage").
SOFTSOUP = Stage("softsoup", 0, init="checkpoints/train/hind-robust-ancestor/model_0.pt",
                 average=tuple(f"checkpoints/train/hind-robust-soft/model_{i}.pt" for i in (55, 73, 127)),
                 average_share=0.5, env=SETTLE.env, ppo=SETTLE.ppo)
# The softsoup's falls on the robustness suite's slippery floor (friction 0.25) come mostly while
# walking: the slip stage is the soft stage's starts on three in ten floors drawn from the bottom
# of the friction range (sim/randomization.py WIDE_SLIPPERY), from the softsoup's weights, for saves
# to average back with it.  Not shipped: the slippery floor stayed near the softsoup's and Kd x0.5
# fell; its resume state, checkpoints/train/hind-robust-slip, stopped at 118 (docs/decisions.md,
# "The slip and footing stages").
SLIP = Stage("slip", 1000, init="checkpoints/train/hind-robust-softsoup/model_0.pt",
             env=replace(SOFT.env, randomization="wide-slippery"), ppo=SETTLE.ppo)
# The slip stage's saves lost the softsoup's soft servos within 19 iterations, as the soft stage's
# had lost the slippery floor: the footing stage is the soft stage's starts with both the soft
# robots and the slippery floors (sim/randomization.py WIDE_FOOTING), from the softsoup's weights,
# for saves to average back with it.  Not shipped: raw saves stood both, but walked fast and lost
# the bumps, and their mixes with the softsoup lost the bumps or the slippery floor; its resume
# state, checkpoints/train/hind-robust-footing, stopped at 56, with model_33 kept (docs/decisions.md,
# "The slip and footing stages").
FOOTING = Stage("footing", 1000, init=SLIP.init, env=replace(SOFT.env, randomization="wide-footing"), ppo=SETTLE.ppo)
# Footing 33 stood both failing robustness conditions but walked the bumps fast and fell there;
# the bumpy stage slowed settle 148's walk on the bumps with a quarter of the tracking weight there.
# The footbumpy stage is the bumpy stage on wide-footing from footing 33.  Not shipped: uneven8
# rose a little and both conditions fell; its resume state, checkpoints/train/hind-robust-footbumpy,
# stopped at 158 (docs/decisions.md, "The slip and footing stages").
FOOTBUMPY = Stage("footbumpy", 1000, init="checkpoints/train/hind-robust-footing/model_33.pt",
                  env=replace(BUMPY.env, randomization="wide-footing"), ppo=SETTLE.ppo)
# In every hind file so far the slippery floor and the bumps pulled against each other, and the actor
# could not tell a slippery floor from a bumpy one: only the critic sees the friction.  The feel
# stage gives the estimator a 7th output, the floor friction, learnt from the history like the
# others and read by the actor (networks.actor_input), from the softsoup's weights with the new
# output and input at zero weight, on the settle stage's ground with wide-footing.  Not shipped: the
# friction guess stayed at the floors' mean (proprioception over 4 frames hardly shows the floor
# before a foot slips), and the walk sped up on the bumps as in footing; its resume state,
# checkpoints/train/hind-robust-feel, stopped at 107 (docs/decisions.md, "The feel stage").
FEEL = Stage("feel", 1000, init=SLIP.init,
             env=replace(SETTLE.env, randomization="wide-footing", estimate_friction=True), ppo=SETTLE.ppo)
# Every stage that sped up on the bumps trained the full tracking weight there, and footbumpy began
# from a save already fast.  The careful stage is the bumpy stage (a quarter of the weight on the
# uneven tiles) on wide-footing from the softsoup's weights, which walk the bumps slowly.  Not
# shipped: the slippery floor fell within 30 iterations; its resume state,
# checkpoints/train/hind-robust-careful, stopped at 68 (docs/decisions.md, "The careful stage").
CAREFUL = Stage("careful", 1000, init=SLIP.init, env=replace(BUMPY.env, randomization="wide-footing"),
                ppo=SETTLE.ppo)
# Every stage trained on slippery floors traded the bumps away, and the softsoup's loaded feet lean
# their force past 0.25 of the normal in a fifth of their steps on the nominal floor, where a floor
# of 0.25 lets them slip.  The cone stage is the settle stage with the friction-demand penalty
# (rewards.friction_demand) on the settle stage's own floors, from the softsoup's weights.  At
# weight 2 and on every step (commit 74f0c7b) the rear-up fell within 15 iterations, so the
# penalty counts only standing in the stance, at weight 1.  Not shipped: the falls just after the
# rear-up rose and the slippery floor fell all the same; its resume state,
# checkpoints/train/hind-robust-cone, stopped at 65 (docs/decisions.md, "The cone stage").
CONE = Stage("cone", 1000, init=SLIP.init, env=replace(SETTLE.env, friction_demand=1.0), ppo=SETTLE.ppo)
# Footing 33 gained on the slippery floor in every cause (falls after the rear-up, after kicks,
# walking) and the careful stage, on 10 s episodes, lost it: the steady stage is the footing stage
# (the soft stage's 5 s episodes, three in four starts on four legs) with the bumpy stage's quarter
# of the tracking weight on the uneven tiles, from the softsoup's weights.  Not shipped itself:
# save 58 passes the robustness suite in every condition, but holds uneven8 at 0.565 on seed 0;
# its resume state, checkpoints/train/hind-robust-steady, stopped at 138, with saves 58 and 110
# kept (docs/decisions.md, "The steady stage", "The steadysoup stage").
STEADY = Stage("steady", 1000, init=SLIP.init, env=replace(FOOTING.env, uneven_tracking=0.25), ppo=SETTLE.ppo)
# Steady's saves stand the slippery floor and the soft servos better than the softsoup and the
# bumps a little worse: the steadysoup stage is the softsoup's weights half and half with steady
# 110's, with no training.  hind-robust.pt is this stage (docs/decisions.md, "The steadysoup stage").
STEADYSOUP = Stage("steadysoup", 0, init=SLIP.init, average=("checkpoints/train/hind-robust-steady/model_110.pt",),
                   env=SETTLE.env, ppo=SETTLE.ppo)
# As quad-robust's recalibrate stage (learn/recipes/quad.py): the estimator alone, on the CoM-CoP
# targets made right, from the steadysoup's weights, on the steady stage's ground and robots.  Not
# shipped: stopped at 32, the old actor fell far more often on right estimates; no state kept
# (docs/decisions.md, "The quad recalibrate stage").
RECALIBRATE = Stage("recalibrate", 100, init=STEADYSOUP.init, average=STEADYSOUP.average, env=STEADY.env,
                    ppo=replace(STEADYSOUP.ppo, beta=1.0, learning_rate=1e-4, schedule="fixed"))
ROBUST_THEN = (Stage("rearup", REARUP_ITERATIONS, env=REARUP_ENV, ppo=ROBUST_PPO), ALL_LEVELS, SHINS, RISE, STRIDE,
               SWITCH, BUMPS, CLEARANCE, TILES, TALLER, SWING, LIFT, LONG, FALL, HEAVY, GAINS, SETTLE,
               STILL, GRIP, RESETTLE, HIGH, PLATEAU, BROAD, NUDGE, BUMPY, FLATTER, HALF, SOUP,
               REBUMPY, RESOUP, STURDY, ANCESTOR, SOFT, SOFTSOUP,
               SLIP, FOOTING, FOOTBUMPY, FEEL, CAREFUL, CONE, STEADY, STEADYSOUP, RECALIBRATE)


def default_config() -> Recipe:
    return Recipe("hind", "hind", (
        Stage("flat", 1500, init="fresh"),
        Stage("getup", 1500, env=EnvStage(**GETUP_ENV), ppo=FINETUNE_PPO),
        Stage("robust", 3000, env=ROBUST_ENV, ppo=ROBUST_PPO),
        Stage("rearup", 600, env=REARUP_ENV, ppo=ROBUST_PPO),
    ))
