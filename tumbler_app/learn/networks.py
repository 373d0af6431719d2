"""TumblerNet's networks as plain torch modules (paper Fig. 8, eqs. 13-16).

  estimator E: history o_t^H (180) -> MLP [256, 128] ReLU -> e_hat (6) = [v_hat (3), c_hat (3)]
  actor pi:    [v_hat, o_t, c_hat] (51) -> MLP [512, 256, 128] ELU -> action mean (12)

An estimator trained with EnvConfig.estimate_friction has a 7th output, the floor friction mu_hat,
which the actor reads last: [v_hat, o_t, c_hat, mu_hat] (52).

`TumblerNet` is the deterministic policy used for deployment and export.  The rsl-rl training
model (`actor_model.TumblerActorModel`) holds the same two submodules under the same names
(`estimator`, `mlp`), so one state dict serves training, deployment and export.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from tumbler_app.sim.observations import ESTIMATE_DIM, FRICTION_INDEX, HISTORY_DIM, OBS_DIM

NUM_ACTIONS = 12
ACTOR_HIDDEN = (512, 256, 128)
CRITIC_HIDDEN = (512, 256, 128)
ESTIMATOR_HIDDEN = (256, 128)
VELOCITY_SLICE = slice(0, 3)      # e_hat[:, 0:3] = body velocity (m/s, base frame)
COM_COP_SLICE = slice(3, 6)       # e_hat[:, 3:6] = CoM - CoP (m, base frame)
FRICTION_SLICE = slice(FRICTION_INDEX, FRICTION_INDEX + 1)   # e_hat[:, 6], where estimated: floor friction

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def build_mlp(in_dim: int, hidden_dims: tuple[int, ...] | list[int], out_dim: int, activation: str) -> nn.Sequential:
    """Linear/activation pairs, linear output.  Layers are numbered like rsl-rl's MLP (0, 1, 2, ...)
    so state dicts of both are interchangeable."""
    act = _ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    dims = [in_dim, *hidden_dims]
    for a, b in zip(dims[:-1], dims[1:]):
        layers += [nn.Linear(a, b), act()]
    layers.append(nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


def build_estimator(history_dim: int = HISTORY_DIM, hidden_dims=ESTIMATOR_HIDDEN,
                    estimate_dim: int = ESTIMATE_DIM, activation: str = "relu") -> nn.Sequential:
    return build_mlp(history_dim, hidden_dims, estimate_dim, activation)


def actor_input(obs: torch.Tensor, estimate: torch.Tensor) -> torch.Tensor:
    """[v_hat, o_t, c_hat], the paper's order, then mu_hat where estimated.  The estimate is
    deliberately NOT detached: the policy gradient trains the estimator too (paper eq. 16)."""
    parts = [estimate[:, VELOCITY_SLICE], obs, estimate[:, COM_COP_SLICE]]
    if estimate.shape[-1] > FRICTION_INDEX:
        parts.append(estimate[:, FRICTION_SLICE])
    return torch.cat(parts, dim=-1)


class TumblerNet(nn.Module):
    """Deterministic TumblerNet policy: (o_t, history) -> (action mean, estimate).

    With use_estimator=False (the "vanilla" ablation) the actor sees o_t alone, the history is
    ignored and the estimate output is NaN, meaning "not estimated"."""

    def __init__(self, use_estimator: bool = True, actor_hidden=ACTOR_HIDDEN, estimator_hidden=ESTIMATOR_HIDDEN,
                 obs_dim: int = OBS_DIM, history_dim: int = HISTORY_DIM, estimate_dim: int = ESTIMATE_DIM,
                 num_actions: int = NUM_ACTIONS, activation: str = "elu", estimator_activation: str = "relu"):
        super().__init__()
        self.use_estimator = use_estimator
        self.estimate_dim = estimate_dim
        if use_estimator:
            self.estimator = build_estimator(history_dim, estimator_hidden, estimate_dim, estimator_activation)
        actor_in = obs_dim + estimate_dim if use_estimator else obs_dim
        self.mlp = build_mlp(actor_in, actor_hidden, num_actions, activation)

    def forward(self, obs: torch.Tensor, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.use_estimator:
            estimate = self.estimator(history)
            return self.mlp(actor_input(obs, estimate)), estimate
        # Shape follows the batch so traced / exported graphs keep a dynamic batch axis.
        nan = torch.full_like(obs[:, : self.estimate_dim], float("nan"))
        return self.mlp(obs), nan


class FullPrecisionLinear(nn.Linear):
    """A Linear layer that stays float32 under bfloat16 autocast.  Network outputs need more than
    bf16's ~3 significant digits: values feed GAE, whose per-step reward deltas are ~0.03, and
    action means feed the PPO probability ratio."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with torch.autocast(x.device.type, enabled=False):
            return super().forward(x.float())


def keep_output_layer_fp32(mlp: nn.Module) -> None:
    """Make the last Linear of mlp a FullPrecisionLinear in place (same parameters, same state-dict
    keys, so checkpoints are unaffected)."""
    last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
    last.__class__ = FullPrecisionLinear
