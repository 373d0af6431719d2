"""A bank of recorded physics states to start episodes from.

The quad policy has to take over from the hind and front policies mid-stride.  Static stances
(even tilted part of the way, see sim/starts.py tilted_biped) are not the states it meets
then: a walking bipedal policy leaves it moving joints, a swinging body and a foot in the air,
and more training on static starts did not close that gap (docs/decisions.md, "Handover start
bank").  So we record the states of the bipedal policies walking and start a share of the quad
episodes from them (the training runs record the bank themselves: learn/handover.py).

The file is a plain .npz (no pickles): states (k, nstate) in MuJoCo's FULLPHYSICS layout, and
the modes they came from.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np


class StartBankError(ValueError):
    pass


def save_start_bank(path: str | os.PathLike, states: np.ndarray, modes: np.ndarray, sources: list[str]) -> Path:
    path = Path(path)
    if states.ndim != 2 or len(states) == 0:
        raise StartBankError(f"a start bank needs a non-empty (k, nstate) array, got shape {states.shape}")
    if len(modes) != len(states):
        raise StartBankError(f"{len(modes)} mode labels for {len(states)} states")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, states=states.astype(np.float64), modes=np.asarray(modes, dtype="U8"),
                        sources=np.asarray(sources, dtype="U400"))
    os.replace(tmp, path)
    return path


def load_start_bank(path: str | os.PathLike, nstate: int) -> np.ndarray:
    """The states of a bank file, checked against this model's state size."""
    path = Path(path)
    if not path.is_file():
        raise StartBankError(f"start bank {path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            states = np.array(data["states"], dtype=np.float64)
    except (OSError, ValueError, KeyError) as exc:
        raise StartBankError(f"start bank {path}: not a readable bank file ({exc})") from None
    if states.ndim != 2 or states.shape[1] != nstate or len(states) == 0:
        raise StartBankError(f"start bank {path}: states of shape {states.shape}, this model needs (k, {nstate})")
    if not np.isfinite(states).all():
        raise StartBankError(f"start bank {path}: holds non-finite states")
    return states


def draw_bank_states(bank: np.ndarray, k: int, rng: np.random.Generator, xy: np.ndarray, ground,
                     base_qpos: np.ndarray) -> np.ndarray:
    """k random states of the bank, moved to the spawn positions xy (k, 2) and onto the ground
    there (keeping each state's height above the ground it was recorded on: flat, z = 0), with
    the clock at zero as after any reset."""
    st = bank[rng.integers(0, len(bank), k)].copy()
    st[:, 0] = 0.0
    st[:, base_qpos[0]] = xy[:, 0]
    st[:, base_qpos[1]] = xy[:, 1]
    st[:, base_qpos[2]] += ground(xy[:, 0], xy[:, 1])
    return st
