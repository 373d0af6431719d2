"""The live robot's controller, with a policy call that cannot stop the loop.

A checkpoint's policy that raises, or answers with a NaN or inf action (or the wrong shape), drives nothing:
that step holds the default pose (action 0, estimates 0) and the failure waits in `take_fault` for
the simulation, which resets the robot and says so.  A policy that goes on failing is reported
once, not every step, until it works again or another policy takes over."""
from __future__ import annotations

import logging

import numpy as np

from .. import control
from ..sim import observations as ob

log = logging.getLogger(__name__)
# the answers a policy may give: the paper's six estimates, or seven with the floor friction
_ESTIMATE_SHAPES = tuple((1, d) for d in ob.ESTIMATE_DIMS)


class BadOutput(ValueError):
    pass


class GuardedController(control.Controller):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.failing = False              # the last policy call failed
        self._fault: str | None = None    # a new failure, not yet taken

    def act(self, obs: np.ndarray, history: np.ndarray):
        try:
            action, estimate = self.policy(obs, history)
            action, estimate = np.asarray(action, float), np.asarray(estimate, float)
            if action.shape != (1, 12) or estimate.shape not in _ESTIMATE_SHAPES:
                raise BadOutput(f"returned shapes {action.shape} and {estimate.shape}, "
                                 f"not (1, 12) and (1, {' or '.join(map(str, ob.ESTIMATE_DIMS))})")
            # the estimate may be NaN: a policy without an estimator (vanilla) has none to give
            if not np.isfinite(action).all():
                raise BadOutput("returned a NaN or inf action")
        except Exception as exc:  # noqa: BLE001 - any policy failure holds the pose and is reported
            if not self.failing:
                self._fault = f"{type(exc).__name__}: {exc}"
                log.error("policy %s failed: %s", getattr(self.policy, "source", self.policy), self._fault,
                          exc_info=not isinstance(exc, BadOutput))
            self.failing = True
            return np.zeros((1, 12)), np.zeros((1, ob.ESTIMATE_DIM))
        self.failing = False
        return action, estimate

    def set_policy(self, policy) -> None:
        super().set_policy(policy)
        self.failing = False              # a new policy's first failure is news

    def take_fault(self) -> str | None:
        """The failure of the last policy call, once (None when there is none to report)."""
        fault, self._fault = self._fault, None
        return fault
