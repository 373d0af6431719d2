"""The learner: TumblerNet's estimator + actor + critic trained with rsl-rl PPO plus the
estimator regression loss, checkpoint IO with model cards, and TorchScript / ONNX export.

  networks.py    plain torch modules (TumblerNet = estimator + actor head)
  actor_model.py the actor as an rsl-rl model (Gaussian head around TumblerNet's parts)
  ppo.py         PPO with Loss = beta * L_reg + (1 - beta) * L_policy
  config.py      the training configuration, one function returning a dict
  runner.py      OnPolicyRunner with wall-time checkpoints, safe resume and --init
  progress.py    one line per iteration, progress.json / history.jsonl, tensorboard
  curves.py      learning-curve PNG
  checkpoint.py  deploy format, Policy, model cards (weights_only loading everywhere)
  train.py       `tumbler train`;  export.py  `tumbler export`
"""
import os

# rsl-rl imports GitPython, which raises at import time on machines without a git binary.
os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
