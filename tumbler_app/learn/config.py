"""The training configuration: one plain dict in rsl-rl 5.5's layout.

PPO settings are those of the TumblerNet authors' code: clip 0.2, value coef 1 (clipped), entropy
0.01 (lower on two legs, see ENTROPY_COEF), 5 epochs x 4 minibatches, lr 1e-3 with adaptive KL
0.01, gamma 0.99, lambda 0.95, 24 steps/env.
Classes are named as "module:Class" strings so the dict stays JSON-serialisable (run cards).
"""
from __future__ import annotations

from tumbler_app.learn.networks import ACTOR_HIDDEN, CRITIC_HIDDEN, ESTIMATOR_HIDDEN
from tumbler_app.sim.modes import MODE_NAMES

MODES = MODE_NAMES
ABLATIONS = ("none", "vanilla", "no-r3", "no-r5")
LEARNER_ABLATIONS = ("vanilla",)     # handled by the learner; the others are reward sets in the env


def env_ablation(ablation: str) -> str:
    """What the environment should be told: it knows reward ablations only."""
    return "none" if ablation in LEARNER_ABLATIONS else ablation


PRECISIONS = ("auto", "fp32", "bf16")
# learning-rate schedules: rsl-rl's adaptive-KL one, or the stage's rate throughout
SCHEDULES = ("adaptive", "fixed")
# CPU flags of native bfloat16 matmuls; without them torch emulates bf16, about 100x slower than
# fp32 (docs/decisions.md, "Precision follows the CPU")
_BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")


def cpu_has_fast_bf16(cpuinfo: str | None = None) -> bool:
    if cpuinfo is None:
        try:
            cpuinfo = open("/proc/cpuinfo").read()
        except OSError:
            return False
    flags = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[1].split())
    return any(f in flags for f in _BF16_CPU_FLAGS)


def resolve_precision(precision: str, device: str = "cpu") -> str:
    """"auto": bf16 where the hardware runs it natively (AMX / AVX512-BF16 CPUs, bf16 GPUs), else fp32."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose from {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision
    if str(device).startswith("cuda"):
        import torch
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if cpu_has_fast_bf16() else "fp32"

# Entropy bonus.  Departure on two legs: at the authors' 0.01 the action noise did not narrow on a
# robot balancing on two feet (docs/decisions.md, "Lower entropy bonus on two legs").
ENTROPY_COEF = {"quad": 0.01, "hind": 0.003, "front": 0.003}


def train_config(ablation: str = "none", beta: float = 0.5, num_steps_per_env: int = 24,
                 precision: str = "fp32", entropy_coef: float = 0.01, learning_rate: float = 1e-3,
                 mirror_coef: float = 0.0, schedule: str = "adaptive") -> dict:
    use_estimator = ablation != "vanilla"
    actor_groups = ["policy", "history"] if use_estimator else ["policy"]
    return {
        "num_steps_per_env": num_steps_per_env,
        # OnPolicyRunner offers a checkpoint every iteration; TumblerRunner keeps it to wall time.
        "save_interval": 1,
        "init_at_random_ep_len": True,       # spread resets over the episode, as legged_gym does
        "check_for_nan": True,
        "logger": "tensorboard",
        "obs_groups": {
            "actor": actor_groups,
            "critic": ["critic"],
            # Only the estimator loss reads this group; the actor's forward never does.
            "estimator_target": ["estimator_target"],
        },
        "actor": {
            "class_name": "tumbler_app.learn.actor_model:TumblerActorModel",
            "hidden_dims": list(ACTOR_HIDDEN),
            "activation": "elu",
            "estimator_hidden_dims": list(ESTIMATOR_HIDDEN),
            "estimator_activation": "relu",
            "use_estimator": use_estimator,
            "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution", "init_std": 1.0,
                                 "std_type": "scalar"},
        },
        "critic": {
            "class_name": "rsl_rl.models:MLPModel",
            "hidden_dims": list(CRITIC_HIDDEN),
            "activation": "elu",
        },
        "algorithm": {
            "class_name": "tumbler_app.learn.ppo:TumblerPPO",
            "beta": beta,
            "clip_param": 0.2,
            "value_loss_coef": 1.0,
            "use_clipped_value_loss": True,
            "entropy_coef": entropy_coef,
            "num_learning_epochs": 5,
            "num_mini_batches": 4,
            # the start of the adaptive schedule; a fine-tune (--init) starts lower (--learning-rate),
            # or its first updates undo what it resumed for (docs/decisions.md, "Fine-tune learning rate")
            "learning_rate": learning_rate,
            "schedule": schedule,
            "desired_kl": 0.01,
            "gamma": 0.99,
            "lam": 0.95,
            "max_grad_norm": 1.0,
            # bf16: networks under bfloat16 autocast, outputs/weights/optimizer float32 (ppo.py)
            "use_mixed_precision": precision == "bf16",
            # left-right mirror loss (learn/symmetry.py); 0 = off (docs/decisions.md, "Mirror loss")
            "mirror_coef": mirror_coef,
        },
    }
