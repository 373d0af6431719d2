"""Rerun recording of the live run: every control step on a `step` sequence and a `sim_time`
timeline, with a blueprint that plots each estimate over its truth.

Entities (all base frame, SI units); each pair is one entity with two series, estimate then truth,
so a step costs one row per entity (every row carries a row id and both timelines):
  velocity/{x,y,z}                    body velocity (m/s)
  com_cop/{x,y,z}                     CoM - CoP vector (m)
  theta                               VHIP angle (rad)
  handle                              cart-table handle |c_xy| (m)
  command                             vx, vy (m/s), yaw rate (rad/s)
  action, joint_pos                   12 values each, in names.JOINTS order
  upright                             1 upright, 0 not
  events                              pushes, mode switches, falls, recoveries, resets (text log)
  world/robot/<body>                  every body's pose at each step; its geoms below it, static
  world/terrain                       the ground, static (re-logged when the terrain changes)
  world/balance                       CoM and CoP points; world/com_cop: true and estimated arrows
  world/contact_forces                ground force arrows at the feet (1 m per 200 N)
  world/pushes                        an arrow at the trunk for each push, at its time
Side by side's second robot has the same entities under compare/ and world/compare/.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..robot import names
from .rrd_file import RrdFile
from .simulation import Event, StepReport

log = logging.getLogger(__name__)

ESTIMATE_RGB, TRUTH_RGB = (255, 140, 0), (30, 120, 255)
AXES = "xyz"
TARGETS = ("file", "serve", "off")
BATCH_STEPS = 50           # 1 s of steps per send: a live viewer lags by at most that
# Queued steps go out, and on into the file, at least this often on the wall clock (also slowed
# down or paused), so a SIGKILL loses less than a second of the recording.
FLUSH_S = 0.9
FLUSH_TIMEOUT_S = 5.0      # a sink that takes longer to accept a flush has failed
PAIRED = [f"velocity/{a}" for a in AXES] + [f"com_cop/{a}" for a in AXES] + ["theta", "handle"]
ROBOTS = ("", "compare/")    # entity prefixes: the first robot, side by side's second
EVENT_LEVELS = {"fall": "WARN", "unstable": "ERROR", "policy": "ERROR", "push": "INFO", "mode": "INFO"}


def blueprint() -> rrb.Blueprint:
    """Estimate and truth of each quantity share one plot; commands, actions and events beside."""
    def pair(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name)

    return rrb.Blueprint(rrb.Horizontal(
        # the 3D view follows the trunk, as the browser's camera does
        rrb.Spatial3DView(origin="world", name="robot",
                          eye_controls=rrb.EyeControls3D(tracking_entity="world/robot/trunk")),
        rrb.Vertical(*[pair(f"velocity/{a}", f"body velocity {a} (m/s)") for a in AXES], name="velocity"),
        rrb.Vertical(*[pair(f"com_cop/{a}", f"CoM-CoP {a} (m)") for a in AXES], name="CoM-CoP"),
        rrb.Vertical(pair("theta", "VHIP angle theta (rad)"), pair("handle", "handle length (m)"),
                     pair("command", "command"), name="pendulum"),
        rrb.Vertical(pair("action", "actions"), pair("joint_pos", "joint positions (rad)"),
                     rrb.TextLogView(origin="events", name="events"), name="robot"),
        column_shares=[3, 2, 2, 2, 2],
    ), collapse_panels=False)


class RerunLogger:
    """target: 'file' (an .rrd), 'serve' (the .rrd and a gRPC server on 127.0.0.1 that a Rerun
    viewer connects to), or 'off'.  When the file cannot be written any more (disk full, deleted)
    or reaches its cap, logging stops by itself: the reason goes to the log and to `on_stop`."""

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
        self.stopped: str | None = None      # why logging stopped by itself
        self.on_stop: Callable[[str], None] | None = None   # the app shows the reason in every tab
        self.viewer_url: str | None = None
        self.rec: rr.RecordingStream | None = None
        self._file: RrdFile | None = None
        self._pending: dict[str, list[StepReport]] = {}     # per robot: "" the first, "compare/" the second
        self._last_flush = time.monotonic()
        self._bodies: dict[str, list[str]] = {}
        if target == "off":
            return
        self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
        self._file = RrdFile(self.rrd_path)
        self.rec = rr.RecordingStream("tumbler_serve")
        sinks = [self._file.sink()]
        if target == "serve":
            server = rr.GrpcServerSink(bind_ip="127.0.0.1", port=grpc_port)
            self.viewer_url = server.uri
            sinks.append(server)
        try:
            self.rec.set_sinks(*sinks, default_blueprint=blueprint())
        finally:
            self._file.attached()
        self._log_styles()

    @property
    def enabled(self) -> bool:
        return self.rec is not None

    def _log_styles(self) -> None:
        rec = self.rec
        pair = rr.SeriesLines(colors=[ESTIMATE_RGB, TRUTH_RGB], names=["estimate", "truth"])
        for robot in ROBOTS:
            for path in PAIRED:
                rec.log(robot + path, pair, static=True)
            rec.log(robot + "command", rr.SeriesLines(names=["vx", "vy", "yaw rate"]), static=True)
            rec.log(robot + "action", rr.SeriesLines(names=list(names.JOINTS)), static=True)
            rec.log(robot + "joint_pos", rr.SeriesLines(names=list(names.JOINTS)), static=True)

    def log_model(self, model: mujoco.MjModel, ground=None, robot: str = "") -> None:
        """The robot's geoms under their bodies and the ground, static: logged once per model (a
        terrain change builds a new one), so each step only adds the body poses.  `robot`
        "compare/" is side by side's second robot, under world/compare/ (the ground is the first's)."""
        if self.rec is None:
            return
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        bodies = self._bodies[robot] = []
        for b in range(1, model.nbody):
            bodies.append(f"world/{robot}robot/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or b}")
        for g in range(model.ngeom):
            body = model.geom_bodyid[g]
            if body == 0:
                continue
            path = f"{bodies[body - 1]}/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or g}"
            shape = _primitive(model, g)
            if shape is None:
                continue
            w, x, y, z = model.geom_quat[g]
            rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=[x, y, z, w]), static=True)
            rec.log(path, shape, static=True)
        if not robot:
            rec.log("world/terrain", _terrain_mesh(ground), static=True)

    def log_step(self, r: StepReport, robot: str = "") -> None:
        """Queue one control step; steps go out in columns of BATCH_STEPS (one call per entity
        per batch instead of one per value: logging stays a small share of the 20 ms budget).
        `robot` "compare/" puts side by side's second robot under compare/ and world/compare/."""
        if self.rec is None:
            return
        pending = self._pending.setdefault(robot, [])
        pending.append(r)
        for event in r.events:
            self.log_event(event)
        if len(pending) >= BATCH_STEPS:
            self.flush()
        else:
            self.poll()

    def poll(self) -> None:
        """Once per loop tick: flush when FLUSH_S has passed, and stop if the file has failed."""
        if self.rec is None:
            return
        if self._file is not None and self._file.problem:
            self._give_up(self._file.problem)
        elif time.monotonic() - self._last_flush >= FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Send the queued steps and push everything logged so far into the file."""
        if self.rec is None:
            return
        self._last_flush = time.monotonic()
        try:
            queued = [steps for steps in self._pending.values() if steps]
            if queued and self._over_cap():
                self._stop_at_cap(queued[0][-1])
                return
            for robot, steps in self._pending.items():
                self._send(steps, robot)
            self._pending = {}
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001 - rerun raises assorted errors; logging stops, the app runs on
            self._give_up(f"Rerun logging failed: {type(exc).__name__}: {exc}")
            return
        if self._file is not None and self._file.problem:
            self._give_up(self._file.problem)

    def sync(self) -> None:
        """Flush, and wait until the file holds it all (tests, reading the file while it grows)."""
        self.flush()
        if self._file is not None:
            self._file.sync()

    def _send(self, steps: list[StepReport], robot: str = "") -> None:
        if not steps:
            return
        times = [rr.TimeColumn("step", sequence=[r.step for r in steps]),
                 rr.TimeColumn("sim_time", duration=[r.sim_time for r in steps])]

        def send(path: str, values) -> None:
            values = np.asarray(values, dtype=float).reshape(len(steps), -1)
            column = rr.Scalars.columns(scalars=values.ravel())
            if values.shape[1] > 1:
                column = column.partition([values.shape[1]] * len(steps))
            self.rec.send_columns(robot + path, indexes=times, columns=column)

        for i, a in enumerate(AXES):
            send(f"velocity/{a}", [(r.velocity_estimate[i], r.velocity_true[i]) for r in steps])
            send(f"com_cop/{a}", [(r.com_cop_estimate[i], r.com_cop_true[i]) for r in steps])
        send("theta", [(r.theta_estimate, r.theta_true) for r in steps])
        send("handle", [(r.handle_estimate, r.handle_true) for r in steps])
        send("command", [r.command for r in steps])
        send("action", [r.action for r in steps])
        send("joint_pos", [r.joint_pos for r in steps])
        send("upright", [float(r.upright) for r in steps])
        self._send_world(steps, times, robot)

    def _send_world(self, steps: list, times: list, robot: str = "") -> None:
        """Body poses, balance points and arrows and foot forces of a batch, one chunk per entity."""
        rec, k, bodies, world = self.rec, len(steps), self._bodies.get(robot, []), f"world/{robot}"
        if len(bodies) == len(steps[0].body_pos):
            pos = np.stack([r.body_pos for r in steps]).astype(np.float32)           # (k, nb, 3)
            quat = np.stack([r.body_quat for r in steps])[:, :, [1, 2, 3, 0]].astype(np.float32)
            for i, path in enumerate(bodies):
                rec.send_columns(path, indexes=times,
                                 columns=rr.Transform3D.columns(translation=pos[:, i], quaternion=quat[:, i]))
        markers = [r.markers for r in steps]
        points = np.stack([[m.com, m.cop] for m in markers]).astype(np.float32)       # (k, 2, 3)
        rec.send_columns(f"{world}balance", indexes=times,
                         columns=rr.Points3D.columns(positions=points.reshape(-1, 3)).partition([2] * k))
        origins = np.repeat(points[:, 1:2], 2, axis=1)
        vectors = np.stack([[m.com_cop_true, np.nan_to_num(m.com_cop_estimate)] for m in markers]).astype(np.float32)
        rec.send_columns(f"{world}com_cop", indexes=times,
                         columns=rr.Arrows3D.columns(origins=origins.reshape(-1, 3),
                                                     vectors=vectors.reshape(-1, 3)).partition([2] * k))
        feet = np.stack([r.feet_pos for r in steps]).astype(np.float32)
        force = np.zeros_like(feet)
        force[:, :, 2] = np.stack([r.feet_force for r in steps]) / 200.0
        rec.send_columns(f"{world}contact_forces", indexes=times,
                         columns=rr.Arrows3D.columns(origins=feet.reshape(-1, 3),
                                                     vectors=force.reshape(-1, 3)).partition([4] * k))

    def _over_cap(self) -> bool:
        return self.max_bytes is not None and self._file is not None and self._file.bytes_written >= self.max_bytes

    def _stop_at_cap(self, last: StepReport) -> None:
        text = (f"{self.rrd_path} reached its {self.max_bytes / 1e6:.0f} MB cap; Rerun logging stopped "
                f"(restart tumbler serve, or raise --rrd-max-mb)")
        log.warning(text)
        self.rec.set_time("step", sequence=last.step)
        self.rec.set_time("sim_time", duration=last.sim_time)
        self.rec.log("events", rr.TextLog(f"[rerun] {text}", level="WARN"))
        self._pending = {}
        self.capped = True
        self.close()
        self._stopped(text)

    def _give_up(self, problem: str) -> None:
        """The file (or a sink) failed: drop the recording, keep the app running, say so."""
        text = f"{problem}; Rerun logging stopped, the simulation goes on (restart tumbler serve to record again)"
        log.error(text)
        self._pending = {}
        rec, self.rec = self.rec, None
        try:
            if rec is not None:
                rec.disconnect()    # the pipe still drains, so this cannot hang on the failed file
        except Exception:  # noqa: BLE001 - already failed; the reason is logged above
            log.debug("disconnecting the failed recording", exc_info=True)
        if self._file is not None:
            self._file.close()
        self._stopped(text)

    def _stopped(self, text: str) -> None:
        self.stopped = text
        if self.on_stop is not None:
            self.on_stop(text)

    def log_event(self, e: Event) -> None:
        if self.rec is None:
            return
        self.rec.set_time("step", sequence=e.step)
        self.rec.set_time("sim_time", duration=e.sim_time)
        self.rec.log("events", rr.TextLog(f"[{e.kind}] {e.text}", level=EVENT_LEVELS.get(e.kind, "INFO")))
        if e.kind == "push" and "at" in e.data:
            if "kick" in e.data:       # a click push: a force over 0.1 s, its intended kick
                kick = np.array([*e.data["kick"][:2], 0.0])
            else:
                kick = np.array([*e.data["velocity_after"], 0.0]) - np.array([*e.data["velocity_before"], 0.0])
            self.rec.log("world/pushes", rr.Arrows3D(origins=[np.asarray(e.data["at"]) - 0.5 * kick],
                                                     vectors=[0.5 * kick], colors=[(220, 30, 30)]))

    def close(self) -> None:
        if self.rec is not None:
            self.flush()
        if self.rec is not None:
            rec, self.rec = self.rec, None
            rec.disconnect()
        if self._file is not None:
            self._file.close()


def _primitive(model: mujoco.MjModel, g: int):
    """A Rerun primitive for a geom, in the geom's own frame (None for kinds not drawn)."""
    kind, size = model.geom_type[g], model.geom_size[g]
    rgba = (np.asarray(model.geom_rgba[g]) * 255).astype(np.uint8)
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[rgba])
    if kind == G.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba])
    if kind in (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER):
        # Rerun's capsules run along +z from the origin: shift by half the length
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                             colors=[rgba])
    if kind == G.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[rgba])
    return None


def _terrain_mesh(ground, half: float = 5.0, step: float = 0.1) -> rr.Mesh3D:
    """The ground within 5 m of the start as a mesh sampled every 10 cm from GroundHeight (a flat
    square without one): small enough that the 3D view opens framed on the robot."""
    x = np.arange(-half, half + 1e-9, step)
    gx, gy = np.meshgrid(x, x)
    gz = np.zeros_like(gx) if ground is None else ground(gx, gy)
    vertices = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3).astype(np.float32)
    n = len(x)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n, i.ravel() + n + 1
    triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.uint32)
    return rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles,
                     vertex_colors=np.tile(np.array([[140, 153, 140]], np.uint8), (len(vertices), 1)))
