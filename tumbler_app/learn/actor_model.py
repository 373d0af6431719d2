"""TumblerNet's actor as an rsl-rl model: rsl-rl's MLPModel (Gaussian head, log-probs, entropy,
KL) with the estimator in front of its MLP.

obs_groups["actor"] = [o_t group, history group] (vanilla: [o_t group]).  The estimator's
regression target is read only by `estimator_losses`, never by the forward pass, so the policy
cannot peek at privileged data.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict

from rsl_rl.models import MLPModel

from tumbler_app.learn.networks import (ACTOR_HIDDEN, COM_COP_SLICE, ESTIMATOR_HIDDEN, FRICTION_SLICE,
                                        VELOCITY_SLICE, actor_input, build_estimator)

TARGET_SET = "estimator_target"   # obs_groups key naming the regression target group(s)


class TumblerActorModel(MLPModel):
    """rsl-rl actor: o_t + history -> estimator -> [v_hat, o_t, c_hat] -> MLP -> Gaussian(12)."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 hidden_dims=ACTOR_HIDDEN, activation: str = "elu", estimator_hidden_dims=ESTIMATOR_HIDDEN,
                 estimator_activation: str = "relu", use_estimator: bool = True,
                 distribution_cfg: dict | None = None) -> None:
        groups = obs_groups[obs_set]
        expected = 2 if use_estimator else 1
        if len(groups) != expected:
            raise ValueError(f"TumblerActorModel needs obs_groups['{obs_set}'] = "
                             f"{'[obs, history]' if use_estimator else '[obs]'}, got {groups}")
        if use_estimator and TARGET_SET not in obs_groups:
            raise ValueError(f"the estimator needs obs_groups['{TARGET_SET}'] naming its regression target")
        # Read by _get_latent_dim() inside MLPModel.__init__, so set first.
        self.use_estimator = use_estimator
        estimate_dim = obs[obs_groups[TARGET_SET][0]].shape[-1] if use_estimator else 0
        self._latent_dim = obs[groups[0]].shape[-1] + estimate_dim
        # No observation normalisation: the paper has none, and deployment/export stay plain MLPs.
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation,
                         obs_normalization=False, distribution_cfg=distribution_cfg)
        self.obs_group = groups[0]
        self.target_groups = obs_groups.get(TARGET_SET, [])
        if use_estimator:
            self.history_group = groups[1]
            history_dim = obs[self.history_group].shape[-1]
            self.estimator = build_estimator(history_dim, estimator_hidden_dims, estimate_dim,
                                             estimator_activation)
        self.last_estimate: torch.Tensor | None = None

    def _get_latent_dim(self) -> int:
        return self._latent_dim

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        o_t = obs[self.obs_group]
        if not self.use_estimator:
            return o_t
        # Kept (with its graph) for the regression loss of the same minibatch.
        self.last_estimate = self.estimator(obs[self.history_group])
        return actor_input(o_t, self.last_estimate)

    def estimator_losses(self, obs: TensorDict) -> dict[str, torch.Tensor] | None:
        """Paper eq. 15 on the estimate of the last forward pass: MSE(v) + MSE(c), plus its parts;
        with a friction output, + MSE(mu)."""
        if not self.use_estimator:
            return None
        if self.last_estimate is None or not self.target_groups:
            raise RuntimeError("estimator_losses needs a forward pass first and obs_groups['estimator_target']")
        target = torch.cat([obs[g] for g in self.target_groups], dim=-1)
        err = (self.last_estimate - target).square()
        velocity = err[:, VELOCITY_SLICE].mean()
        com_cop = err[:, COM_COP_SLICE].mean()
        losses = {"estimator": velocity + com_cop, "estimator_velocity": velocity, "estimator_com_cop": com_cop}
        if err.shape[-1] > FRICTION_SLICE.start:
            losses["estimator_friction"] = err[:, FRICTION_SLICE].mean()
            losses["estimator"] = losses["estimator"] + losses["estimator_friction"]
        return losses

    def as_jit(self):
        raise NotImplementedError("export TumblerNet with tumbler_app.learn.export, not rsl-rl's exporter")

    def as_onnx(self, verbose: bool):
        raise NotImplementedError("export TumblerNet with tumbler_app.learn.export, not rsl-rl's exporter")
