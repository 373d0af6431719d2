"""`tumbler export`: a policy as TorchScript and ONNX, estimator and actor in one graph.

  inputs:  obs (B, 45) float32, history (B, 180) float32 (oldest frame first)
  outputs: action (B, 12) = mean action, estimate (B, 6) = [body velocity m/s, CoM - CoP m]
           (NaN for a vanilla policy)

Each export is run again on random inputs and compared with the torch policy; the command fails
if they disagree.  ONNX is checked with onnx's reference evaluator (no onnxruntime needed).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

from tumbler_app.learn.checkpoint import CheckpointError, Policy, load_policy, plain_data
from tumbler_app.sim.observations import HISTORY_DIM, OBS_DIM

INPUT_NAMES = ["obs", "history"]
OUTPUT_NAMES = ["action", "estimate"]
TOLERANCE = 1e-4


def add_export_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=Path, required=True, help="policy file or model_*.pt checkpoint")
    parser.add_argument("--out", type=Path, required=True, help="output folder")


def _example_inputs(batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.zeros(batch, OBS_DIM), torch.zeros(batch, HISTORY_DIM)


@contextlib.contextmanager
def _quiet():
    # The exporters are chatty (deprecations, torchvision notices); none of it concerns a user here.
    onnx_logger = logging.getLogger("torch.onnx")
    level = onnx_logger.level
    onnx_logger.setLevel(logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            yield
        finally:
            onnx_logger.setLevel(level)


def export_torchscript(policy: Policy, path: Path) -> Path:
    # Tracing suffices: the graph has no data-dependent control flow, and batch size stays free.
    with _quiet(), torch.no_grad():
        traced = torch.jit.trace(policy.net, _example_inputs())
    traced.save(str(path))
    return path


def export_onnx(policy: Policy, path: Path) -> Path:
    import onnx
    batch = torch.export.Dim("batch")
    with _quiet(), torch.no_grad():
        program = torch.onnx.export(policy.net, _example_inputs(), None, input_names=INPUT_NAMES,
                                    output_names=OUTPUT_NAMES, dynamo=True, verbose=False,
                                    dynamic_shapes={"obs": {0: batch}, "history": {0: batch}})
    program.save(str(path))
    model = onnx.load(str(path))
    for key, value in {"mode": policy.mode, "ablation": policy.ablation,
                       "meta": json.dumps(plain_data(policy.meta))}.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))
    return path


def _max_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b|, where NaN in both counts as equal (the vanilla estimate) and NaN in one as inf."""
    both_nan = np.isnan(a) & np.isnan(b)
    diff = np.where(both_nan, 0.0, np.abs(a - b))
    return float(np.nan_to_num(diff, nan=np.inf).max(initial=0.0))


def verify_exports(policy: Policy, torchscript_path: Path, onnx_path: Path, batch: int = 8, seed: int = 0) -> dict:
    """Max |difference| of each export against the torch policy on random inputs."""
    from onnx.reference import ReferenceEvaluator
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(batch, OBS_DIM)).astype(np.float32)
    history = rng.normal(size=(batch, HISTORY_DIM)).astype(np.float32)
    action, estimate = policy(obs, history)

    with _quiet():
        scripted = torch.jit.load(str(torchscript_path))
    with torch.no_grad():
        ts_action, ts_estimate = (t.numpy() for t in scripted(torch.from_numpy(obs), torch.from_numpy(history)))
    onnx_action, onnx_estimate = ReferenceEvaluator(str(onnx_path)).run(None, {"obs": obs, "history": history})
    return {
        "torchscript": max(_max_difference(action, ts_action), _max_difference(estimate, ts_estimate)),
        "onnx": max(_max_difference(action, onnx_action), _max_difference(estimate, onnx_estimate)),
    }


def export_policy(checkpoint: Path, out_dir: Path) -> dict:
    policy = load_policy(checkpoint)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = Path(checkpoint).stem
    ts_path = export_torchscript(policy, out_dir / f"{stem}.torchscript.pt")
    onnx_path = export_onnx(policy, out_dir / f"{stem}.onnx")
    differences = verify_exports(policy, ts_path, onnx_path)
    report = {"checkpoint": str(checkpoint), "mode": policy.mode, "ablation": policy.ablation,
              "inputs": {"obs": [None, OBS_DIM], "history": [None, HISTORY_DIM]},
              "outputs": {"action": [None, 12], "estimate": [None, policy.net.estimate_dim]},
              "torchscript": str(ts_path), "onnx": str(onnx_path),
              "max_abs_difference": differences, "tolerance": TOLERANCE,
              "ok": all(d <= TOLERANCE for d in differences.values())}
    (out_dir / f"{stem}.export.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def run_export(args: argparse.Namespace) -> int:
    try:
        report = export_policy(args.checkpoint, args.out)
    except CheckpointError as exc:
        print(f"tumbler export: error: {exc}", file=sys.stderr)
        return 1
    diffs = report["max_abs_difference"]
    print(f"exported {report['torchscript']} and {report['onnx']} "
          f"(max |diff| vs torch: TorchScript {diffs['torchscript']:.2e}, ONNX {diffs['onnx']:.2e})")
    if not report["ok"]:
        print(f"tumbler export: error: an export disagrees with the torch policy by more than {TOLERANCE}",
              file=sys.stderr)
        return 1
    return 0
