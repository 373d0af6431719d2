"""Instant replay: the last REPLAY_S seconds of the live simulation, one frame per control step
(the MuJoCo state after the step and the step's StepReport, which the markers and readouts draw
from), played back on a MjData of its own.

The live MjData is never written while a replay plays; entering a replay still snapshots it (the
full integration state and the controller's history), and leaving restores that snapshot, so the
live run resumes bit for bit where it paused whatever happened in between."""
from __future__ import annotations

import collections
from dataclasses import dataclass

import mujoco
import numpy as np

from ..sim.timing import CONTROL_DT
from .simulation import StepReport

REPLAY_S = 30.0
FALL_LEAD_S = 3.0          # "replay last fall" starts this long before the fall
FRAME_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
LIVE_STATE = mujoco.mjtState.mjSTATE_INTEGRATION   # everything mj_step reads, warm start included


def get_state(model: mujoco.MjModel, data: mujoco.MjData, spec=FRAME_STATE) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


@dataclass
class Frame:
    state: np.ndarray        # mj_getState FULLPHYSICS after the control step
    report: StepReport

    @property
    def sim_time(self) -> float:
        return self.report.sim_time


class ReplayBuffer:
    """A ring of the last `seconds` of frames; the oldest drop off."""

    def __init__(self, seconds: float = REPLAY_S, dt: float = CONTROL_DT):
        self.frames: collections.deque[Frame] = collections.deque(maxlen=int(round(seconds / dt)))

    def record(self, model: mujoco.MjModel, data: mujoco.MjData, report: StepReport) -> None:
        self.frames.append(Frame(get_state(model, data), report))

    def clear(self) -> None:
        self.frames.clear()

    def __len__(self) -> int:
        return len(self.frames)


@dataclass
class LiveSnapshot:
    """What leaving a replay puts back: the live MjData and the controller's memory."""
    state: np.ndarray
    history: np.ndarray
    prev_action: np.ndarray
    fresh: bool
    was_paused: bool

    @classmethod
    def take(cls, model, data, controller, paused: bool) -> "LiveSnapshot":
        return cls(get_state(model, data, LIVE_STATE), controller.history.copy(), controller.prev_action.copy(),
                   bool(controller._fresh), paused)

    def restore(self, model, data, controller) -> None:
        mujoco.mj_setState(model, data, self.state, LIVE_STATE)
        mujoco.mj_forward(model, data)       # kinematics for the scene; the state itself is unchanged
        controller.history[...] = self.history
        controller.prev_action[...] = self.prev_action
        controller._fresh = self.fresh


class Replay:
    """A playback of a copy of the buffer, on its own MjData.  `index` is the frame shown."""

    def __init__(self, model: mujoco.MjModel, frames, start: int = 0):
        self.model = model
        self.frames: list[Frame] = list(frames)
        if not self.frames:
            raise ValueError("nothing to replay yet")
        self.data = mujoco.MjData(model)
        self.playing = True
        self.index = -1
        self.seek(start)

    @property
    def frame(self) -> Frame:
        return self.frames[self.index]

    @property
    def duration(self) -> float:
        return self.frames[-1].sim_time - self.frames[0].sim_time

    @property
    def seconds_from_end(self) -> float:
        """<= 0: how far before the pause point the frame shown lies."""
        return self.frame.sim_time - self.frames[-1].sim_time

    def seek(self, index: int) -> None:
        index = int(np.clip(index, 0, len(self.frames) - 1))
        if index != self.index:
            self.index = index
            mujoco.mj_setState(self.model, self.data, self.frame.state, FRAME_STATE)
            mujoco.mj_forward(self.model, self.data)

    def index_at(self, sim_time: float) -> int:
        """The first frame at or after sim_time (the last frame when none is)."""
        times = np.array([f.sim_time for f in self.frames])
        return int(min(np.searchsorted(times, sim_time - 1e-9), len(self.frames) - 1))

    def seek_from_end(self, seconds: float) -> None:
        self.seek(self.index_at(self.frames[-1].sim_time + min(0.0, float(seconds))))

    def advance(self, steps: int) -> None:
        """Play on by `steps` frames; playback stops at the pause point."""
        if self.playing:
            self.seek(self.index + steps)
            if self.index == len(self.frames) - 1:
                self.playing = False

    def reports_until_now(self, count: int) -> list[StepReport]:
        """The last `count` reports up to the frame shown (for the readouts' charts)."""
        return [f.report for f in self.frames[max(0, self.index + 1 - count): self.index + 1]]
