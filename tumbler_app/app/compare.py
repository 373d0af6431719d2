"""Side-by-side mode: a second robot, driven by another checkpoint, 1 m to the right of the first
on the same ground.  It gets the same commands, and the same pushes at the same moment and at the
same point of the same body, so what the two policies do differently is all that differs.

Its simulation is a LiveSimulation of its own (its own MjModel and MjData on the same terrain),
stepped by the app's loop right after the first robot's."""
from __future__ import annotations

import collections

import numpy as np

from .policies import ModeCheckpoint
from .replay import ReplayBuffer
from .simulation import LiveSimulation, StepReport

OFFSET_M = (0.0, -1.0)       # where the compare robot stands relative to the first (x forward, y left)


class CompareError(ValueError):
    pass


def check_compare(entry: ModeCheckpoint, mode: str) -> None:
    """A compare file must load and hold a policy of the mode the first robot drives."""
    if not entry.available:
        raise CompareError(f"--compare {entry.path}: {entry.problem}")
    if entry.policy.mode != mode:
        raise CompareError(f"--compare {entry.path} holds a '{entry.policy.mode}' policy; the robot beside it "
                           f"starts in '{mode}' (pick a {mode} checkpoint or start with --mode {entry.policy.mode})")


def same_point(source: LiveSimulation, target: LiveSimulation, body: int, point_world) -> np.ndarray:
    """The point on `target`'s `body` that `point_world` is on `source`'s (same body frame offset)."""
    d = source.data
    local = d.xmat[body].reshape(3, 3).T @ (np.asarray(point_world, float) - d.xpos[body])
    return target.data.xpos[body] + target.data.xmat[body].reshape(3, 3) @ local


class CompareRobot:
    def __init__(self, entry: ModeCheckpoint, first: LiveSimulation, label: str):
        self.entry, self.label = entry, label
        self.sim = LiveSimulation({entry.mode: entry.policy}, entry.mode, first.terrain,
                                  origin=first.origin + np.asarray(OFFSET_M))
        self.counts: collections.Counter = collections.Counter()
        self.replay_buffer = ReplayBuffer()
        self.last_report: StepReport | None = None
        self.model_version = self.sim.model_version      # the one its scene nodes were built for

    @property
    def mode(self) -> str:
        return self.sim.mode

    def step(self, command) -> StepReport:
        report = self.sim.step(command)
        self.last_report = report
        self.replay_buffer.record(self.sim.model, self.sim.data, report)
        for event in report.events:
            self.counts[event.kind] += 1
            event.text = f"compare: {event.text}"
        return report

    def set_mode(self, mode: str) -> str | None:
        """Follow the first robot's mode switch; the reason when this robot cannot."""
        if mode not in self.sim.policies:
            return f"the compare robot ({self.label}) has no {mode} checkpoint; it stays in {self.sim.mode}"
        self.sim.set_mode(mode)
        return None

    def set_terrain(self, terrain: str) -> None:
        self.sim.set_terrain(terrain)
        self.replay_buffer.clear()

    def status_line(self) -> str:
        r = self.last_report
        stance = "—" if r is None else ("upright" if r.upright else "on four legs" if r.on_four_feet else "fallen")
        return (f"**Compare** (purple) {self.label} · {self.sim.mode} · {stance} · falls {self.counts['fall']} · "
                f"recoveries {self.counts['recovery']}")
