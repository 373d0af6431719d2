"""The control panel: drive sliders and keyboard keys, push buttons, the mode switch, terrain,
pause / step / reset, view options and the model cards.

All elements live on `server.gui`, so every open tab shows (and edits) the same values.  Buttons
never touch the simulation: they call the app's actions, which queue requests for the loop."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import viser

from ..robot import TERRAINS
from .notices import Notifier, guarded
from .policies import MODE_LABELS, MODES, CheckpointFile, ModeCheckpoint, card_markdown
from .pacing import SPEEDS, check_speed
from .replay import FALL_LEAD_S, REPLAY_S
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
    replay: Callable[[bool], None] = lambda from_fall: None     # True: from 3 s before the last fall
    replay_play_pause: Callable[[], None] = lambda: None
    replay_seek: Callable[[float], None] = lambda seconds_from_end: None
    leave_replay: Callable[[], None] = lambda: None
    pick_checkpoint: Callable[[str, Path], None] = lambda mode, path: None
    set_compare: Callable[[Path | None], None] = lambda path: None   # None: side by side off
    set_fit_checkpoint: Callable[[bool], None] = lambda on: None


class ControlPanel:
    def __init__(self, server: viser.ViserServer, notifier: Notifier, actions: PanelActions,
                 checkpoints: dict[str, ModeCheckpoint], mode: str, terrain: str,
                 checkpoint_files: list[CheckpointFile] | None = None, checkpoint_dir: Path | None = None,
                 compare: Path | None = None):
        self.server, self.notifier, self.actions = server, notifier, actions
        self.checkpoints = checkpoints
        gui = server.gui
        self.paused = False
        self.range_mode = mode
        self._add_drive(gui, mode)
        self._add_push(gui)
        self._add_mode(gui, mode)
        self._add_pickers(gui, checkpoint_files or [], checkpoint_dir)
        self._add_compare(gui, checkpoint_files or [], compare)
        self._add_simulation(gui, terrain)
        self._add_replay(gui)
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
            gui.add_markdown("Arrows are relative to the robot's heading (↑ = push it forward). "
                             "Or click the robot in the 3D view: a push at that point, away from you.")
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

    NO_FILE = "(none)"

    def _label(self, path: Path) -> str:
        try:
            return Path(path).resolve().relative_to(self._checkpoint_dir.resolve()).as_posix()
        except (ValueError, AttributeError, OSError):
            return Path(path).name

    def _add_pickers(self, gui, files: list[CheckpointFile], directory: Path | None) -> None:
        """Per mode, a dropdown of every checkpoint under the folder: the usable ones first, then
        the others marked ✗ with a short reason (picking one is refused, with the full reason)."""
        self._checkpoint_dir = Path(directory) if directory is not None else None
        self.checkpoint_pickers, self.checkpoint_verdicts, self._picker_files = {}, {}, {}
        with gui.add_folder("Checkpoints (swap live)", expand_by_default=False):
            for m in MODES:
                entry = self.checkpoints[m]
                current = self._label(entry.path) if entry.available else self.NO_FILE
                options = {current: entry.path if entry.available else None}
                for f in files:
                    if f.problem_for(m) is None:
                        options.setdefault(f.label, f.path)
                for f in files:
                    if f.problem_for(m) is not None and f.label != current:
                        short = "unreadable" if f.problem else f"{f.mode} policy"
                        options[f"✗ {f.label} ({short})"] = f.path
                self._picker_files[m] = options
                picker = gui.add_dropdown(f"{MODE_LABELS[m]}", options=list(options), initial_value=current)
                picker.on_update(self._guard(f"{m} checkpoint")(lambda event, m=m: self._picked(m, event)))
                self.checkpoint_pickers[m] = picker
                self.checkpoint_verdicts[m] = gui.add_markdown(f"_{entry.verdict()}_")
            broken = [f for f in files if f.problem]
            if broken:
                gui.add_markdown("**Unusable files**\n\n" + "\n".join(f"- `{f.label}`: {f.problem}" for f in broken))

    NO_COMPARE = "(none)"

    def _add_compare(self, gui, files: list[CheckpointFile], compare: Path | None) -> None:
        """A second robot 1 m to the right, driven by another checkpoint of the active mode."""
        self._compare_files = {self.NO_COMPARE: None}
        self._compare_files.update({f"{f.label} ({f.mode})": f.path for f in files if f.problem is None})
        current = self.NO_COMPARE
        if compare is not None:
            current = next((k for k, v in self._compare_files.items() if v is not None
                            and Path(v).resolve() == Path(compare).resolve()), self._label(compare))
            self._compare_files.setdefault(current, Path(compare))
        with gui.add_folder("Side by side", expand_by_default=compare is not None):
            self.compare_picker = gui.add_dropdown("Compare with", options=list(self._compare_files),
                                                   initial_value=current)
            self.compare_picker.on_update(self._guard("compare")(self._compare_picked))
            gui.add_markdown("_A purple robot 1 m to its right, on the picked checkpoint: same commands, same pushes._")

    def _compare_picked(self, event) -> None:
        if event.client is None:      # the loop setting the dropdown back (show_compare)
            return
        self.actions.set_compare(self._compare_files.get(self.compare_picker.value))

    def show_compare(self, path: Path | None) -> None:
        """The dropdown shows the compare file in use (or none, after a refusal)."""
        if path is None:
            self.compare_picker.value = self.NO_COMPARE
            return
        label = next((k for k, v in self._compare_files.items() if v is not None
                      and Path(v).resolve() == Path(path).resolve()), None)
        if label is None:
            label = self._label(path)
            self._compare_files[label] = Path(path)
            self.compare_picker.options = list(self._compare_files)
        self.compare_picker.value = label

    def _fit_ticked(self, event) -> None:
        if event.client is None:      # the loop unticking it (show_fit_checkpoints)
            return
        self.actions.set_fit_checkpoint(bool(self.fit_checkpoint.value))

    def show_fit_checkpoints(self, on: bool) -> None:
        self.fit_checkpoint.value = on

    def _picked(self, mode: str, event) -> None:
        if event.client is None:      # the loop setting the dropdown back (show_checkpoint)
            return
        path = self._picker_files[mode].get(self.checkpoint_pickers[mode].value)
        if path is None:
            raise ValueError(f"no checkpoint file behind {self.checkpoint_pickers[mode].value!r}")
        self.actions.pick_checkpoint(mode, Path(path))

    def show_checkpoint(self, mode: str, entry: ModeCheckpoint) -> None:
        """The picker, bar status, card and mode button for the checkpoint `mode` now uses."""
        self.checkpoints[mode] = entry
        picker = self.checkpoint_pickers[mode]
        label = self._label(entry.path) if entry.available else self.NO_FILE
        if label not in self._picker_files[mode]:
            self._picker_files[mode][label] = entry.path
            picker.options = list(self._picker_files[mode])
        picker.value = label
        self.checkpoint_verdicts[mode].content = f"_{entry.verdict()}_"
        self.card_markdowns[mode].content = card_markdown(entry)
        if entry.available:
            self.mode_buttons[mode].disabled = False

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
            self.fit_checkpoint = gui.add_checkbox(
                "Best policy for the terrain", initial_value=True,
                hint="Drive each mode with the checkpoint whose paper-suite figures are best on this terrain "
                     "(the default files are the flat-ground ones); picking a file by hand unticks it.")
            self.fit_checkpoint.on_update(self._guard("best policy for the terrain")(self._fit_ticked))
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

    def _add_replay(self, gui) -> None:
        self.replaying = False
        with gui.add_folder(f"Replay (last {REPLAY_S:g} s)", expand_by_default=False):
            self.replay_button = gui.add_button("Replay", icon=viser.Icon.PLAYER_SKIP_BACK)
            self.replay_button.on_click(self._guard("replay")(lambda _: self.actions.replay(False)))
            self.replay_fall_button = gui.add_button("Replay last fall", icon=viser.Icon.ALERT_TRIANGLE)
            self.replay_fall_button.on_click(self._guard("replay last fall")(lambda _: self.actions.replay(True)))
            self.replay_time = gui.add_slider("Replay time (s)", min=-REPLAY_S, max=0.0, step=0.02,
                                              initial_value=0.0, disabled=True)
            self.replay_time.on_update(self._guard("replay scrub")(self._scrubbed))
            self.replay_play = gui.add_button("Pause replay", icon=viser.Icon.PLAYER_PAUSE, disabled=True)
            self.replay_play.on_click(self._guard("replay play / pause")(lambda _: self.actions.replay_play_pause()))
            self.leave_button = gui.add_button("Back to live", icon=viser.Icon.PLAYER_PLAY, disabled=True)
            self.leave_button.on_click(self._guard("leave replay")(lambda _: self.actions.leave_replay()))
            gui.add_markdown(f"Replay pauses the live run and plays back its last {REPLAY_S:g} s at the chosen speed "
                             f"(time is seconds before the pause). _Replay last fall_ starts {FALL_LEAD_S:g} s before "
                             "the newest fall. _Back to live_ resumes exactly where it paused.")

    def _scrubbed(self, event) -> None:
        if event.client is None:       # the loop moving the slider as the replay plays
            return
        self.actions.replay_seek(float(self.replay_time.value))

    def show_replay(self, replaying: bool, seconds_from_end: float = 0.0, duration: float = REPLAY_S,
                    playing: bool = False) -> None:
        """The replay controls as the loop's replay stands (called by the loop only)."""
        if replaying != self.replaying:
            self.replaying = replaying
            self.replay_time.disabled = not replaying
            self.replay_play.disabled = not replaying
            self.leave_button.disabled = not replaying
            self.pause_button.disabled = replaying          # the live run stays paused while replaying
            self.step_button.disabled = replaying or not self.paused
        if replaying:
            low = -max(round(duration, 2), 0.02)
            if self.replay_time.min != low:
                self.replay_time.min = low
            self.replay_time.value = float(np.clip(round(seconds_from_end, 2), low, 0.0))
            label = "Pause replay" if playing else "Play replay"
            if self.replay_play.label != label:
                self.replay_play.label = label
                self.replay_play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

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
            self.cop_marker = gui.add_checkbox("Centre of pressure (CoP)", initial_value=True)
            self.foot_forces = gui.add_checkbox("Foot contact forces", initial_value=False)
            self.support_polygon = gui.add_checkbox("Support polygon", initial_value=False)
            gui.add_markdown("<span style='color:#1e78ff'>■ truth</span> &nbsp; "
                             "<span style='color:#ff8c00'>■ estimate</span>: sphere = CoM, disc = CoP, "
                             "thick arrow = CoM−CoP, thin arrow = body velocity (0.5 s). "
                             "<span style='color:#28aa3c'>■</span> foot contact force (4 mm/N), "
                             "<span style='color:#e6be14'>■</span> support polygon of the loaded feet.")

    def _add_cards(self, gui) -> None:
        with gui.add_folder("Policies (model cards)", expand_by_default=False):
            self.card_markdowns = {m: gui.add_markdown(card_markdown(self.checkpoints[m])) for m in MODES}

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
        if self.replaying:           # the live run stays paused until the replay is left
            return
        self.paused = not self.paused
        self.actions.set_paused(self.paused)
        self.pause_button.label = "Resume" if self.paused else "Pause"
        self.pause_button.icon = viser.Icon.PLAYER_PLAY if self.paused else viser.Icon.PLAYER_PAUSE
        self.step_button.disabled = not self.paused

