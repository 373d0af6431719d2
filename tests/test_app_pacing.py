"""Pacing to wall-clock time with a fake clock: ticks every period, re-anchors when far behind,
and the rate meters report per-second amounts."""
import pytest

from tumbler_app.app.pacing import RateMeter, RealTimeClock


class FakeTime:
    def __init__(self):
        self.t = 0.0
        self.slept = []

    def now(self):
        return self.t

    def sleep(self, s):
        self.slept.append(s)
        self.t += s


def test_clock_sleeps_until_each_tick():
    ft = FakeTime()
    clock = RealTimeClock(0.02, now=ft.now, sleep=ft.sleep)
    for _ in range(3):
        ft.t += 0.005           # 5 ms of work per tick
        clock.wait()
    assert ft.t == pytest.approx(0.06)
    assert ft.slept == pytest.approx([0.015, 0.015, 0.015])


def test_a_late_loop_still_yields_and_reanchors():
    ft = FakeTime()
    clock = RealTimeClock(0.02, max_lag=0.1, min_sleep=0.001, now=ft.now, sleep=ft.sleep)
    ft.t += 0.5                 # a long stall
    clock.wait()
    assert ft.slept == [0.001]
    assert clock.behind() == 0.0          # re-anchored: no burst of catch-up steps
    ft.t += 0.005
    clock.wait()
    assert ft.slept[-1] == pytest.approx(0.015)   # a full period from the re-anchored tick


def test_rate_meter_counts_per_second_over_its_window():
    ft = FakeTime()
    meter = RateMeter(window=1.0, now=ft.now)
    for _ in range(100):
        ft.t += 0.02
        meter.add(0.02)          # 20 ms of simulated time per 20 ms of wall time
    assert meter.rate() == pytest.approx(1.0, abs=0.03)
    ft.t += 5.0
    assert meter.rate() == 0.0
