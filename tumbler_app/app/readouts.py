"""Live readouts: a status line in the control panel and a docked "Live" panel with numbers,
an event log and small uPlot charts of estimate vs truth.

Steps are recorded at 50 Hz; the browser is refreshed a few times a second (`refresh`), which is
plenty for reading and keeps the websocket traffic small."""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np
import viser

from .policies import MODE_LABELS
from .simulation import Event, StepReport

ESTIMATE_HEX, TRUTH_HEX = "#ff8c00", "#1e78ff"   # the scene's colours (scene.py)
# tab -> charts (title, display unit); chart i plots columns 1 + 2i (estimate) and 2 + 2i (truth) of _samples
CHARTS = {
    "Velocity": (("body velocity x", "m/s"), ("body velocity y", "m/s"), ("body velocity z", "m/s")),
    "CoM−CoP": (("CoM−CoP x", "cm"), ("CoM−CoP y", "cm"), ("CoM−CoP z", "cm")),
    "VHIP": (("VHIP angle θ", "deg"), ("cart-table handle", "cm")),
}


@dataclass
class LoopStatus:
    """What the loop knows that a step report does not."""
    terrain: str
    paused: bool
    real_time_factor: float
    frame_rate: float
    policy_verdict: str
    falls: int
    recoveries: int
    unstable_resets: int
    speed: float = 1.0                 # the target pacing, x real time
    replay: str = ""                   # what a replay shows ("" when live)
    compare: str = ""                  # the compare robot's line ("" when side by side is off)


def _samples(r: StepReport) -> np.ndarray:
    """One row per step, in display units: t, then (estimate, truth) per chart in CHARTS order."""
    cm, deg = 100.0, np.degrees(1.0)
    return np.array([
        r.sim_time,
        *[x for i in range(3) for x in (r.velocity_estimate[i], r.velocity_true[i])],
        *[x * cm for i in range(3) for x in (r.com_cop_estimate[i], r.com_cop_true[i])],
        r.theta_estimate * deg, r.theta_true * deg, r.handle_estimate * cm, r.handle_true * cm,
    ], dtype=float)


def _stance(r: StepReport | None) -> str:
    if r is None:
        return "—"
    if r.upright:
        return "<span style='color:#2a9d3a'>● upright</span>"
    if r.fallen and r.on_four_feet:
        return "<span style='color:#c08a00'>● on four legs</span>"   # a bipedal mode before rearing up
    if r.fallen:
        return "<span style='color:#d03030'>● fallen</span>"
    return "<span style='color:#c08a00'>● not upright</span>"


def _num(x: float, fmt: str = "+.2f") -> str:
    return format(x, fmt) if np.isfinite(x) else "—"


class Readouts:
    def __init__(self, server: viser.ViserServer, history_s: float = 8.0, steps_per_s: float = 50.0):
        self.server = server
        self.history_s = history_s
        self._rows: collections.deque = collections.deque(maxlen=int(history_s * steps_per_s))
        self._events: collections.deque = collections.deque(maxlen=8)
        self.last: StepReport | None = None
        self.status = server.gui.add_markdown("Starting…")
        self._add_live_panel(server.gui)

    def _add_live_panel(self, gui) -> None:
        panel = gui.add_panel()
        with panel.add_tab("Live", viser.Icon.GAUGE):
            self.numbers = gui.add_markdown("waiting for the first step…")
            self.event_log = gui.add_markdown("_no events yet_")
        self.charts = []
        for tab, charts in CHARTS.items():
            with panel.add_tab(tab, viser.Icon.CHART_LINE):
                for title, unit in charts:
                    self.charts.append(self._add_chart(gui, f"{title} ({unit})"))
        panel.dock_left()
        panel.set_width(360)

    def _add_chart(self, gui, title: str) -> viser.GuiUplotHandle:
        # x is "seconds ago" on a fixed range: a scrolling window that no client-side zoom
        # bookkeeping can shift away from the data
        empty = np.zeros(2)
        series = ({"label": "s ago"},
                  {"label": "estimate", "stroke": ESTIMATE_HEX, "width": 2},
                  {"label": "truth", "stroke": TRUTH_HEX, "width": 2})
        return gui.add_uplot((empty, empty, empty), series, title=title, height=150,
                             scales={"x": {"time": False, "auto": False, "range": (-self.history_s, 0.0)}},
                             axes=({}, {"size": 58}),   # room for labels like -0.005
                             legend={"show": True, "live": False})

    # --- per step -------------------------------------------------------------------------
    def record(self, report: StepReport) -> None:
        self._rows.append(_samples(report))
        self.last = report

    def add_events(self, events: list[Event]) -> None:
        self._events.extend(events)

    def snapshot(self) -> tuple:
        """The live history and last report, for a replay to put back (restore)."""
        return list(self._rows), self.last

    def restore(self, snapshot: tuple) -> None:
        rows, self.last = snapshot
        self._rows.clear()
        self._rows.extend(rows)

    def show_replay(self, reports: list[StepReport]) -> None:
        """Numbers and charts as they were at the last of `reports` (a replay's frame)."""
        self._rows.clear()
        self._rows.extend(_samples(r) for r in reports[-self._rows.maxlen:])
        if reports:
            self.last = reports[-1]

    @property
    def history_steps(self) -> int:
        return int(self._rows.maxlen)

    def clear_history(self) -> None:
        """After a terrain change the old curves belong to another world."""
        self._rows.clear()

    # --- a few times a second -------------------------------------------------------------
    def refresh(self, status: LoopStatus) -> None:
        self.status.content = self._status_markdown(status)
        if self.last is not None:
            self.numbers.content = self._numbers_markdown(self.last)
        if self._events:
            self.event_log.content = "**Events** (newest first)\n\n" + "\n".join(
                f"- {e.sim_time:7.2f} s · {e.text}" for e in reversed(self._events))
        if len(self._rows) >= 2:
            table = np.array(self._rows)
            t = table[:, 0] - table[-1, 0]
            for i, chart in enumerate(self.charts):
                chart.data = (t, table[:, 1 + 2 * i], table[:, 2 + 2 * i])

    def _status_markdown(self, s: LoopStatus) -> str:
        r = self.last
        mode = MODE_LABELS.get(r.mode, r.mode) if r else "—"
        run = "**paused**" if s.paused else f"speed ×{s.speed:g} (actual ×{s.real_time_factor:.2f})"
        if s.replay:
            run = f"**REPLAY** {s.replay} · live paused"
        return (f"**{mode}** · {_stance(r)} · {s.terrain}  \n"
                f"{run} · {s.frame_rate:.0f} fps · falls {s.falls} · recoveries {s.recoveries}"
                + (f" · unstable resets {s.unstable_resets}" if s.unstable_resets else "")
                + f"  \n_policy: {s.policy_verdict}_"
                + (f"  \n{s.compare}" if s.compare else ""))

    @staticmethod
    def _numbers_markdown(r: StepReport) -> str:
        cm, deg = 100.0, np.degrees(1.0)
        rows = [*[(f"velocity {a} (m/s)", _num(r.velocity_estimate[i]), _num(r.velocity_true[i]))
                  for i, a in enumerate("xyz")],
                *[(f"CoM−CoP {a} (cm)", _num(cm * r.com_cop_estimate[i], "+.1f"), _num(cm * r.com_cop_true[i], "+.1f"))
                  for i, a in enumerate("xyz")],
                ("θ (deg)", _num(deg * r.theta_estimate, ".1f"), _num(deg * r.theta_true, ".1f")),
                ("handle (cm)", _num(cm * r.handle_estimate, ".1f"), _num(cm * r.handle_true, ".1f"))]
        got = r.controller_command
        lines = [f"**Command** vx {_num(r.command[0])} m/s · vy {_num(r.command[1])} m/s · "
                 f"yaw {_num(r.command[2])} rad/s  \n_the controller's observation holds "
                 f"({_num(got[0])}, {_num(got[1])}, {_num(got[2])})_", "",
                 "| base frame | estimate | truth |", "|---|---:|---:|"]
        lines += [f"| {name} | {e} | {t} |" for name, e, t in rows]
        return "\n".join(lines)
