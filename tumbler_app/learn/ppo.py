"""PPO with TumblerNet's concurrent estimator loss (paper eq. 16):

    Loss = beta * loss_reg + (1 - beta) * loss_policy

loss_policy is rsl-rl's PPO loss (clipped surrogate + value_coef * clipped value loss -
entropy_coef * entropy), loss_reg the estimator's MSE (eq. 15) on the same minibatch.  The
estimate feeds the actor undetached, so loss_policy also trains the estimator.

Rollout, returns and storage are rsl-rl's; only `update` is rewritten, because rsl-rl's update
builds and back-propagates its loss in one method with no hook for an extra term.  It keeps
rsl-rl's semantics (adaptive-KL learning rate, per-network gradient clipping) and drops what this
project does not use (RND, rsl-rl's symmetry augmentation, multi-GPU, recurrent models), refusing
those settings.  mirror_coef > 0 adds this project's own left-right mirror loss (symmetry.py) to
loss_policy.

use_mixed_precision=True runs every forward pass (rollout and update) under bfloat16 autocast,
which the AMX units of recent Xeons execute several times faster than float32 matmuls; the
output layers stay float32 (see networks.FullPrecisionLinear) and so do the optimizer and weights.
"""
from __future__ import annotations

import contextlib
import time

import torch
import torch.nn as nn
from tensordict import TensorDict

from rsl_rl.algorithms import PPO

from tumbler_app.learn.networks import keep_output_layer_fp32
from tumbler_app.learn.symmetry import Mirror, mirror_loss

MIRROR_SHARE = 0.25     # share of each minibatch that the mirror loss is computed on


def combine_losses(policy_loss: torch.Tensor, reg_loss: torch.Tensor | None, beta: float) -> torch.Tensor:
    """Eq. 16.  Without an estimator (vanilla ablation) the loss is plain PPO."""
    if reg_loss is None:
        return policy_loss
    return beta * reg_loss + (1.0 - beta) * policy_loss


class TumblerPPO(PPO):
    """rsl-rl PPO whose update adds the estimator regression loss, weighted by beta."""

    def __init__(self, actor, critic, storage, beta: float = 0.5, rnd_cfg=None, symmetry_cfg=None,
                 multi_gpu_cfg=None, use_mixed_precision: bool = False, mirror_coef: float = 0.0,
                 **kwargs) -> None:
        if rnd_cfg or symmetry_cfg or multi_gpu_cfg:
            raise ValueError("TumblerPPO supports neither RND, symmetry nor multi-GPU training")
        if actor.is_recurrent or critic.is_recurrent:
            raise ValueError("TumblerPPO supports feed-forward models only")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must lie in [0, 1], got {beta}")
        if mirror_coef < 0.0:
            raise ValueError(f"mirror_coef must be >= 0, got {mirror_coef}")
        if mirror_coef > 0.0 and not getattr(actor, "use_estimator", False):
            raise ValueError("the mirror loss needs the estimator's actor (obs + history)")
        super().__init__(actor, critic, storage, **kwargs)
        self.beta = beta
        # symmetry.py: weight of the left-right mirror loss inside loss_policy (0: off)
        self.mirror_coef = mirror_coef
        self.mirror = Mirror(self.device) if mirror_coef > 0.0 else None
        self.use_mixed_precision = use_mixed_precision
        if use_mixed_precision:
            for net in (actor.mlp, critic.mlp, getattr(actor, "estimator", None)):
                if net is not None:
                    keep_output_layer_fp32(net)
        self.last_update_s = 0.0
        self._epoch = 0         # of the update in progress (the mirror loss's slice)
        # (start, final, iterations): a ceiling on the action std, falling linearly over a stage
        # (docs/decisions.md, "A falling ceiling on the action std")
        self.std_schedule: tuple | None = None
        self.iteration = 0      # updates done in this run (the runner sets it on resume)

    def std_ceiling(self) -> float | None:
        if self.std_schedule is None:
            return None
        start, final, iterations = self.std_schedule
        return start + (final - start) * min(1.0, self.iteration / iterations)

    def _autocast(self):
        if not self.use_mixed_precision:
            return contextlib.nullcontext()
        return torch.autocast(torch.device(self.device).type, dtype=torch.bfloat16)

    def act(self, obs):
        # Same precision as the update, so the stored log-probs match the recomputed ones.
        with self._autocast():
            return super().act(obs)

    def compute_returns(self, obs) -> None:
        with self._autocast():
            super().compute_returns(obs)

    def update(self) -> dict[str, float]:
        start = time.perf_counter()
        ceiling = self.std_ceiling()
        sums: dict[str, torch.Tensor] = {}
        num_updates = 0
        for batch in self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            self._epoch = num_updates // self.num_mini_batches
            with self._autocast():
                losses = self._minibatch_losses(batch)
            loss = combine_losses(losses["policy"], losses.get("estimator"), self.beta)

            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
            self.optimizer.step()
            if ceiling is not None:
                with torch.no_grad():
                    self.get_policy().distribution.std_param.clamp_(max=ceiling)

            for key, value in losses.items():
                sums[key] = sums.get(key, 0.0) + value.detach()
            num_updates += 1
        # No-ops unless a config turns observation normalisation on (rsl-rl does the same here).
        observations = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(observations)
        self.critic.update_normalization(observations)
        self.storage.clear()
        self.last_update_s = time.perf_counter() - start
        self.iteration += 1
        # One host sync at the end instead of one per minibatch.
        return {key: float(value) / num_updates for key, value in sums.items()}

    def _minibatch_losses(self, batch) -> dict[str, torch.Tensor]:
        """PPO loss terms and the estimator terms for one minibatch (one actor forward for both)."""
        self.actor(batch.observations, stochastic_output=True)
        mean = self.actor.output_mean
        log_prob = self.actor.get_output_log_prob(batch.actions)
        entropy = self.actor.output_entropy.mean()
        values = self.critic(batch.observations)
        self._adapt_learning_rate(batch.old_distribution_params, self.actor.output_distribution_params)

        surrogate = self._surrogate_loss(log_prob, batch)
        value = self._value_loss(values, batch)
        losses = {
            "surrogate": surrogate,
            "value": value,
            "entropy": entropy,
            "policy": surrogate + self.value_loss_coef * value - self.entropy_coef * entropy,
        }
        estimator = self.actor.estimator_losses(batch.observations) if hasattr(self.actor, "estimator_losses") else None
        if estimator is not None:
            losses.update(estimator)
        if self.mirror is not None:
            # a quarter of the (shuffled) minibatch: an unbiased estimate of the same loss, at a
            # quarter of the second forward and backward (docs/decisions.md, "Mirror loss on a quarter")
            # the slice moves on each epoch, so every sample gets its turn
            n = max(1, int(mean.shape[0] * MIRROR_SHARE))
            start = (self._epoch % round(1 / MIRROR_SHARE)) * n
            part = slice(start, start + n)
            # after estimator_losses: this second forward replaces the actor's last estimate
            losses["mirror"] = mirror_loss(mean[part], self._mirrored_mean(batch.observations[part]), self.mirror)
            losses["policy"] = losses["policy"] + self.mirror_coef * losses["mirror"]
        return losses

    def _mirrored_mean(self, obs) -> torch.Tensor:
        """The actor's mean action in the mirrored states (estimator included)."""
        actor = self.actor
        # only the two groups the actor reads (the critic's and the target's are not needed)
        mirrored = TensorDict({actor.obs_group: self.mirror("obs", obs[actor.obs_group]),
                               actor.history_group: self.mirror("history", obs[actor.history_group])},
                              batch_size=obs.batch_size)
        return actor(mirrored)

    def _surrogate_loss(self, log_prob: torch.Tensor, batch) -> torch.Tensor:
        ratio = torch.exp(log_prob - batch.old_actions_log_prob.squeeze(-1))
        advantages = batch.advantages.squeeze(-1)
        clipped = torch.clamp(ratio, 1.0 - self.clip_param, 1.0 + self.clip_param)
        return torch.max(-advantages * ratio, -advantages * clipped).mean()

    def _value_loss(self, values: torch.Tensor, batch) -> torch.Tensor:
        if not self.use_clipped_value_loss:
            return (batch.returns - values).square().mean()
        clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
        return torch.max((values - batch.returns).square(), (clipped - batch.returns).square()).mean()

    def _adapt_learning_rate(self, old_params, new_params) -> None:
        """Adaptive schedule: shrink the step when the policy moved too far (KL), grow it when it
        barely moved; the same thresholds and bounds as rsl-rl."""
        if self.desired_kl is None or self.schedule != "adaptive":
            return
        with torch.no_grad():
            kl = self.actor.get_kl_divergence(old_params, tuple(p.detach() for p in new_params)).mean().item()
        if kl > 2.0 * self.desired_kl:
            self.learning_rate = max(1e-5, self.learning_rate / 1.5)
        elif 0.0 < kl < 0.5 * self.desired_kl:
            self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
