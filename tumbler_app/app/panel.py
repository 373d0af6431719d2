"""The control panel: drive sliders and keyboard keys, push buttons, the mode switch, terrain,
pause / step / reset, view options and the model cards.

All elements live on `server.gui`, so every open tab shows (and edits) the same values.  Buttons
never touch the simulation: they call the app's actions, which queue requests for the loop."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import viser

from ..robot import TERRAINS
from .notices import Notifier, guarded
from .policies import MODE_LABELS, MODES, ModeCheckpoint, card_markdown
from .pacing import SPEEDS, check_speed
from .simulation import PUSH_MAX, command_range

KEY_STEP = 0.1   # command change per key press
# Push buttons laid out as a compass around the robot's heading (x forward, y left).
PUSH_ROWS = (
    ("ahead", (("↖", (1, 1)), ("↑", (1, 0)), ("↗", (1, -1)))),
    ("sides", (("←", (0, 1)), ("Random", None), ("→", (0, -1)))),
    ("behind", (("↙", (-1, 1)), ("↓", (-1, 0)), ("↘", (-1, -1)))),
)
TERRAIN_LABELS = {"plane": "plane", "slope": "slope 20°", "uneven4": "the paper's uneven ±4 cm",
                  "uneven8": "uneven ±8 cm", "rough4": "rough ±4 cm (every 10 cm)", "rough8": "rough ±8 cm",
                  "hills": "hills ±10 cm", "soft": "soft ground", "mixed": "the training tiles"}


@dataclass
class PanelActions:
    """What the panel can ask of the app (each queues a request for the loop)."""
    push: Callable[[np.ndarray | None, float], None]   # heading-frame direction (None: random), m/s
    reset: Callable[[], None]
    set_mode: Callable[[str], None]
    set_terrain: Callable[[str], None]
    set_paused: Callable[[bool], None]
    single_step: Callable[[], None]
    set_speed: Callable[[float], None]


class ControlPanel:
    def __init__(self, server: viser.ViserServer, notifier: Notifier, actions: PanelActions,
                 checkpoints: dict[str, ModeCheckpoint], mode: str, terrain: str):
        self.server, self.notifier, self.actions = server, notifier, actions
        self.checkpoints = checkpoints
        gui = server.gui
        self.paused = False
        self.range_mode = mode
        self._add_drive(gui, mode)
        self._add_push(gui)
        self._add_mode(gui, mode)
        self._add_simulation(gui, terrain)
        self._add_view(gui)
        self._add_cards(gui)
        self._add_keys(gui)

    # --- what the loop reads --------------------------------------------------------------
    def command(self) -> np.ndarray:
        """(vx, vy, yaw rate) within the active mode's trained ranges whatever a client sent: a
        typed value outside them is clamped, the slider set to it, and a notice says so."""
        out = []
        for slider, (lo, hi) in zip(self.drive_sliders, command_range(self.range_mode)):
            try:
                value = float(np.nan_to_num(float(slider.value), nan=0.0))
            except (TypeError, ValueError):     # text typed into the number field
                value = 0.0
            clamped = float(np.clip(value, lo, hi))
            if clamped != slider.value:
                slider.value = clamped
                self.notifier.show("Command clamped", f"{slider.label}: {value:g} is outside the {self.range_mode} "
                                   f"policy's trained range [{lo:g}, {hi:g}]; set to {clamped:g}", color="yellow")
            out.append(clamped)
        return np.array(out)

    def set_ranges(self, mode: str) -> None:
        """Sliders span the trained range of the policy now driving (it changes with the mode)."""
        self.range_mode = mode
        for slider, (lo, hi) in zip(self.drive_sliders, command_range(mode)):
            value = float(np.clip(np.nan_to_num(slider.value, nan=0.0), lo, hi))
            slider.min, slider.max = float(lo), float(hi)
            slider.value = value

    # --- sections -------------------------------------------------------------------------
    def _guard(self, what: str):
        return guarded(self.notifier, what)

    def _add_drive(self, gui, mode: str) -> None:
        with gui.add_folder("Drive"):
            (vx, vy, yaw) = command_range(mode)
            slider = dict(step=0.05, initial_value=0.0)
            self.vx = gui.add_slider("Forward vx (m/s)", min=vx[0], max=vx[1], **slider)
            self.vy = gui.add_slider("Sideways vy (m/s)", min=vy[0], max=vy[1], **slider)
            self.yaw = gui.add_slider("Turn yaw (rad/s)", min=yaw[0], max=yaw[1], **slider)
            self.drive_sliders = (self.vx, self.vy, self.yaw)
            stop = gui.add_button("Stop (zero command)", icon=viser.Icon.PLAYER_STOP)
            stop.on_click(self._guard("stop")(lambda _: self.stop()))
            gui.add_markdown("Keys: **W/S** forward/back, **A/D** turn, **Q/E** sideways, **Space** stop, "
                             "**R** reset, **P** pause. Arrow keys orbit the view.")

    def _add_push(self, gui) -> None:
        with gui.add_folder("Push (velocity kick)"):
            self.push_strength = gui.add_slider("Strength (m/s)", min=0.1, max=PUSH_MAX, step=0.1, initial_value=1.0)
            gui.add_markdown("Arrows are relative to the robot's heading (↑ = push it forward).")
            directions = {label: d for _, row in PUSH_ROWS for label, d in row}
            for name, row in PUSH_ROWS:
                group = gui.add_button_group(name, options=[label for label, _ in row])

                @group.on_click
                @self._guard("push")
                def _(event, directions=directions) -> None:
                    d = directions[event.target.value]
                    self.actions.push(None if d is None else np.array(d, float), self._strength())

    def _strength(self) -> float:
        """The push slider's m/s within its range; a typed value outside it is clamped, with a notice."""
        raw = self.push_strength.value
        try:
            value = float(raw)
        except (TypeError, ValueError):
            value = float("nan")
        clamped = float(np.clip(np.nan_to_num(value, nan=self.push_strength.min), self.push_strength.min, PUSH_MAX))
        if clamped != value:
            self.push_strength.value = clamped
            self.notifier.show("Push strength clamped", f"{raw!r} is outside [{self.push_strength.min:g}, "
                               f"{PUSH_MAX:g}] m/s; set to {clamped:g}", color="yellow")
        return clamped

    def _add_mode(self, gui, mode: str) -> None:
        with gui.add_folder("Mode (swaps the policy live)"):
            self.mode_buttons = {}
            for m in MODES:
                entry = self.checkpoints[m]
                button = gui.add_button(MODE_LABELS[m], disabled=not entry.available)
                button.on_click(self._guard(f"switch to {m}")(lambda _, m=m: self.actions.set_mode(m)))
                self.mode_buttons[m] = button
            missing = [m for m in MODES if not self.checkpoints[m].available]
            if missing:
                gui.add_markdown("\n\n".join(
                    f"_{MODE_LABELS[m]} is disabled: {self.checkpoints[m].problem}_" for m in missing))
        self.show_mode(mode)

    def show_mode(self, mode: str) -> None:
        self.set_ranges(mode)
        for m, button in self.mode_buttons.items():
            active = m == mode
            button.color = "teal" if active else "gray"
            button.label = MODE_LABELS[m] + (" (active)" if active else "")

    def _add_simulation(self, gui, terrain: str) -> None:
        with gui.add_folder("Simulation"):
            self.terrain = gui.add_dropdown("Terrain", options=list(TERRAINS), initial_value=terrain)
            self.terrain.on_update(self._guard("terrain change")(lambda _: self.actions.set_terrain(self._terrain())))
            self.speed = gui.add_dropdown("Speed (x real time)", options=[f"{s:g}x" for s in SPEEDS],
                                          initial_value="1x")
            self.speed.on_update(self._guard("speed")(lambda _: self.actions.set_speed(self._speed())))
            self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.pause_button.on_click(self._guard("pause")(lambda _: self.toggle_pause()))
            self.step_button = gui.add_button("Step 20 ms", icon=viser.Icon.PLAYER_TRACK_NEXT, disabled=True)
            self.step_button.on_click(self._guard("single step")(lambda _: self.actions.single_step()))
            reset = gui.add_button("Reset robot", icon=viser.Icon.REFRESH)
            reset.on_click(self._guard("reset")(lambda _: self.actions.reset()))
            gui.add_markdown(" · ".join(f"`{k}` {v}" for k, v in TERRAIN_LABELS.items()))

    def _speed(self) -> float:
        value = str(self.speed.value).rstrip("x")
        try:
            return check_speed(float(value))
        except ValueError:
            raise ValueError(f"unknown speed {self.speed.value!r}") from None

    def _terrain(self) -> str:
        value = self.terrain.value
        if value not in TERRAINS:
            raise ValueError(f"unknown terrain {value!r}")
        return value

    def _add_view(self, gui) -> None:
        with gui.add_folder("View", expand_by_default=False):
            self.follow = gui.add_checkbox("Camera follows robot", initial_value=True)
            self.see_through = gui.add_checkbox("See-through robot", initial_value=True)
            self.velocity_arrows = gui.add_checkbox("Velocity arrows", initial_value=True)
            gui.add_markdown("<span style='color:#1e78ff'>■ truth</span> &nbsp; "
                             "<span style='color:#ff8c00'>■ estimate</span>: sphere = CoM, disc = CoP, "
                             "thick arrow = CoM−CoP, thin arrow = body velocity (0.5 s).")

    def _add_cards(self, gui) -> None:
        with gui.add_folder("Policies (model cards)", expand_by_default=False):
            for m in MODES:
                gui.add_markdown(card_markdown(self.checkpoints[m]))

    def _add_keys(self, gui) -> None:
        def nudge(slider, sign: float):
            def run(_):
                slider.value = float(np.clip(slider.value + sign * KEY_STEP, slider.min, slider.max))
            return run

        # Arrow keys stay viser's (they orbit the camera); W/A/S/D/Q/E also move viser's camera,
        # which the scene's camera follow undoes (see scene.py).
        keys = (("W", self.vx, 1), ("S", self.vx, -1), ("A", self.yaw, 1), ("D", self.yaw, -1),
                ("Q", self.vy, 1), ("E", self.vy, -1))
        for key, slider, sign in keys:
            command = gui.add_command(f"{slider.label} {'+' if sign > 0 else '-'}{KEY_STEP}", hotkey=key)
            command.on_trigger(self._guard(f"key {key}")(nudge(slider, sign)))
        for label, key, run in (("Stop", "space", lambda _: self.stop()),
                                ("Reset robot", "R", lambda _: self.actions.reset()),
                                ("Pause / resume", "P", lambda _: self.toggle_pause())):
            gui.add_command(label, hotkey=key).on_trigger(self._guard(label.lower())(run))

    # --- shared state changes -------------------------------------------------------------
    def stop(self) -> None:
        for slider in (self.vx, self.vy, self.yaw):
            slider.value = 0.0

    def toggle_pause(self) -> None:
        self.paused = not self.paused
        self.actions.set_paused(self.paused)
        self.pause_button.label = "Resume" if self.paused else "Pause"
        self.pause_button.icon = viser.Icon.PLAYER_PLAY if self.paused else viser.Icon.PLAYER_PAUSE
        self.step_button.disabled = not self.paused

