"""Checkpoint IO.  Every file is read with torch.load(weights_only=True): tensors and plain data
only, so a checkpoint can never run code on load.

Two kinds of file load as a `Policy`:
  - the deploy format (checkpoints/*.pt): {"format": "tumbler-policy", "version": 1,
    "actor_state": {name: tensor}, "meta": {plain JSON-like data}}, written by `save_policy`;
  - an rsl-rl training checkpoint (runs/<mode>/model_<iteration>.pt) as TumblerRunner writes it:
    {"actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter", "infos": meta}.
The actor state is the TumblerActorModel's: estimator.*, mlp.*, distribution.std_param.
"""
from __future__ import annotations

import contextlib
import json
import os
import pickle
import re
from pathlib import Path

import numpy as np
import torch

from tumbler_app.learn.networks import ESTIMATOR_HIDDEN, NUM_ACTIONS, TumblerNet
from tumbler_app.sim.modes import MODE_NAMES
from tumbler_app.sim.observations import ESTIMATE_DIMS, HISTORY_DIM, OBS_DIM

FORMAT = "tumbler-policy"
VERSION = 1
MODES = MODE_NAMES
# Up to this many rows the policy runs on one thread: a thread pool's barrier costs more than the
# few microseconds of math, and on a busy machine a descheduled worker stalls a 50 Hz loop for ms.
SINGLE_THREAD_ROWS = 16
TRAINING_KEYS = ("actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter")
_LINEAR_WEIGHT = re.compile(r"^(estimator|mlp)\.(\d+)\.weight$")


class CheckpointError(Exception):
    """A checkpoint file is missing, unreadable, unsafe or not a TumblerNet policy."""


def plain_data(value):
    """Numbers, strings, lists and dicts only (numpy and tuples converted): what weights_only
    loading accepts and JSON can hold."""
    if isinstance(value, dict):
        return {str(k): plain_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_data(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, torch.Tensor):
        return value.tolist()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def atomic_torch_save(obj, path: Path) -> None:
    # A crash mid-write must not leave a truncated checkpoint under the real name.
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def read_checkpoint_file(path: str | os.PathLike) -> dict:
    """torch.load(weights_only=True) with every failure turned into a CheckpointError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(f"{path}: refused, it holds pickled Python objects beyond tensors and plain data "
                              f"(only weights_only files are loaded): {str(exc).splitlines()[0]}") from None
    except Exception as exc:  # torch raises RuntimeError, EOFError, ValueError... on damaged files
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: expected a dict, found {type(data).__name__}")
    return data


def load_training_checkpoint(path: str | os.PathLike) -> dict:
    """An rsl-rl training checkpoint (for --resume / --init), validated but not interpreted."""
    data = read_checkpoint_file(path)
    missing = [k for k in TRAINING_KEYS if k not in data]
    if missing:
        raise CheckpointError(f"{path}: not an rsl-rl training checkpoint (missing {', '.join(missing)})")
    return data


def save_policy(path: str | os.PathLike, actor_state: dict, meta: dict) -> Path:
    """Write the deploy file.  meta must name the mode; the weights are checked by building the net."""
    path = Path(path)
    meta = plain_data(dict(meta))
    meta.setdefault("ablation", "none")
    if meta.get("mode") not in MODES:
        raise CheckpointError(f"{path}: meta['mode'] must be one of {MODES}, got {meta.get('mode')!r}")
    state = {k: v.detach().to("cpu", torch.float32).clone() for k, v in actor_state.items()
             if k.startswith(("estimator.", "mlp.", "distribution."))}
    build_net(state, meta, path)   # refuse to write what load_policy would refuse to read
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_torch_save({"format": FORMAT, "version": VERSION, "actor_state": state, "meta": meta}, path)
    return path


def write_model_card(path: str | os.PathLike, card: dict) -> Path:
    """<checkpoint>.json beside the checkpoint (checkpoints/hind.pt -> checkpoints/hind.json)."""
    card_path = Path(path).with_suffix(".json")
    card_path.parent.mkdir(parents=True, exist_ok=True)
    card_path.write_text(json.dumps(plain_data(card), indent=2, sort_keys=True) + "\n")
    return card_path


def _layer_shapes(state: dict, prefix: str) -> list[tuple[int, int]]:
    """(out, in) of the Linear layers under prefix, in layer order."""
    layers = []
    for key, value in state.items():
        match = _LINEAR_WEIGHT.match(key)
        if match and match.group(1) == prefix:
            layers.append((int(match.group(2)), tuple(value.shape)))
    return [shape for _, shape in sorted(layers)]


def build_net(state: dict, meta: dict, source: Path) -> TumblerNet:
    """TumblerNet sized from the weights themselves, after checking its inputs and outputs."""
    if any(not isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{source}: actor state holds non-tensor values")
    actor = _layer_shapes(state, "mlp")
    estimator = _layer_shapes(state, "estimator")
    if not actor or any(len(s) != 2 for s in actor + estimator):
        raise CheckpointError(f"{source}: no actor MLP weights (mlp.<n>.weight) in the actor state")
    use_estimator = bool(estimator)
    estimate_dim = estimator[-1][0] if use_estimator else ESTIMATE_DIMS[0]
    expected_in = OBS_DIM + estimate_dim if use_estimator else OBS_DIM
    problems = []
    if actor[0][1] != expected_in:
        problems.append(f"actor input {actor[0][1]} != {expected_in}")
    if actor[-1][0] != NUM_ACTIONS:
        problems.append(f"actor output {actor[-1][0]} != {NUM_ACTIONS}")
    if use_estimator and estimator[0][1] != HISTORY_DIM:
        problems.append(f"estimator input {estimator[0][1]} != {HISTORY_DIM}")
    if use_estimator and estimate_dim not in ESTIMATE_DIMS:
        problems.append(f"estimator output {estimate_dim} not one of {ESTIMATE_DIMS}")
    if problems:
        raise CheckpointError(f"{source}: wrong shapes for a TumblerNet policy: {'; '.join(problems)}")
    net = TumblerNet(use_estimator=use_estimator, estimate_dim=estimate_dim,
                     actor_hidden=[s[0] for s in actor[:-1]],
                     estimator_hidden=[s[0] for s in estimator[:-1]] if use_estimator else ESTIMATOR_HIDDEN,
                     activation=meta.get("activation", "elu"),
                     estimator_activation=meta.get("estimator_activation", "relu"))
    weights = {k: v for k, v in state.items() if k.startswith(("estimator.", "mlp."))}
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{source}: weights do not fit a TumblerNet: {str(exc).splitlines()[0]}") from None
    if not all(torch.isfinite(p).all() for p in net.parameters()):
        raise CheckpointError(f"{source}: the weights contain NaN or infinity")
    return net.eval()


def _run_meta(path: Path, data: dict) -> dict:
    """Meta of a training checkpoint: its infos, else the run.json TumblerRunner leaves in the run dir."""
    infos = data.get("infos")
    if isinstance(infos, dict) and "mode" in infos:
        return infos
    run_json = path.parent / "run.json"
    if run_json.is_file():
        return json.loads(run_json.read_text())
    raise CheckpointError(f"{path}: training checkpoint without metadata; cannot tell its mode")


def load_policy(path: str | os.PathLike) -> "Policy":
    """A deploy file or an rsl-rl training checkpoint -> Policy."""
    path = Path(path)
    data = read_checkpoint_file(path)
    if data.get("format") == FORMAT:
        if data.get("version") != VERSION:
            raise CheckpointError(f"{path}: deploy format version {data.get('version')!r}, this code reads {VERSION}")
        state, meta = data.get("actor_state"), data.get("meta")
    elif "actor_state_dict" in data:
        state, meta = data["actor_state_dict"], _run_meta(path, data)
    else:
        raise CheckpointError(f"{path}: neither a {FORMAT} file nor an rsl-rl training checkpoint "
                              f"(keys: {sorted(map(str, data))[:8]})")
    if not isinstance(state, dict) or not isinstance(meta, dict):
        raise CheckpointError(f"{path}: malformed checkpoint (actor state or meta is not a dict)")
    if meta.get("mode") not in MODES:
        raise CheckpointError(f"{path}: unknown mode {meta.get('mode')!r} (expected one of {MODES})")
    return Policy(build_net(state, meta, path), meta, path)


@contextlib.contextmanager
def _single_thread():
    threads = torch.get_num_threads()
    if threads != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if threads != 1:
            torch.set_num_threads(threads)


def _as_batch(array: np.ndarray, width: int, name: str) -> np.ndarray:
    array = np.asarray(array, dtype=np.float32)
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape (B, {width}), got {array.shape}")
    return np.ascontiguousarray(array)


class Policy:
    """Deterministic TumblerNet policy for deployment: numpy in, numpy out, no gradients."""

    def __init__(self, net: TumblerNet, meta: dict, source: Path) -> None:
        self.net = net
        self.meta = meta
        self.source = source
        self.mode: str = meta["mode"]
        self.ablation: str = meta.get("ablation", "none")
        self.has_estimator: bool = net.use_estimator

    def __call__(self, obs: np.ndarray, history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """obs (B, 45), history (B, 180) float32 -> actions (B, 12), estimate (B, 6 or 7).

        The estimate is [body velocity (m/s), CoM - CoP (m)] in the base frame, then the floor
        friction where the estimator has learnt it; all NaN for a policy without an estimator
        (vanilla ablation)."""
        obs = _as_batch(obs, OBS_DIM, "obs")
        history = _as_batch(history, HISTORY_DIM, "history")
        small = obs.shape[0] <= SINGLE_THREAD_ROWS
        with torch.inference_mode(), (_single_thread() if small else contextlib.nullcontext()):
            actions, estimate = self.net(torch.from_numpy(obs), torch.from_numpy(history))
        return actions.numpy(), estimate.numpy()

    def __repr__(self) -> str:
        return f"Policy(mode={self.mode!r}, ablation={self.ablation!r}, source='{self.source}')"

