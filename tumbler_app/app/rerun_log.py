"""Rerun recording of the live run: every control step on a `step` sequence and a `sim_time`
timeline, with a blueprint that plots each estimate over its truth.

Entities (all base frame, SI units):
  velocity/{x,y,z}/{estimate,truth}   body velocity (m/s)
  com_cop/{x,y,z}/{estimate,truth}    CoM - CoP vector (m)
  theta/{estimate,truth}              VHIP angle (rad)
  handle/{estimate,truth}             cart-table handle |c_xy| (m)
  command                             vx, vy (m/s), yaw rate (rad/s)
  action, joint_pos                   12 values each, in names.JOINTS order
  upright                             1 upright, 0 not
  events                              pushes, mode switches, falls, recoveries, resets (text log)
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..robot import names
from .simulation import Event, StepReport

log = logging.getLogger(__name__)

ESTIMATE_RGB, TRUTH_RGB = (255, 140, 0), (30, 120, 255)
AXES = "xyz"
TARGETS = ("file", "serve", "off")
BATCH_STEPS = 10           # 0.2 s of steps per send: a live viewer lags by at most that
SIZE_CHECK_BATCHES = 50    # look at the .rrd size every 10 s of simulation
EVENT_LEVELS = {"fall": "WARN", "unstable": "ERROR", "push": "INFO", "mode": "INFO"}


def blueprint() -> rrb.Blueprint:
    """Estimate and truth of each quantity share one plot; commands, actions and events beside."""
    def pair(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name)

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(*[pair(f"velocity/{a}", f"body velocity {a} (m/s)") for a in AXES], name="velocity"),
        rrb.Vertical(*[pair(f"com_cop/{a}", f"CoM-CoP {a} (m)") for a in AXES], name="CoM-CoP"),
        rrb.Vertical(pair("theta", "VHIP angle theta (rad)"), pair("handle", "handle length (m)"),
                     pair("command", "command"), name="pendulum"),
        rrb.Vertical(pair("action", "actions"), pair("joint_pos", "joint positions (rad)"),
                     rrb.TextLogView(origin="events", name="events"), name="robot"),
    ), collapse_panels=False)


class RerunLogger:
    """target: 'file' (an .rrd), 'serve' (the .rrd and a gRPC server on 127.0.0.1 that a Rerun
    viewer connects to), or 'off'."""

    def __init__(self, target: str, rrd_path: Path | str, grpc_port: int = 9876, max_mb: float | None = 1000.0):
        if target not in TARGETS:
            raise ValueError(f"rerun target must be one of {TARGETS}, got {target!r}")
        if max_mb is not None and max_mb <= 0:
            raise ValueError(f"the .rrd size cap must be positive, got {max_mb} MB")
        self.target = target
        self.rrd_path = Path(rrd_path)
        # A long session writes ~30-100 KB/s; past the cap the recording stops (with a notice in
        # the log and the recording) instead of filling the disk.
        self.max_bytes = None if max_mb is None else int(max_mb * 1e6)
        self.capped = False
        self._batches = 0
        self.viewer_url: str | None = None
        self.rec: rr.RecordingStream | None = None
        self._pending: list[StepReport] = []
        if target == "off":
            return
        self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("tumbler_serve")
        sinks = [rr.FileSink(str(self.rrd_path))]
        if target == "serve":
            server = rr.GrpcServerSink(bind_ip="127.0.0.1", port=grpc_port)
            self.viewer_url = server.uri
            sinks.append(server)
        self.rec.set_sinks(*sinks, default_blueprint=blueprint())
        self._log_styles()

    @property
    def enabled(self) -> bool:
        return self.rec is not None

    def _log_styles(self) -> None:
        rec = self.rec
        for group in ("velocity", "com_cop"):
            for a in AXES:
                rec.log(f"{group}/{a}/estimate", rr.SeriesLines(colors=ESTIMATE_RGB, names="estimate"), static=True)
                rec.log(f"{group}/{a}/truth", rr.SeriesLines(colors=TRUTH_RGB, names="truth"), static=True)
        for group in ("theta", "handle"):
            rec.log(f"{group}/estimate", rr.SeriesLines(colors=ESTIMATE_RGB, names="estimate"), static=True)
            rec.log(f"{group}/truth", rr.SeriesLines(colors=TRUTH_RGB, names="truth"), static=True)
        rec.log("command", rr.SeriesLines(names=["vx", "vy", "yaw rate"]), static=True)
        rec.log("action", rr.SeriesLines(names=list(names.JOINTS)), static=True)
        rec.log("joint_pos", rr.SeriesLines(names=list(names.JOINTS)), static=True)

    def log_step(self, r: StepReport) -> None:
        """Queue one control step; steps go out in columns of BATCH_STEPS (one call per entity
        per batch instead of one per value: logging stays a small share of the 20 ms budget)."""
        if self.rec is None:
            return
        self._pending.append(r)
        for event in r.events:
            self.log_event(event)
        if len(self._pending) >= BATCH_STEPS:
            self.flush()

    def flush(self) -> None:
        if self.rec is None or not self._pending:
            return
        self._batches += 1
        if self._batches % SIZE_CHECK_BATCHES == 0 and self._over_cap():
            self._stop_at_cap(self._pending[-1])
            return
        steps, self._pending = self._pending, []
        times = [rr.TimeColumn("step", sequence=[r.step for r in steps]),
                 rr.TimeColumn("sim_time", duration=[r.sim_time for r in steps])]

        def send(path: str, values) -> None:
            values = np.asarray(values, dtype=float).reshape(len(steps), -1)
            column = rr.Scalars.columns(scalars=values.ravel())
            if values.shape[1] > 1:
                column = column.partition([values.shape[1]] * len(steps))
            self.rec.send_columns(path, indexes=times, columns=column)

        for i, a in enumerate(AXES):
            send(f"velocity/{a}/estimate", [r.velocity_estimate[i] for r in steps])
            send(f"velocity/{a}/truth", [r.velocity_true[i] for r in steps])
            send(f"com_cop/{a}/estimate", [r.com_cop_estimate[i] for r in steps])
            send(f"com_cop/{a}/truth", [r.com_cop_true[i] for r in steps])
        send("theta/estimate", [r.theta_estimate for r in steps])
        send("theta/truth", [r.theta_true for r in steps])
        send("handle/estimate", [r.handle_estimate for r in steps])
        send("handle/truth", [r.handle_true for r in steps])
        send("command", [r.command for r in steps])
        send("action", [r.action for r in steps])
        send("joint_pos", [r.joint_pos for r in steps])
        send("upright", [float(r.upright) for r in steps])

    def _over_cap(self) -> bool:
        if self.max_bytes is None:
            return False
        self.rec.flush()
        return self.rrd_path.is_file() and self.rrd_path.stat().st_size >= self.max_bytes

    def _stop_at_cap(self, last: StepReport) -> None:
        text = (f"{self.rrd_path} reached its {self.max_bytes / 1e6:.0f} MB cap; Rerun logging stopped "
                f"(restart tumbler serve, or raise --rrd-max-mb)")
        log.warning(text)
        self.rec.set_time("step", sequence=last.step)
        self.rec.set_time("sim_time", duration=last.sim_time)
        self.rec.log("events", rr.TextLog(f"[rerun] {text}", level="WARN"))
        self._pending = []
        self.capped = True
        self.close()

    def log_event(self, e: Event) -> None:
        if self.rec is None:
            return
        self.rec.set_time("step", sequence=e.step)
        self.rec.set_time("sim_time", duration=e.sim_time)
        self.rec.log("events", rr.TextLog(f"[{e.kind}] {e.text}", level=EVENT_LEVELS.get(e.kind, "INFO")))

    def close(self) -> None:
        if self.rec is not None:
            self.flush()
            self.rec.flush()
            self.rec.disconnect()
            self.rec = None
