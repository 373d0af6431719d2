"""`tumbler ablations`: train and ship the evaluation's ablation checkpoints (Fig. 1d / 7).

TumblerNet, vanilla PPO, without r3 and without r5, for each seed, every run at the same budget
(--iterations PPO iterations of 1024 envs x 24 steps), quadruped mode on flat ground by default,
as the paper trains; the suite then compares them on uneven4 / uneven8.

The default budget is the one at which quad.pt walks; shorter budgets measure standing, not
walking (docs/decisions.md, "Ablation budget").  Each run is shipped to
<dest>/<variant>_s<seed>.pt with its model card; files already there are kept, and a run an
interruption stopped is resumed.  Measure them afterwards with
`tumbler eval --suite ablation --mode quad --update-card`."""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

from ..sim.modes import MODE_NAMES
from .config import PRECISIONS
from .ship import ship

VARIANTS = {"tumbler": "none", "vanilla": "vanilla", "no-r3": "no-r3", "no-r5": "no-r5"}


def add_ablations_args(p) -> None:
    p.add_argument("--mode", default="quad", choices=MODE_NAMES)
    p.add_argument("--iterations", type=int, default=350, help="budget of every run (default 350, the budget at which quad.pt walks)")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--terrain", default="plane", help="training terrain of every run (default plane, as in the paper)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--runs", default="runs/ablation", help="training run folders")
    p.add_argument("--dest", default="checkpoints/ablation-350", help="where the shipped files go")
    p.add_argument("--precision", default="auto", choices=PRECISIONS)


def train_args(args, run_dir: Path, variant: str, seed: int) -> list:
    """The `tumbler train` arguments of one run (also written into its model card)."""
    return ["train", "--mode", args.mode, "--ablation", VARIANTS[variant], "--seed", str(seed),
            "--iterations", str(args.iterations), "--num-envs", str(args.num_envs), "--terrain", args.terrain,
            "--precision", args.precision, "--run-dir", str(run_dir)]


def run_ablations(args) -> int:
    if args.iterations <= 0:
        raise ValueError(f"--iterations must be positive, got {args.iterations}")
    dest = Path(args.dest)
    dest.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:               # seed-major: an early stop still leaves whole seeds
        for variant in args.variants:
            name = f"{variant}_s{seed}"
            if (dest / f"{name}.pt").is_file():
                print(f"{name}: shipped already, kept")
                continue
            run_dir = Path(args.runs) / name
            train = train_args(args, run_dir, variant, seed)
            resume = ["--resume"] if (run_dir / "run.json").is_file() else []
            print(f"{name}: tumbler {shlex.join(train + resume)}", flush=True)
            # a child process per run: each starts from a clean torch / MuJoCo state
            done = subprocess.run([sys.executable, "-m", "tumbler_app.cli", *train, *resume])
            if done.returncode != 0:
                raise ValueError(f"{name}: training exited with {done.returncode}; see above")
            shipped = ship(run_dir / f"model_{args.iterations}.pt", dest / f"{name}.pt",
                           f"tumbler {shlex.join(train)}")
            print(f"{name}: shipped {shipped}", flush=True)
    return 0
