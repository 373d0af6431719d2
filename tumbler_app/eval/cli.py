"""`tumbler eval --suite ...`: load checkpoints, run a suite, write JSON (and PNG plots)."""
from __future__ import annotations

import json
import time
from pathlib import Path

from ..sim.modes import MODE_NAMES

SUITES = ("survival", "transitions", "recovery", "comedown", "paper", "push", "estimator", "ablation", "robustness")
ABLATION_VARIANTS = ("tumbler", "vanilla", "no-r3", "no-r5")


def add_eval_args(p) -> None:
    p.add_argument("--suite", required=True, choices=SUITES)
    p.add_argument("--mode", default="hind", choices=MODE_NAMES)
    p.add_argument("--checkpoint", help="policy file (default: checkpoints/<mode>.pt)")
    p.add_argument("--checkpoints", default="checkpoints", help="folder with quad/hind/front.pt (transitions)")
    p.add_argument("--vanilla", help="vanilla-ablation checkpoint to compare against (push suite)")
    p.add_argument("--ablation-dir", default="checkpoints/ablation-350",
                   help="folder of <variant>_s<seed>.pt files, variant in tumbler, vanilla, no-r3, no-r5")
    p.add_argument("--agents", type=int, default=100)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--terrain", action="append", help="paper/ablation suite terrains (repeatable)")
    p.add_argument("--condition", action="append",
                   help="robustness suite: run only this condition (repeatable; default all: nominal, damping1.0, "
                        "frictionloss0.3, payload3kg, floor_friction0.25, kd0.5, kd2, latency20ms, motor0.8)")
    p.add_argument("--friction", default=None,
                   help="paper suite: every agent's floor friction, or 'randomized' to draw it per agent from the "
                        "eval randomisation (default 1.0, as legged_gym's play script evaluates)")
    p.add_argument("--directions", type=int, default=8, choices=(8, 16))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--roll", type=float, default=None,
                   help="recovery suite: start rolled only this fraction (0, 1] of the way onto a side or the "
                        "back, to see how far getting up reaches (default 1: fully fallen, the bar's poses; "
                        "with --roll the after-kick part is skipped)")
    p.add_argument("--json", help="write the result here (default: results/<suite>_<mode>.json)")
    p.add_argument("--out", default="results", help="folder for JSON and PNG plots")
    p.add_argument("--update-card", action="store_true",
                   help="also write the result into the model card beside --checkpoint")
    p.add_argument("--merge", action="store_true",
                   help="paper suite: add these terrains to the result already in --json, which must have been "
                        "measured the same way (checkpoint, agents, steps, repeats, friction, seed)")


def _positive(name, value):
    if value <= 0:
        raise ValueError(f"--{name} must be positive, got {value}")


def _load(path: str, mode: str | None):
    from ..learn.checkpoint import CheckpointError, load_policy
    try:
        policy = load_policy(path)
    except CheckpointError as e:
        raise ValueError(f"{e}\n  (train one with: tumbler train --mode {mode or 'hind'})") from None
    if mode is not None and policy.mode != mode:
        raise ValueError(f"{path} is a {policy.mode!r} policy, but --mode is {mode!r}")
    return policy


def _paper_friction(text: str | None, suite: str) -> float | None:
    """--friction: None (the paper suite's default), 'randomized' (drawn per agent) or a number (its
    range is checked where the env takes it, EnvConfig.validate)."""
    from .paper import PAPER_FRICTION
    if text is None:
        return PAPER_FRICTION
    if suite != "paper":
        raise ValueError("--friction applies to --suite paper only")
    if text == "randomized":
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--friction must be a number or 'randomized', got {text!r}") from None


def _mergeable(dest: Path, args, ckpt: str, friction) -> dict:
    """The paper result in dest that --merge adds to, checked before anything runs."""
    if args.suite != "paper":
        raise ValueError("--merge applies to --suite paper only")
    try:
        earlier = json.loads(dest.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"--merge needs the earlier paper result in {dest}: {e}") from None
    now = {"suite": "paper", "mode": args.mode, "checkpoint": ckpt, "agents": args.agents, "steps": args.steps,
           "repeats": args.repeats, "floor_friction": "randomized" if friction is None else friction,
           "seed": args.seed}
    # results written before the seed was recorded were all measured at the default seed 0
    was = {k: earlier.get(k, 0 if k == "seed" else None) for k in now}
    differ = [f"{k} {was[k]!r} (now {v!r})" for k, v in now.items() if was[k] != v]
    if differ:
        raise ValueError(f"--merge: {dest} was measured differently: {', '.join(differ)}")
    return earlier


def run_eval(args) -> int:
    from . import paper, plots, survival
    from ..robot import parse_terrain
    for name in ("agents", "steps", "repeats"):
        _positive(name, getattr(args, name))
    roll = getattr(args, "roll", None)
    if roll is not None and not 0.0 < roll <= 1.0:
        raise ValueError(f"--roll must lie in (0, 1], got {roll}")
    if roll is not None and args.suite != "recovery":
        raise ValueError("--roll applies to --suite recovery only")
    conditions = getattr(args, "condition", None)
    if conditions and args.suite != "robustness":
        raise ValueError("--condition applies to --suite robustness only")
    if conditions:
        from .robustness import CONDITIONS
        unknown = [c for c in conditions if c not in CONDITIONS]
        if unknown:
            raise ValueError(f"unknown condition {', '.join(unknown)}; choose from {', '.join(CONDITIONS)}")
    friction = _paper_friction(getattr(args, "friction", None), args.suite)
    if roll is not None and args.update_card:
        raise ValueError("--roll is a diagnostic; the model card keeps the fully fallen figure (drop --update-card)")
    terrains = args.terrain or list(paper.PAPER_TERRAINS)
    for t in terrains:
        parse_terrain(t)
    ckpt = args.checkpoint or str(Path(args.checkpoints) / f"{args.mode}.pt")
    dest = Path(args.json) if args.json else Path(args.out) / f"{args.suite}_{args.mode}.json"
    earlier = _mergeable(dest, args, ckpt, friction) if getattr(args, "merge", False) else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    png = None
    if args.suite == "survival":
        result = survival.survival(_load(ckpt, args.mode), args.mode, args.agents, args.seed)
    elif args.suite == "recovery":
        result = survival.recovery(_load(ckpt, args.mode), args.mode, args.agents, args.seed, roll=roll or 1.0)
        if roll is None:
            result["after_kicks"] = paper.kick_recovery(_load(ckpt, args.mode), args.mode, args.agents, args.seed)
        quad_file = Path(args.checkpoints) / "quad.pt"
        if roll is None and args.mode != "quad" and quad_file.is_file():
            # what the app does: the quad policy gets a robot up that cannot get up by itself
            result["with_quad"] = survival.recovery_with_quad(_load(ckpt, args.mode), _load(str(quad_file), "quad"),
                                                              args.mode, args.agents, args.seed)
    elif args.suite == "transitions":
        pols = {m: _load(str(Path(args.checkpoints) / f"{m}.pt"), m) for m in MODE_NAMES
                if (Path(args.checkpoints) / f"{m}.pt").exists()}
        result = survival.transitions(pols, args.agents, args.seed)
        result["missing"] = sorted(set(MODE_NAMES) - set(pols))
    elif args.suite == "comedown":
        if args.mode != "quad":
            raise ValueError("--suite comedown measures the quad policy coming down from bipedal stances; "
                             "use --mode quad")
        result = survival.come_down(_load(ckpt, "quad"), args.agents, args.seed)
    elif args.suite == "paper":
        result = paper.paper_suite(_load(ckpt, args.mode), args.mode, ckpt, args.agents, args.steps, args.repeats,
                                   terrains, args.seed, friction=friction)
        if earlier is not None:
            result["terrains"] = {**earlier["terrains"], **result["terrains"]}
        png = plots.plot_paper(result, out / f"paper_{args.mode}.png")
    elif args.suite == "push":
        runs = [dict(paper.push_suite(_load(ckpt, args.mode), args.mode, args.directions, seed=args.seed),
                     label="TumblerNet")]
        if args.vanilla:
            runs.append(dict(paper.push_suite(_load(args.vanilla, args.mode), args.mode, args.directions,
                                              seed=args.seed), label="vanilla PPO"))
        result = {"suite": "push", "mode": args.mode, "runs": runs}
        png = plots.plot_push(runs, out / f"push_{args.mode}.png")
    elif args.suite == "robustness":
        from .robustness import robustness_suite
        result = robustness_suite(_load(ckpt, args.mode), args.mode, args.agents, args.seed, conditions)
        png = plots.plot_robustness(result, out / f"robustness_{args.mode}.png")
    elif args.suite == "estimator":
        result = paper.estimator_suite(_load(ckpt, args.mode), args.mode, min(args.agents, 64), seed=args.seed)
        png = plots.plot_estimator(result, out / f"estimator_{args.mode}.png")
    else:
        result = ablation(args, terrains if args.terrain else ["uneven4", "uneven8"])
        png = plots.plot_ablation(result, out / f"ablation_{args.mode}.png")
    result["wall_s"] = round(time.time() - t0 + (earlier.get("wall_s", 0.0) if earlier else 0.0), 1)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(result, indent=1) + "\n")
    if args.update_card:
        from ..learn.ship import update_card_with_eval
        if args.suite == "ablation":
            # each ablation checkpoint's card gets the figures measured on that very file
            for v in result["variants"].values():
                for f, figures in v["files"].items():
                    own = {"suite": "ablation", "mode": args.mode, "agents": args.agents, "steps": args.steps,
                           "success_at_last_step": figures}
                    print(f"updated {update_card_with_eval(Path(f), own)}")
        else:
            print(f"updated {update_card_with_eval(Path(ckpt), _summary(result))}")
    print(json.dumps(_summary(result)))
    print(f"wrote {dest}" + (f" and {png}" if png else ""))
    return 0


def ablation(args, terrains) -> dict:
    """Success on uneven terrain for each variant and seed found in --ablation-dir."""
    from . import paper
    folder = Path(args.ablation_dir)
    variants = {}
    for v in ABLATION_VARIANTS:
        files = sorted(folder.glob(f"{v}_s*.pt"))
        if not files:
            continue
        per_terrain, per_file = {}, {str(f): {} for f in files}
        for t in terrains:
            rates = []
            for f in files:
                r = paper.paper_terrain_run(_load(str(f), args.mode), args.mode, t, args.agents, args.steps, args.seed)
                rates.append(list(r["success"].values())[-1])
                per_file[str(f)][t] = {"success": rates[-1], "vx_mean": r.get("vx_mean")}
            per_terrain[t] = {"mean": float(sum(rates) / len(rates)),
                              "std": float((sum((x - sum(rates) / len(rates)) ** 2 for x in rates) / len(rates)) ** 0.5),
                              "seeds": len(rates)}
        variants[v] = dict(per_terrain, files=per_file)
    if not variants:
        raise ValueError(f"no ablation checkpoints in {folder} (expected <variant>_s<seed>.pt, "
                         f"variant in {', '.join(ABLATION_VARIANTS)}; train with tumbler train --ablation ...)")
    return {"suite": "ablation", "mode": args.mode, "agents": args.agents, "steps": args.steps, "variants": variants}


def _summary(result: dict) -> dict:
    """The result without long traces, for the terminal."""
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if not k.startswith("trace") and k != "vx_trace"}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    return strip(result)
