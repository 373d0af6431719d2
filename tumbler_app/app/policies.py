"""The checkpoints the server can drive with: checkpoints/<mode>.pt and its model card
checkpoints/<mode>.json, for the modes quad, hind and front.

A mode whose file is missing or broken is not an error here: it is recorded with the reason, and
the UI disables that mode with a note.  Only the mode the server starts in must load."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from ..sim.modes import MODE_NAMES

MODES = MODE_NAMES
MODE_LABELS = {"quad": "Quad (4 legs)", "hind": "Hind legs", "front": "Front legs"}
# card sections worth showing in the UI (the rest, e.g. env_cfg or versions, stays in the file)
CARD_SECTIONS = ("eval", "final")
LABEL_KEYS = ("mode", "command", "shipped", "created")   # the strings worth a row
SETUP_KEYS = ("agents", "mode", "seconds", "steps", "repeats", "wall_s", "suite", "checkpoint")  # not results


@dataclass
class ModeCheckpoint:
    mode: str
    path: Path
    policy: object | None = None     # learn.checkpoint.Policy when it loaded
    card: dict | None = None
    problem: str | None = None       # why the mode cannot be used
    card_problem: str | None = None  # why the card could not be read (the policy may still work)

    @property
    def available(self) -> bool:
        return self.policy is not None

    @property
    def card_path(self) -> Path:
        return self.path.with_suffix(".json")

    def verdict(self) -> str:
        """One line a user can trust: is this policy trained, and did it pass its bar?  Reads the
        card the learner writes (iterations; eval.<suite>.passed from `tumbler eval`)."""
        if not self.available:
            return f"unavailable: {self.problem}"
        card = self.card
        if card is None:
            return "no model card: training and evaluation status unknown"
        if card.get("untrained") is True or card.get("iterations") in (0, None):
            return "UNTRAINED policy (random weights): expect it to fall"
        trained = f"trained {card['iterations']} iterations"
        suites = {name: r for name, r in (card.get("eval") or {}).items()
                  if isinstance(r, dict) and isinstance(r.get("passed"), bool)}
        if not suites:
            return f"{trained}; not evaluated yet, so not known to pass its bar"
        failed = [name for name, r in suites.items() if not r["passed"]]
        if failed:
            return f"{trained}; has NOT passed its bar ({', '.join(failed)})"
        return f"{trained}; passed its bar ({', '.join(suites)})"


def how_to_get(mode: str, path: Path) -> str:
    return (f"Train one with `tumbler train --mode {mode}`, then ship it there with "
            f"`tumbler ship runs/{mode}/model_<N>.pt {path} --command \"...\"` (writes the model card "
            f"{path.with_suffix('.json')} too), or point --checkpoints at a folder that has it.")


def missing_message(mode: str, path: Path) -> str:
    return f"no checkpoint for mode '{mode}': {path} does not exist. {how_to_get(mode, path)}"


def load_mode(directory: Path, mode: str) -> ModeCheckpoint:
    from ..learn.checkpoint import CheckpointError, load_policy   # torch: imported only when serving

    entry = ModeCheckpoint(mode, Path(directory) / f"{mode}.pt")
    if not entry.path.is_file():
        entry.problem = missing_message(mode, entry.path)
        return entry
    try:
        policy = load_policy(entry.path)
    except CheckpointError as exc:
        entry.problem = f"checkpoint {entry.path} could not be loaded: {exc}. {how_to_get(mode, entry.path)}"
        return entry
    if policy.mode != mode:
        entry.problem = (f"{entry.path} holds a '{policy.mode}' policy, not '{mode}'; rename it to "
                         f"{policy.mode}.pt. {how_to_get(mode, entry.path)}")
        return entry
    entry.policy = policy
    entry.card, entry.card_problem = read_card(entry.card_path)
    return entry


def read_card(path: Path) -> tuple[dict | None, str | None]:
    if not path.is_file():
        return None, f"no model card at {path}"
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"model card {path} is unreadable: {exc}"
    if not isinstance(card, dict):
        return None, f"model card {path} is not a JSON object"
    return card, None


PAPER_TERRAIN = {"slope": "slope20"}     # the app's terrain names where the paper suite's differ


def paper_success(card: dict | None, terrain: str) -> float | None:
    """The card's paper-suite success at its last step on `terrain` (None when not measured)."""
    terrain = PAPER_TERRAIN.get(terrain, terrain)
    try:
        success = card["eval"]["paper"]["terrains"][terrain]["success_mean"]
        return float(success[max(success, key=int)])
    except (KeyError, TypeError, ValueError):
        return None


def better_for_terrain(mode: str, terrain: str, in_use: ModeCheckpoint, files: list,
                       margin: float = 0.1) -> tuple[CheckpointFile, float, float | None] | None:
    """The file of `mode` whose card measured the best paper-suite success on `terrain`, when it
    beats the one in use by `margin` (or the one in use was never measured there): (file, its
    success, the in-use file's)."""
    current = paper_success(in_use.card, terrain) if in_use.available else None
    best = None
    for f in files:
        if f.problem_for(mode) is not None or (in_use.available and f.path.resolve() == in_use.path.resolve()):
            continue
        value = paper_success(read_card(f.path.with_suffix(".json"))[0], terrain)
        if value is not None and (best is None or value > best[1]):
            best = (f, value)
    if best is None or (current is not None and best[1] < current + margin):
        return None
    return best[0], best[1], current


def load_all(directory: Path) -> dict[str, ModeCheckpoint]:
    return {mode: load_mode(Path(directory), mode) for mode in MODES}


def card_markdown(entry: ModeCheckpoint, max_rows: int = 24) -> str:
    """A model card as a small markdown table: its top-level figures and the evaluation results,
    whatever the trainer and the evaluator recorded."""
    head = f"**{MODE_LABELS[entry.mode]}** (`{entry.path.name}`): {entry.verdict()}"
    if not entry.available:
        return head
    if entry.card_problem:
        head += f"\n\n_{entry.card_problem}_"
    rows = _card_rows(entry.card or {})
    if not rows:
        return head
    lines = [head, "", "| card | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in rows[:max_rows]]
    if len(rows) > max_rows:
        lines.append(f"| … | {len(rows) - max_rows} more in {entry.card_path.name} |")
    return "\n".join(lines)


def _card_rows(card: dict) -> list:
    """Top-level figures first, then each section's figures (one level into each evaluation
    suite); strings other than a few labels, lists and deeper tables stay in the file."""
    def figures(table: dict, prefix: str) -> list:
        return [(f"{prefix}{k}", v) for k, v in table.items()
                if _is_scalar(v) and (not isinstance(v, str) or k in LABEL_KEYS)]

    rows = figures(card, "")
    for key, value in card.items():
        if isinstance(value, dict) and key.startswith(CARD_SECTIONS):
            rows += figures(value, f"{key}.")
            for name, sub in value.items():
                if isinstance(sub, dict):
                    rows += [r for r in figures(sub, f"{key}.{name}.") if r[0].rsplit(".", 1)[1] not in SETUP_KEYS]
    return rows


def _is_scalar(value) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "/")


# --- the checkpoint picker: every *.pt under the --checkpoints folder -------------------------
MAX_LISTED = 200          # a folder of training runs can hold thousands; the picker lists this many


@dataclass
class CheckpointFile:
    """One *.pt file found under the checkpoints folder, probed once: the mode it holds, or why it
    cannot be loaded at all."""
    path: Path
    label: str                       # the path relative to the folder
    mode: str | None = None          # the policy's mode when it loaded
    problem: str | None = None       # why it does not load (corrupt, not a policy, ...)

    def problem_for(self, mode: str) -> str | None:
        """Why this file cannot drive `mode` (None: it can)."""
        if self.problem:
            return self.problem
        if self.mode != mode:
            return f"holds a '{self.mode}' policy, not '{mode}'"
        return None


def _load_error(exc: Exception) -> str:
    return str(exc) if str(exc) else type(exc).__name__


def survey(directory: Path, limit: int = MAX_LISTED) -> list[CheckpointFile]:
    """Every *.pt under `directory` (subfolders included), sorted by path, each probed by loading it."""
    from ..learn.checkpoint import load_policy   # torch: imported only when serving

    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for path in sorted(p for p in directory.rglob("*.pt") if p.is_file())[:limit]:
        entry = CheckpointFile(path, path.relative_to(directory).as_posix())
        try:
            entry.mode = load_policy(path).mode
        except Exception as exc:  # noqa: BLE001 - a damaged file of any kind is listed, not fatal
            entry.problem = f"could not be loaded: {_load_error(exc)}"
        found.append(entry)
    return found


def load_file(mode: str, path: Path) -> ModeCheckpoint:
    """Any checkpoint file as `mode`'s policy (the picker), with its model card (<file>.json) if
    there is one; `problem` says why it cannot be used (unreadable, or another mode's policy)."""
    from ..learn.checkpoint import load_policy

    entry = ModeCheckpoint(mode, Path(path))
    if not entry.path.is_file():       # listed when the server started, gone (or moved) since
        entry.problem = f"{entry.path.name} is no longer there ({entry.path} was removed or renamed)"
        return entry
    try:
        policy = load_policy(entry.path)
    except Exception as exc:  # noqa: BLE001
        entry.problem = f"{entry.path.name} could not be loaded: {_load_error(exc)}"
        return entry
    if policy.mode != mode:
        entry.problem = f"{entry.path.name} holds a '{policy.mode}' policy, not '{mode}'"
        return entry
    entry.policy = policy
    entry.card, entry.card_problem = read_card(entry.card_path)
    return entry
