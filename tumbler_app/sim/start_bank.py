"""A bank of recorded physics states to start episodes from.

The quad policy has to take over from the hind and front policies mid-stride, and they from it.
Static stances (even tilted part of the way, see sim/starts.py tilted_biped) are not the states
the quad policy meets then: a walking bipedal policy leaves it moving joints, a swinging body and a foot in the air,
and more training on static starts did not close that gap (docs/decisions.md, "Handover start
bank").  So we record the states of the bipedal policies walking and start a share of the quad
episodes from them; a bipedal run likewise starts a share of its rear-ups from the quad policy's
walking states (the training runs record the bank themselves: learn/handover.py).

A live switch leaves the previous policy's joint targets acting through the control latency, so a
banked start carries them too: with the default pose's targets instead, the first 0-20 ms jerk
the lifted legs towards that pose (docs/decisions.md, "Banked starts keep the recorded targets").
Likewise the estimator reads the previous policy's last frames at a switch, so a bank keeps the
observation frames before each state's own, and a banked start's history begins with them
(docs/decisions.md, "Banked starts keep the recorded history").

The file is a plain .npz (no pickles): states (k, nstate) in MuJoCo's FULLPHYSICS layout, the
targets (k, 3, 12) the policy was applying (newest first, less the recording robot's joint
offsets), the history frames (k, m) before each state's own (oldest first), and the modes they
came from; banks recorded before targets or history were kept have none.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class StartBankError(ValueError):
    pass


@dataclass(frozen=True)
class StartBank:
    states: np.ndarray             # (k, nstate)
    targets: np.ndarray | None     # (k, 3, 12) or None: start from the default pose's targets
    history: np.ndarray | None     # (k, m) or None: the history is the first frame repeated
    modes: tuple = ()              # the modes the states were recorded in


def save_start_bank(path: str | os.PathLike, states: np.ndarray, modes: np.ndarray, sources: list[str],
                    targets: np.ndarray | None = None, history: np.ndarray | None = None) -> Path:
    path = Path(path)
    if states.ndim != 2 or len(states) == 0:
        raise StartBankError(f"a start bank needs a non-empty (k, nstate) array, got shape {states.shape}")
    if len(modes) != len(states):
        raise StartBankError(f"{len(modes)} mode labels for {len(states)} states")
    if targets is not None and targets.shape != (len(states), 3, 12):
        raise StartBankError(f"targets of shape {targets.shape} for {len(states)} states, need ({len(states)}, 3, 12)")
    if history is not None and (history.ndim != 2 or len(history) != len(states)):
        raise StartBankError(f"history of shape {history.shape} for {len(states)} states, need ({len(states)}, m)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    extra = {name: a.astype(np.float64) for name, a in (("targets", targets), ("history", history)) if a is not None}
    np.savez_compressed(tmp, states=states.astype(np.float64), modes=np.asarray(modes, dtype="U8"),
                        sources=np.asarray(sources, dtype="U400"), **extra)
    os.replace(tmp, path)
    return path


def load_start_bank(path: str | os.PathLike, nstate: int, history_dim: int) -> StartBank:
    """The states (and targets and history, where kept) of a bank file, checked against this
    model's state size and the width of the history frames before the present one."""
    path = Path(path)
    if not path.is_file():
        raise StartBankError(f"start bank {path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            states = np.array(data["states"], dtype=np.float64)
            targets, history = (np.array(data[name], dtype=np.float64) if name in data.files else None
                                for name in ("targets", "history"))
            modes = tuple(sorted(set(str(m) for m in data["modes"]))) if "modes" in data.files else ()
    except (OSError, ValueError, KeyError) as exc:
        raise StartBankError(f"start bank {path}: not a readable bank file ({exc})") from None
    if states.ndim != 2 or states.shape[1] != nstate or len(states) == 0:
        raise StartBankError(f"start bank {path}: states of shape {states.shape}, this model needs (k, {nstate})")
    if not np.isfinite(states).all():
        raise StartBankError(f"start bank {path}: holds non-finite states")
    if targets is not None and (targets.shape != (len(states), 3, 12) or not np.isfinite(targets).all()):
        raise StartBankError(f"start bank {path}: targets of shape {targets.shape}, need ({len(states)}, 3, 12), finite")
    if history is not None and (history.shape != (len(states), history_dim) or not np.isfinite(history).all()):
        raise StartBankError(f"start bank {path}: history of shape {history.shape}, need ({len(states)}, {history_dim}), finite")
    return StartBank(states, targets, history, modes)


def draw_bank_states(bank: StartBank, k: int, rng: np.random.Generator, xy: np.ndarray, ground,
                     base_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """k random states of the bank, moved to the spawn positions xy (k, 2) and onto the ground
    there (keeping each state's height above the ground it was recorded on: flat, z = 0), with
    the clock at zero as after any reset; and their indices in the bank (for targets and history)."""
    pick = rng.integers(0, len(bank.states), k)
    st = bank.states[pick].copy()
    st[:, 0] = 0.0
    st[:, base_qpos[0]] = xy[:, 0]
    st[:, base_qpos[1]] = xy[:, 1]
    st[:, base_qpos[2]] += ground(xy[:, 0], xy[:, 1])
    return st, pick
