"""Wall-clock pacing for the real-time loop, and the rate meters the UI shows (real-time factor,
frame rate)."""
from __future__ import annotations

import collections
import time


class RealTimeClock:
    """Ticks every `period` seconds of wall-clock time.  When the loop falls behind by more than
    `max_lag` (a slow machine, a debugger, a long terrain rebuild) it re-anchors instead of
    racing to catch up, so the simulation slows down (real-time factor < 1) rather than jumping.
    Even a late loop sleeps `min_sleep`: the web server's threads need the GIL too."""

    def __init__(self, period: float, max_lag: float = 0.1, min_sleep: float = 0.001,
                 now=time.perf_counter, sleep=time.sleep):
        self.period = period
        self.max_lag = max_lag
        self.min_sleep = min_sleep
        self._now, self._sleep = now, sleep
        self._next = now()

    def restart(self) -> None:
        self._next = self._now()

    def behind(self) -> float:
        """Seconds the loop is late for its next tick (0 when on time)."""
        return max(0.0, self._now() - self._next)

    def wait(self) -> None:
        """Sleep until the next tick is due, then schedule the one after it."""
        self._next += self.period
        delay = self._next - self._now()
        self._sleep(max(delay, self.min_sleep))
        if -delay > self.max_lag:
            self._next = self._now()


SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0)    # the pacing the UI offers, x real time


def check_speed(speed: float) -> float:
    if speed not in SPEEDS:
        raise ValueError(f"speed {speed:g} is not offered; choose from {', '.join(f'{s:g}' for s in SPEEDS)}")
    return speed


def ticks_for(speed: float, control_dt: float) -> tuple[int, float]:
    """(control steps per tick, tick period in wall seconds) for a speed: the physics keeps its
    5 ms steps and the policy its 50 Hz, only the wall-clock pacing changes.  Faster than real time
    takes several steps per tick, so the page is not redrawn more often than at 1x."""
    steps = max(1, int(round(speed)))
    return steps, control_dt * steps / speed


class RateMeter:
    """Amount per wall-clock second over a sliding window (frames, or simulated seconds)."""

    def __init__(self, window: float = 1.0, now=time.perf_counter):
        self.window = window
        self._now = now
        self._samples: collections.deque = collections.deque()

    def add(self, amount: float = 1.0) -> None:
        t = self._now()
        self._samples.append((t, amount))
        while self._samples and t - self._samples[0][0] > self.window:
            self._samples.popleft()

    def rate(self) -> float:
        if not self._samples:
            return 0.0
        t = self._now()
        while self._samples and t - self._samples[0][0] > self.window:
            self._samples.popleft()
        return sum(a for _, a in self._samples) / self.window
