"""`tumbler serve | train | eval | bench | export | ablations | report | soak | ship`.  Each subcommand lives in its own module;
this file only parses and dispatches, importing the heavy parts lazily."""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

# (subcommand, module, add-args function, run function, help)
COMMANDS = (
    ("serve", "tumbler_app.app.serve", "add_serve_args", "run_serve", "browser teleop of the simulated Go1"),
    ("train", "tumbler_app.learn.train", "add_train_args", "run_train", "train a TumblerNet policy"),
    ("eval", "tumbler_app.eval.cli", "add_eval_args", "run_eval", "evaluate checkpoints (paper experiments)"),
    ("bench", "tumbler_app.learn.bench", "add_bench_args", "run_bench", "simulation speed: env vs raw mj_step"),
    ("export", "tumbler_app.learn.export", "add_export_args", "run_export", "export a checkpoint to TorchScript/ONNX"),
    ("ablations", "tumbler_app.learn.ablations", "add_ablations_args", "run_ablations",
     "train and ship the ablation checkpoints (equal budget per variant and seed)"),
    ("report", "tumbler_app.eval.report", "add_report_args", "run_report",
     "docs/results.md and the README's results table, from the model cards and static/results"),
    ("soak", "tumbler_app.app.soak", "add_soak_args", "run_soak",
     "the server under load: headless Chromium tabs using every control, RSS / rtf / fps sampled"),
    ("ship", "tumbler_app.learn.ship", "add_ship_args", "run_ship", "copy a training checkpoint to checkpoints/ with a model card"),
)


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    """Only the selected subcommand's module is imported (serve need not load the learner)."""
    parser = argparse.ArgumentParser(prog="tumbler", description="TumblerNet teleop simulator for the Unitree Go1")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module, add_args, run, help_text in COMMANDS:
        p = sub.add_parser(name, help=help_text)
        if name == selected:
            getattr(importlib.import_module(module), add_args)(p)
        p.set_defaults(_run=(module, run))
    return parser


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")   # rsl-rl imports GitPython
    # SIGTERM (and SIGINT, which a shell's background job ignores) stop a command the same way
    # as Ctrl-C, so `tumbler train` saves a checkpoint on the way out.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    signal.signal(signal.SIGINT, _raise_interrupt)
    argv = sys.argv[1:] if argv is None else list(argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(selected).parse_args(argv)
    module, run = args._run
    try:
        return int(getattr(importlib.import_module(module), run)(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - every failure ends as one clear line and exit 2
        if type(e).__name__ not in ("ValueError", "CheckpointError", "FileNotFoundError", "PermissionError",
                                    "OSError", "IsADirectoryError", "NotADirectoryError", "JSONDecodeError"):
            raise
        print(f"tumbler {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
