"""The `tumbler serve` application: a viser server, the live simulation and the real-time loop
that ties them together.

Threads: viser serves the page and runs GUI callbacks on its own threads; the loop (`run`) owns
the simulation.  Callbacks only queue requests (Inbox) or flip flags, so the loop is the one
writer of MjData and of the scene, and nothing a user clicks can stop it."""
from __future__ import annotations

import collections
import logging
import threading
import time
from pathlib import Path

import mujoco
import numpy as np
import viser

from ..sim.timing import CONTROL_DT
from .compare import CompareError, CompareRobot, check_compare, same_point
from .inbox import Inbox
from .notices import Notifier
from .pacing import RateMeter, RealTimeClock, check_speed, ticks_for
from .panel import ControlPanel, PanelActions
from .policies import MODE_LABELS, ModeCheckpoint, better_for_terrain, load_file, paper_success, survey
from .readouts import LoopStatus, Readouts
from .replay import FALL_LEAD_S, LiveSnapshot, Replay, ReplayBuffer
from .rerun_log import RerunLogger
from .scene import CAMERA_OFFSET, SIDE_BY_SIDE_CAMERA_OFFSET, RobotScene
from .simulation import Event, LiveSimulation, StepReport

log = logging.getLogger(__name__)

READOUT_PERIOD_S = 0.2            # numbers and plots refresh at 5 Hz
# Events that also pop up in every tab: (title, colour).  Falls and recoveries only go to the
# event log and the counters: an undertrained policy can fall every second.
EVENT_NOTICES = {
    "unstable": ("Simulation reset", "yellow"),
    "mode": ("Mode switched", "blue"),
    "terrain": ("Terrain changed", "blue"),
    "checkpoint": ("Checkpoint swapped", "blue"),
    "policy": ("Policy failed", "red"),
}


class PortInUse(RuntimeError):
    pass


def _viser_event_race(server: viser.ViserServer, exc: RuntimeError) -> bool:
    """viser 1.1's message buffer sets its asyncio.Event from the caller's thread as well as on
    its event loop, and the two can race ("deque mutated during iteration", once in 35 min of a
    3-tab soak).  The message is queued before it raises, and the next frame, 20 ms later, sends
    every pose again; but a waiter the raising set() skipped would sleep until the event is
    cleared, so it is cleared and set again on viser's loop (private attributes: a no-op if they
    change).  Logged, not shown to the user."""
    if str(exc) != "deque mutated during iteration":
        return False
    buffer = getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)
    event, loop = getattr(buffer, "message_event", None), getattr(buffer, "event_loop", None)
    if event is not None and loop is not None:
        loop.call_soon_threadsafe(lambda: (event.clear(), event.set()))
    log.warning("viser's message event raced with its event loop; one frame was cut short")
    return True


# a terrain where the mode's best file stays up in fewer of its paper-suite runs gets a warning
WEAK_ON_TERRAIN = 0.5


class TumblerApp:
    def __init__(self, checkpoints: dict[str, ModeCheckpoint], mode: str, terrain: str,
                 host: str = "127.0.0.1", port: int = 8080, rerun: RerunLogger | None = None,
                 checkpoint_dir: Path | None = None, compare: ModeCheckpoint | None = None):
        self.checkpoints = checkpoints
        self.default_checkpoints = dict(checkpoints)   # the files the server started with, one per mode
        self.rerun = rerun or RerunLogger("off", "")
        policies = {m: e.policy for m, e in checkpoints.items() if e.available}
        self.sim = LiveSimulation(policies, mode, terrain)   # before the server: fail before binding
        if compare is not None:
            check_compare(compare, mode)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if port != 0 and self.server.get_port() != port:
            # viser quietly takes the next free port; a user who asked for this one must know
            bound = self.server.get_port()
            self.server.stop()
            raise PortInUse(f"port {port} on {host} is in use (viser would have moved to {bound})")
        self.server.gui.configure_theme(control_width="medium", show_share_button=False,
                                        brand_color=(20, 110, 140))
        self.server.gui.set_panel_label("TumblerNet · Unitree Go1")
        self.notifier = Notifier(self.server)
        self.rerun.on_stop = lambda text: self.notifier.show("Rerun logging stopped", text, color="red",
                                                             seconds=None, sticky=True)
        self.inbox = Inbox()
        self.readouts = Readouts(self.server)
        # the picker lists every *.pt under the checkpoints folder (that of <mode>.pt unless given)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else \
            Path(next(iter(checkpoints.values())).path).parent
        self.checkpoint_files = survey(self.checkpoint_dir)
        self.fit_checkpoints = True    # "best policy for the terrain": the panel's box, ticked at start
        self.panel = ControlPanel(self.server, self.notifier, self._actions(), dict(checkpoints), mode, terrain,
                                  self.checkpoint_files, self.checkpoint_dir,
                                  compare=compare.path if compare is not None else None)
        self.scene = RobotScene(self.server, self.sim.model)
        self.rerun.log_model(self.sim.model, self.sim.ground)   # the robot's geoms; re-logged with each terrain
        self.compare: CompareRobot | None = None       # side-by-side mode's second robot
        self.compare_scene: RobotScene | None = None
        self._compare_replay: Replay | None = None
        self._compare_snapshot: LiveSnapshot | None = None
        self._model_version = self.sim.model_version
        self.speed = 1.0
        self._steps_per_tick = 1
        self.clock = RealTimeClock(CONTROL_DT)
        self.sim_rate, self.frame_rate = RateMeter(), RateMeter()
        self.paused = False
        self.held_ticks = 0           # loop ticks that did not advance the live run
        self._single_steps = 0
        self._see_through = True
        self._next_readout = 0.0
        self._stop = threading.Event()
        self.counts = collections.Counter()
        self.events: collections.deque[Event] = collections.deque(maxlen=2000)   # read by tests
        self.last_report: StepReport | None = None
        self.rng = np.random.default_rng()
        self.replay_buffer = ReplayBuffer()     # the last 30 s, one frame per control step
        self.replay: Replay | None = None      # the playback while one runs (the live run is paused)
        self._live_snapshot: LiveSnapshot | None = None
        self._readouts_snapshot = None
        self._replay_drawn = -1                # frame index last drawn / shown in the readouts
        self._replay_readout = -1
        self.server.scene.on_click()(self.on_scene_click)
        self._fit_checkpoint(mode)     # `--terrain uneven8` starts on the file that measured best there
        if compare is not None:
            self.set_compare(compare)

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    # --- what the panel may ask (each queued for the loop) -----------------------------------
    def _actions(self) -> PanelActions:
        post = self.inbox.post
        live = self._live
        return PanelActions(
            push=lambda direction, strength: post("push", live(lambda: self._push(direction, strength))),
            reset=lambda: post("reset", live(self._reset)),
            set_mode=lambda mode: post(f"switch to {mode}", live(lambda: self._set_mode(mode))),
            set_terrain=lambda name: post(f"terrain {name}", live(lambda: self._set_terrain(name))),
            set_paused=self._set_paused,
            single_step=lambda: post("single step", live(self._queue_single_step)),
            set_speed=lambda speed: post(f"speed {speed:g}x", lambda: self.set_speed(speed)),
            replay=lambda from_fall: post("replay last fall" if from_fall else "replay",
                                          lambda: self.start_replay(from_fall)),
            replay_play_pause=lambda: post("replay play / pause", self.replay_play_pause),
            replay_seek=lambda seconds: post("replay scrub", lambda: self.replay_seek(seconds)),
            leave_replay=lambda: post("leave replay", self.leave_replay),
            pick_checkpoint=self.pick_checkpoint,
            set_compare=self.pick_compare,
            set_fit_checkpoint=lambda on: post("best policy for the terrain", live(lambda: self.set_fit_checkpoint(on))),
        )

    # --- side by side ---------------------------------------------------------------------
    def pick_compare(self, path: Path | None) -> bool:
        """The compare dropdown (viser thread): load the file here, then start side by side on the
        loop; None ends it.  A file that does not load or drives another mode is refused."""
        if path is None:
            self.inbox.post("side by side off", self._live(lambda: self.set_compare(None)))
            return True
        entry = load_file(self.sim.mode, Path(path))
        if not entry.available:
            self.notifier.show("Compare refused", entry.problem, color="red", seconds=8.0)
            self.inbox.post("compare back", lambda: self.panel.show_compare(
                self.compare.entry.path if self.compare else None))
            return False
        self.inbox.post(f"compare with {entry.path.name}", self._live(lambda: self.set_compare(entry)))
        return True

    def set_compare(self, entry: ModeCheckpoint | None) -> None:
        """Loop thread: a second robot beside the first (both start again from their reset), or
        none.  The file must hold a policy of the mode the first robot drives."""
        if self.compare_scene is not None:
            self.compare_scene.remove()
        self.compare, self.compare_scene = None, None
        if entry is not None:
            try:
                check_compare(entry, self.sim.mode)
            except CompareError as exc:
                self.notifier.show("Compare refused", str(exc), color="red", seconds=8.0)
                entry = None
        if entry is not None:
            self.compare = CompareRobot(entry, self.sim, self.panel._label(entry.path))
            self.compare_scene = self.scene.twin(self.compare.sim.model)
            self.compare_scene.set_see_through(self._see_through)
            self.rerun.log_model(self.compare.sim.model, robot="compare/")
            self.sim.reset("side by side")      # both start together
        self.scene.set_view(SIDE_BY_SIDE_CAMERA_OFFSET if entry is not None else CAMERA_OFFSET)
        self.replay_buffer.clear()
        self.panel.show_compare(entry.path if entry is not None else None)

    def _reset(self) -> None:
        self.sim.reset("reset button")
        if self.compare is not None:
            self.compare.sim.reset("reset button")

    def pick_checkpoint(self, mode: str, path: Path) -> bool:
        """The picker (viser thread): load the file here, off the loop, then swap it in on the loop.
        A file that does not load, or holds another mode's policy, is refused with the reason and
        the policy in use keeps running.  True when the swap was queued."""
        entry = load_file(mode, Path(path))
        if entry.available and self.fit_checkpoints:
            # a file picked by hand stays, whatever the terrain
            self.inbox.post("best policy for the terrain off", lambda: self.panel.show_fit_checkpoints(False))
            self.fit_checkpoints = False
        if not entry.available:
            in_use = self.checkpoints[mode]
            keeps = f"{in_use.path.name} stays in use" if in_use.available else "the mode stays unavailable"
            self.notifier.show("Checkpoint refused", f"{mode}: {entry.problem}; {keeps}", color="red", seconds=8.0)
            self.inbox.post("picker back", lambda: self.panel.show_checkpoint(mode, self.checkpoints[mode]))
            return False
        self.inbox.post(f"use {entry.path.name} for {mode}", lambda: self._use_checkpoint(entry))
        return True

    def _use_checkpoint(self, entry: ModeCheckpoint) -> None:
        self.checkpoints[entry.mode] = entry
        self.sim.replace_policy(entry.mode, entry.policy, self.panel._label(entry.path))
        self.panel.show_checkpoint(entry.mode, entry)

    def _live(self, request):
        """A request that changes the live simulation ends a replay first (back to the live state)."""
        def run():
            if self.replay is not None:
                self.leave_replay()
            return request()
        return run

    def _push(self, direction, strength: float) -> None:
        if direction is None:
            angle = self.rng.uniform(-np.pi, np.pi)
            direction = np.array([np.cos(angle), np.sin(angle)])
        self.sim.push(direction, strength)
        if self.compare is not None:     # the same kick in its own heading frame
            self.compare.sim.push(direction, strength)

    def on_scene_click(self, event) -> None:
        """A click in the 3D view (viser thread): queue a push where its ray meets the robot, along
        the ray's horizontal part, as strong as the push slider.  The ray is in viser's world,
        which the follow camera shifts: it is moved back into simulation coordinates here, with
        the shift drawn now (it moves by millimetres a frame)."""
        origin = self.scene.to_simulation(event.ray_origin)
        direction = np.asarray(event.ray_direction, dtype=float).reshape(3)
        strength = self.panel._strength()
        self.inbox.post("click push", lambda: self._click_push(origin, direction, strength))

    def _click_push(self, origin: np.ndarray, direction: np.ndarray, strength: float) -> bool:
        """Push where the ray hits the robot; a ray that misses it (ground, sky) or looks straight
        down (no horizontal part) does nothing, and so does a click on a replay.  True when it pushed."""
        if self.replay is not None:
            return False
        horizontal = direction[:2]
        length = float(np.linalg.norm(horizontal))
        if not np.isfinite(length) or length < 1e-6 * max(float(np.linalg.norm(direction)), 1e-12):
            return False
        hit = self.sim.ray_hit(origin, direction)
        twin = self.compare
        twin_hit = twin.sim.ray_hit(origin, direction) if twin is not None else None
        if twin_hit is not None and (hit is None or np.linalg.norm(twin_hit[1] - origin)
                                     < np.linalg.norm(hit[1] - origin)):
            # the compare robot was clicked: the first gets the same push at the same point
            body, point = twin_hit
            twin.sim.push_at(body, point, horizontal, strength)
            self.sim.push_at(body, same_point(twin.sim, self.sim, body, point), horizontal, strength)
            return True
        if hit is None:
            return False
        body, point = hit
        self.sim.push_at(body, point, horizontal, strength)    # its event shows the arrow (_handle)
        if twin is not None:
            twin.sim.push_at(body, same_point(self.sim, twin.sim, body, point), horizontal, strength)
        return True

    def _show_push(self, event: Event, scene: RobotScene | None = None) -> None:
        """The red arrow, for a moment, ending where a push landed (live, or passed in a replay)."""
        data = event.data
        if "at" not in data:
            return
        kick = data["kick"] if "kick" in data else np.subtract(data["velocity_after"], data["velocity_before"])
        kick = np.asarray(kick, dtype=float)[:2]
        if np.linalg.norm(kick) > 1e-9:
            (scene or self.scene).show_push(np.asarray(data["at"], dtype=float), kick)

    def _set_mode(self, mode: str) -> None:
        self._fit_checkpoint(mode)
        self.sim.set_mode(mode)
        self.panel.show_mode(self.sim.mode)
        refused = self.compare.set_mode(mode) if self.compare is not None else None
        if refused:
            self.notifier.show("Compare robot stays", refused, color="yellow", seconds=6.0)

    def _set_terrain(self, name: str) -> None:
        try:
            self.sim.set_terrain(name)
            if self.compare is not None:
                self.compare.set_terrain(self.sim.terrain)
        finally:
            self.panel.terrain.value = self.sim.terrain   # a failed change shows the terrain in use
        self._fit_checkpoint(self.sim.mode)

    def set_fit_checkpoint(self, on: bool) -> None:
        """The "best policy for the terrain" box (loop thread); ticked, it applies at once."""
        self.fit_checkpoints = bool(on)
        if self.fit_checkpoints:
            self._fit_checkpoint(self.sim.mode)

    def _fit_checkpoint(self, mode: str) -> None:
        """Drive `mode` with the file whose card's paper suite measured clearly best on this
        terrain: the default files are the flat-ground ones, so on uneven ground the hind legs
        would fall.  The mode's default file stays unless another beats it by the margin; on a
        terrain no card measured, the file in use stays.  With the box unticked, only suggest it."""
        terrain, in_use, default = self.sim.terrain, self.checkpoints[mode], self.default_checkpoints[mode]
        if not self.fit_checkpoints:
            found = better_for_terrain(mode, terrain, in_use, self.checkpoint_files)
            if found is not None:
                f, value, current = found
                now = f"{current:.2f}" if current is not None else "not measured"
                self.notifier.show(f"A better {mode} policy for {terrain}",
                                   f"{f.label} stayed up in {value:.2f} of its paper-suite runs on {terrain} "
                                   f"(the one in use: {now}). Pick it under Checkpoints, or compare side by side.",
                                   color="blue", seconds=10.0)
            return
        found = better_for_terrain(mode, terrain, default, self.checkpoint_files)
        if found is not None:
            target, value = load_file(mode, found[0].path), found[1]
        else:
            target, value = default, paper_success(default.card, terrain) if default.available else None
        if value is None:
            return
        if value < WEAK_ON_TERRAIN:
            # no file of this mode holds up here: say so, rather than let the falls look like a bug
            self.notifier.show(f"{MODE_LABELS[mode]} fall on {terrain}",
                               f"the best {mode} file measured stays up in {value:.2f} of its paper-suite runs here; "
                               f"after a fall the quad policy gets the robot up and it tries again.",
                               color="yellow", seconds=10.0)
        if not target.available or (in_use.available and target.path.resolve() == in_use.path.resolve()):
            return
        was = "none in use"
        if in_use.available:
            before = paper_success(in_use.card, terrain)
            was = f"{self.panel._label(in_use.path)}: " + (f"{before:.2f}" if before is not None else "not measured")
        self._use_checkpoint(target)
        self.notifier.show(f"{MODE_LABELS[mode]} now on {self.panel._label(target.path)}",
                           f"the file that stayed up best on {terrain} in the paper suite ({value:.2f} at step "
                           f"1000; {was}). Untick \"Best policy for the terrain\" to keep one file.",
                           color="blue", seconds=10.0)

    def set_speed(self, speed: float) -> None:
        """Pace the loop at `speed` x real time (pacing.SPEEDS)."""
        self.speed = check_speed(float(speed))
        self._steps_per_tick, self.clock.period = ticks_for(self.speed, CONTROL_DT)
        self.clock.restart()

    # --- instant replay (loop thread) -----------------------------------------------------
    def start_replay(self, from_fall: bool = False) -> bool:
        """Pause the live run and play back the buffer from its start, or from FALL_LEAD_S before
        the newest fall in it.  Already replaying: just jump there.  False when there is nothing
        to show (a notice says why)."""
        frames = self.replay.frames if self.replay is not None else self.replay_buffer.frames
        if not frames:
            self.notifier.show("Nothing to replay", "no simulation steps recorded yet", color="yellow")
            return False
        start = 0
        if from_fall:
            oldest = frames[0].sim_time
            fall = next((e for e in reversed(self.events) if e.kind == "fall" and e.sim_time >= oldest), None)
            if fall is None:
                self.notifier.show("No fall to replay", f"no fall in the last {frames[-1].sim_time - oldest:.0f} s",
                                   color="yellow")
                return False
            start = fall.sim_time - FALL_LEAD_S
        if self.replay is None:
            self._live_snapshot = LiveSnapshot.take(self.sim.model, self.sim.data, self.sim.controller, self.paused)
            self._readouts_snapshot = self.readouts.snapshot()
            self.replay = Replay(self.sim.model, frames)
            twin = self.compare
            if twin is not None and twin.replay_buffer.frames:   # recorded in step with the first robot
                self._compare_snapshot = LiveSnapshot.take(twin.sim.model, twin.sim.data, twin.sim.controller, False)
                self._compare_replay = Replay(twin.sim.model, twin.replay_buffer.frames)
            self.paused = True
        replay = self.replay
        replay.seek(replay.index_at(start) if from_fall else 0)
        replay.playing = True
        self._replay_drawn = self._replay_readout = -1
        self.clock.restart()
        return True

    def replay_seek(self, seconds_from_end: float) -> None:
        """The scrubber: show the frame that many seconds (<= 0) before the pause; playback stops."""
        if self.replay is not None:
            self.replay.seek_from_end(float(seconds_from_end))
            self.replay.playing = False

    def replay_play_pause(self) -> None:
        replay = self.replay
        if replay is None:
            return
        if not replay.playing and replay.index == len(replay.frames) - 1:
            replay.seek(0)                     # played to the end: play again from the start
        replay.playing = not replay.playing
        self.clock.restart()

    def leave_replay(self) -> None:
        """Back to live: the paused live state exactly as it was, and running again if it ran."""
        if self.replay is None:
            return
        snapshot = self._live_snapshot
        snapshot.restore(self.sim.model, self.sim.data, self.sim.controller)
        if self._compare_replay is not None and self.compare is not None:
            twin = self.compare.sim
            self._compare_snapshot.restore(twin.model, twin.data, twin.controller)
        self._compare_replay, self._compare_snapshot = None, None
        self.readouts.restore(self._readouts_snapshot)
        self.replay, self._live_snapshot, self._readouts_snapshot = None, None, None
        self.paused = snapshot.was_paused
        self.panel.show_replay(False)
        self.clock.restart()
        self._draw()

    def _tick_replay(self, rebuilt: bool) -> None:
        replay = self.replay
        shown = replay.index
        replay.advance(self._steps_per_tick)
        for played, scene in ((replay, self.scene), (self._compare_replay, self.compare_scene)):
            for frame in played.frames[shown + 1: replay.index + 1] if played is not None else ():
                for event in frame.report.events:      # pushes played past
                    if event.kind == "push":
                        self._show_push(event, scene)
        self.panel.show_replay(True, replay.seconds_from_end, replay.duration, replay.playing)
        # a frame stopped on (scrubbed to, or the end) is always drawn; one played past may be skipped
        behind = replay.playing and self.clock.behind() >= CONTROL_DT
        if (replay.index != self._replay_drawn or rebuilt) and not behind:
            self._replay_drawn = replay.index
            report = replay.frame.report
            with self.server.atomic():
                self.scene.update(replay.data, report.markers)
                twin = self._compare_replay
                if twin is not None and self.compare_scene is not None:
                    twin.seek(min(replay.index, len(twin.frames) - 1))
                    self.compare_scene.update(twin.data, twin.frame.report.markers)
                self._follow(replay.data, twin.data if twin is not None and self.compare_scene is not None else None)
            self.frame_rate.add()

    def _replay_text(self) -> str:
        r = self.replay
        if r is None:
            return ""
        return (f"{'playing' if r.playing else 'stopped'} at {r.seconds_from_end:+.2f} s of {r.duration:.1f} s "
                f"(t = {r.frame.sim_time:.2f} s)")

    def _set_paused(self, paused: bool) -> None:
        self.paused = paused

    def _queue_single_step(self) -> None:
        self._single_steps += 1

    # --- the loop -------------------------------------------------------------------------
    def run(self, max_seconds: float | None = None) -> None:
        """Run in real time until stop() (or for max_seconds of wall-clock time)."""
        deadline = None if max_seconds is None else time.monotonic() + max_seconds
        self.clock.restart()
        while not self._stop.is_set() and (deadline is None or time.monotonic() < deadline):
            try:
                self.tick()
            except RuntimeError as exc:
                if not _viser_event_race(self.server, exc):
                    self.notifier.error("simulation loop", exc)
            except Exception as exc:  # noqa: BLE001 - the loop reports and keeps serving
                self.notifier.error("simulation loop", exc)
            self.clock.wait()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.rerun.close()
        self.server.stop()

    def tick(self) -> None:
        """One 20 ms tick: run queued requests, advance one control step, draw, refresh."""
        self.inbox.run_pending(self.notifier.error)
        rebuilt = self._sync_scene_with_model()
        self._sync_view_options()
        stepped = False
        if self.replay is not None:
            self._tick_replay(rebuilt)
        elif not self.paused or self._single_steps > 0:
            steps = 1 if self.paused else self._steps_per_tick
            self._single_steps = max(0, self._single_steps - 1)
            for _ in range(steps):
                command = self.panel.command()
                self._handle(self.sim.step(command))
                if self.compare is not None:
                    self._handle_compare(self.compare.step(command))
            stepped = True
        if not stepped:
            self.held_ticks += 1      # paused or replaying: `tumbler soak` rates such intervals apart
        # Drawing is skipped while the loop runs late, so physics keeps real time first.
        if (stepped or rebuilt) and self.replay is None and self.clock.behind() < CONTROL_DT:
            self._draw()
        now = time.monotonic()
        if now >= self._next_readout:
            self._next_readout = now + READOUT_PERIOD_S
            if self.replay is not None and self.replay.index != self._replay_readout:
                self._replay_readout = self.replay.index
                self.readouts.show_replay(self.replay.reports_until_now(self.readouts.history_steps))
            self.readouts.refresh(self._status())
        self.rerun.poll()          # the .rrd flushed at least once a second, paused too

    def _handle(self, report: StepReport) -> None:
        self.last_report = report
        self.replay_buffer.record(self.sim.model, self.sim.data, report)
        self.sim_rate.add(CONTROL_DT)
        self.readouts.record(report)
        self.readouts.add_events(report.events)
        self.rerun.log_step(report)
        for event in report.events:
            if event.kind == "mode":   # a hind <-> front switch finishes on its own, after quad
                self.panel.show_mode(report.mode)
            self.events.append(event)
            self.counts[event.kind] += 1
            if event.kind == "push":
                self._show_push(event)
            log.info("event: %s", event.text)
            if event.kind in EVENT_NOTICES:
                title, colour = EVENT_NOTICES[event.kind]
                self.notifier.show(title, event.text, color=colour, seconds=4.0)

    def _handle_compare(self, report: StepReport) -> None:
        """The compare robot's step: its events in the log (marked "compare:"), its push arrows."""
        self.readouts.add_events(report.events)
        self.rerun.log_step(report, robot="compare/")
        for event in report.events:
            self.events.append(event)
            log.info("event: %s", event.text)
            if event.kind == "push":
                self._show_push(event, self.compare_scene)
            elif event.kind in ("unstable", "policy"):
                title, colour = EVENT_NOTICES[event.kind]
                self.notifier.show(title, event.text, color=colour, seconds=4.0)

    def _draw(self) -> None:
        report = self.last_report
        with self.server.atomic():
            self.scene.update(self.sim.data, report.markers if report else None)
            if self.compare is not None:
                twin = self.compare.last_report
                self.compare_scene.update(self.compare.sim.data, twin.markers if twin else None)
            self._follow(self.sim.data, self.compare.sim.data if self.compare is not None else None)
        self.frame_rate.add()

    def _follow(self, data: mujoco.MjData, twin: mujoco.MjData | None) -> None:
        """Keep the robot, or side by side's two robots, in view: the camera follows their midpoint."""
        xy = data.xpos[self.sim.trunk_id][:2]
        if twin is not None:
            xy = (xy + twin.xpos[self.sim.trunk_id][:2]) / 2
        self.scene.center_on(xy, float(self.sim.ground(xy[0], xy[1])))

    def _sync_scene_with_model(self) -> bool:
        if self.compare is not None and self.compare.model_version != self.compare.sim.model_version:
            self.compare.model_version = self.compare.sim.model_version
            self.compare_scene.rebuild(self.compare.sim.model)
            self.compare_scene.set_see_through(self._see_through)
            self.rerun.log_model(self.compare.sim.model, robot="compare/")
        if self.sim.model_version == self._model_version:
            return False
        self._model_version = self.sim.model_version
        self.replay_buffer.clear()             # frames of another model cannot be replayed on this one
        self.scene.rebuild(self.sim.model)
        self.rerun.log_model(self.sim.model, self.sim.ground)
        self.scene.set_see_through(self._see_through)
        self.readouts.clear_history()
        self.clock.restart()   # a rebuild takes a while; do not race to catch up afterwards
        return True

    def _sync_view_options(self) -> None:
        self.scene.follow = bool(self.panel.follow.value)
        self.scene.show_velocity = bool(self.panel.velocity_arrows.value)
        self.scene.show_cop = bool(self.panel.cop_marker.value)
        self.scene.show_foot_forces = bool(self.panel.foot_forces.value)
        self.scene.show_support = bool(self.panel.support_polygon.value)
        if self.compare_scene is not None:
            for name in ("show_velocity", "show_cop", "show_foot_forces", "show_support"):
                setattr(self.compare_scene, name, getattr(self.scene, name))
        see_through = bool(self.panel.see_through.value)
        if see_through != self._see_through:
            self._see_through = see_through
            self.scene.set_see_through(see_through)
            if self.compare_scene is not None:
                self.compare_scene.set_see_through(see_through)

    def _status(self) -> LoopStatus:
        return LoopStatus(
            terrain=self.sim.terrain, paused=self.paused, real_time_factor=self.sim_rate.rate(), speed=self.speed,
            frame_rate=self.frame_rate.rate(), policy_verdict=self.checkpoints[self.sim.mode].verdict(),
            falls=self.counts["fall"], recoveries=self.counts["recovery"], unstable_resets=self.counts["unstable"],
            replay=self._replay_text(), compare=self.compare.status_line() if self.compare is not None else "")
