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

import numpy as np
import viser

from ..sim.timing import CONTROL_DT
from .inbox import Inbox
from .notices import Notifier
from .pacing import RateMeter, RealTimeClock, check_speed, ticks_for
from .panel import ControlPanel, PanelActions
from .policies import ModeCheckpoint
from .readouts import LoopStatus, Readouts
from .rerun_log import RerunLogger
from .scene import RobotScene
from .simulation import Event, LiveSimulation, StepReport

log = logging.getLogger(__name__)

READOUT_PERIOD_S = 0.2            # numbers and plots refresh at 5 Hz
# Events that also pop up in every tab: (title, colour).  Falls and recoveries only go to the
# event log and the counters: an undertrained policy can fall every second.
EVENT_NOTICES = {
    "unstable": ("Simulation reset", "yellow"),
    "mode": ("Mode switched", "blue"),
    "terrain": ("Terrain changed", "blue"),
}


class PortInUse(RuntimeError):
    pass


class TumblerApp:
    def __init__(self, checkpoints: dict[str, ModeCheckpoint], mode: str, terrain: str,
                 host: str = "127.0.0.1", port: int = 8080, rerun: RerunLogger | None = None):
        self.checkpoints = checkpoints
        self.rerun = rerun or RerunLogger("off", "")
        policies = {m: e.policy for m, e in checkpoints.items() if e.available}
        self.sim = LiveSimulation(policies, mode, terrain)   # before the server: fail before binding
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
        self.inbox = Inbox()
        self.readouts = Readouts(self.server)
        self.panel = ControlPanel(self.server, self.notifier, self._actions(), checkpoints, mode, terrain)
        self.scene = RobotScene(self.server, self.sim.model)
        self._model_version = self.sim.model_version
        self.speed = 1.0
        self._steps_per_tick = 1
        self.clock = RealTimeClock(CONTROL_DT)
        self.sim_rate, self.frame_rate = RateMeter(), RateMeter()
        self.paused = False
        self._single_steps = 0
        self._see_through = True
        self._next_readout = 0.0
        self._stop = threading.Event()
        self.counts = collections.Counter()
        self.events: collections.deque[Event] = collections.deque(maxlen=2000)   # read by tests
        self.last_report: StepReport | None = None
        self.rng = np.random.default_rng()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    # --- what the panel may ask (each queued for the loop) -----------------------------------
    def _actions(self) -> PanelActions:
        post = self.inbox.post
        return PanelActions(
            push=lambda direction, strength: post("push", lambda: self._push(direction, strength)),
            reset=lambda: post("reset", lambda: self.sim.reset("reset button")),
            set_mode=lambda mode: post(f"switch to {mode}", lambda: self._set_mode(mode)),
            set_terrain=lambda name: post(f"terrain {name}", lambda: self._set_terrain(name)),
            set_paused=self._set_paused,
            single_step=lambda: post("single step", self._queue_single_step),
            set_speed=lambda speed: post(f"speed {speed:g}x", lambda: self.set_speed(speed)),
        )

    def _push(self, direction, strength: float) -> None:
        if direction is None:
            angle = self.rng.uniform(-np.pi, np.pi)
            direction = np.array([np.cos(angle), np.sin(angle)])
        self.sim.push(direction, strength)

    def _set_mode(self, mode: str) -> None:
        self.sim.set_mode(mode)
        self.panel.show_mode(self.sim.mode)

    def _set_terrain(self, name: str) -> None:
        try:
            self.sim.set_terrain(name)
        finally:
            self.panel.terrain.value = self.sim.terrain   # a failed change shows the terrain in use

    def set_speed(self, speed: float) -> None:
        """Pace the loop at `speed` x real time (pacing.SPEEDS)."""
        self.speed = check_speed(float(speed))
        self._steps_per_tick, self.clock.period = ticks_for(self.speed, CONTROL_DT)
        self.clock.restart()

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
        if not self.paused or self._single_steps > 0:
            steps = 1 if self.paused else self._steps_per_tick
            self._single_steps = max(0, self._single_steps - 1)
            for _ in range(steps):
                self._handle(self.sim.step(self.panel.command()))
            stepped = True
        # Drawing is skipped while the loop runs late, so physics keeps real time first.
        if (stepped or rebuilt) and self.clock.behind() < CONTROL_DT:
            self._draw()
        now = time.monotonic()
        if now >= self._next_readout:
            self._next_readout = now + READOUT_PERIOD_S
            self.readouts.refresh(self._status())

    def _handle(self, report: StepReport) -> None:
        self.last_report = report
        self.sim_rate.add(CONTROL_DT)
        self.readouts.record(report)
        self.readouts.add_events(report.events)
        self.rerun.log_step(report)
        for event in report.events:
            if event.kind == "mode":   # a hind <-> front switch finishes on its own, after quad
                self.panel.show_mode(report.mode)
            self.events.append(event)
            self.counts[event.kind] += 1
            log.info("event: %s", event.text)
            if event.kind in EVENT_NOTICES:
                title, colour = EVENT_NOTICES[event.kind]
                self.notifier.show(title, event.text, color=colour, seconds=4.0)

    def _draw(self) -> None:
        report = self.last_report
        with self.server.atomic():
            self.scene.update(self.sim.data, report.markers if report else None)
            trunk = self.sim.data.xpos[self.sim.trunk_id]
            self.scene.center_on(trunk[:2], float(self.sim.ground(trunk[0], trunk[1])))
        self.frame_rate.add()

    def _sync_scene_with_model(self) -> bool:
        if self.sim.model_version == self._model_version:
            return False
        self._model_version = self.sim.model_version
        self.scene.rebuild(self.sim.model)
        self.rerun.log_model(self.sim.model, self.sim.ground)
        self.scene.set_see_through(self._see_through)
        self.readouts.clear_history()
        self.clock.restart()   # a rebuild takes a while; do not race to catch up afterwards
        return True

    def _sync_view_options(self) -> None:
        self.scene.follow = bool(self.panel.follow.value)
        self.scene.show_velocity = bool(self.panel.velocity_arrows.value)
        see_through = bool(self.panel.see_through.value)
        if see_through != self._see_through:
            self._see_through = see_through
            self.scene.set_see_through(see_through)

    def _status(self) -> LoopStatus:
        return LoopStatus(
            terrain=self.sim.terrain, paused=self.paused, real_time_factor=self.sim_rate.rate(), speed=self.speed,
            frame_rate=self.frame_rate.rate(), policy_verdict=self.checkpoints[self.sim.mode].verdict(),
            falls=self.counts["fall"], recoveries=self.counts["recovery"], unstable_resets=self.counts["unstable"])
