"""`tumbler ship`: turn a training checkpoint into a shipped policy with its model card.

    tumbler ship runs/hind/model_900.pt checkpoints/hind.pt --command "tumbler train --mode hind ..."

writes checkpoints/hind.pt (deploy format) and checkpoints/hind.json: the command, iterations,
samples and wall time at that checkpoint, the machine, the training settings.  The evaluation
figures are added by `tumbler eval ... --update-card`, measured on that very file."""
from __future__ import annotations

import datetime
import json
import os
import platform
from pathlib import Path

from .checkpoint import load_policy, plain_data, save_policy, write_model_card
from .progress import read_history


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "gpu": None, "os": platform.platform()}


def ship(run_checkpoint: Path, dest: Path, command: str) -> Path:
    run_checkpoint, dest = Path(run_checkpoint), Path(dest)
    policy = load_policy(run_checkpoint)
    run_dir = run_checkpoint.parent
    iteration = int(run_checkpoint.stem.split("_")[-1]) if run_checkpoint.stem.startswith("model_") else None
    history = [r for r in read_history(run_dir) if iteration is None or r["iteration"] <= iteration]
    last = history[-1] if history else {}
    run = json.loads((run_dir / "run.json").read_text()) if (run_dir / "run.json").is_file() else {}
    meta = {**policy.meta, "mode": policy.mode, "ablation": policy.ablation, "iterations": last.get("iteration")}
    save_policy(dest, policy.net.state_dict(), meta)
    recent = history[-10:]
    card = {
        "checkpoint": str(dest), "mode": policy.mode, "ablation": policy.ablation, "command": command,
        "source": str(run_checkpoint), "recipe": run.get("recipe"), "commit": run.get("commit"),
        "iterations": last.get("iteration"), "samples": last.get("samples"),
        "wall_s": last.get("wall_s"), "machine": machine(),
        "training": {k: run.get(k) for k in ("beta", "seed", "num_envs", "terrain", "init", "critic_init", "average",
                                             "average_share", "env_cfg", "versions")},
        "final_training_stats (mean of last 10 iterations)": {
            k: (sum(r[k] for r in recent if r.get(k) is not None) / max(1, sum(r.get(k) is not None for r in recent)))
            for k in ("mean_reward", "mean_episode_length", "estimator_loss", "samples_per_s")} if recent else {},
        "eval": {},
        "shipped": datetime.datetime.now().isoformat(timespec="seconds"),
    }
    write_model_card(dest, plain_data(card))
    return dest


def update_card_with_eval(checkpoint: Path, result: dict) -> Path:
    """Merge one evaluation result into the card beside the checkpoint."""
    card_path = Path(checkpoint).with_suffix(".json")
    card = json.loads(card_path.read_text()) if card_path.is_file() else {"checkpoint": str(checkpoint)}
    card.setdefault("eval", {})[result["suite"]] = result
    return write_model_card(checkpoint, card)


def add_ship_args(p) -> None:
    p.add_argument("checkpoint", help="training checkpoint (runs/<mode>/model_N.pt)")
    p.add_argument("dest", help="shipped policy path (checkpoints/<mode>.pt)")
    p.add_argument("--command", required=True, help="the command that trained it, for the model card")


def run_ship(args) -> int:
    out = ship(Path(args.checkpoint), Path(args.dest), args.command)
    print(f"shipped {out} and {out.with_suffix('.json')}")
    return 0
