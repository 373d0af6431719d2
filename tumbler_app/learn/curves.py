"""Learning curves of a run as a PNG: mean reward, mean episode length, estimator loss and, on
curriculum ground, the terrain level (overall and per tile type) against iteration, read from the
run's history.jsonl."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")   # headless: training runs without a display
import matplotlib.pyplot as plt  # noqa: E402

from tumbler_app.learn.progress import read_history  # noqa: E402

PANELS = (("mean_reward", "mean episode reward", "linear"),
          ("mean_episode_length", "mean episode length (steps)", "linear"),
          ("estimator_loss", "estimator loss (MSE v + MSE c)", "log"))


def plot_learning_curves(run_dir: Path, out: Path | None = None, title: str | None = None) -> Path | None:
    """Write <run_dir>/learning_curves.png (or out); None when there is no history yet."""
    run_dir = Path(run_dir)
    history = read_history(run_dir)
    if not history:
        return None
    out = Path(out) if out else run_dir / "learning_curves.png"
    curriculum = any(r.get("terrain_level") is not None for r in history)
    fig, axes = plt.subplots(len(PANELS) + curriculum, 1, figsize=(7, 8 + 2.5 * curriculum), sharex=True)
    if curriculum:
        _plot_levels(axes[-1], history)
    for ax, (key, label, scale) in zip(axes, PANELS):
        points = [(r["iteration"], r[key]) for r in history if r.get(key) is not None]
        if points:
            ax.plot(*zip(*points), linewidth=1.0)
            if scale == "log" and all(v > 0 for _, v in points):
                ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "not recorded", transform=ax.transAxes, ha="center", va="center", color="grey")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("iteration")
    last = history[-1]
    axes[0].set_title(title or f"{run_dir.name}: {last['iteration']} iterations, "
                              f"{last['samples'] / 1e6:.1f} M samples, {last['wall_s'] / 60:.0f} min")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_levels(ax, history: list) -> None:
    points = [(r["iteration"], r["terrain_level"]) for r in history if r.get("terrain_level") is not None]
    ax.plot(*zip(*points), linewidth=1.5, color="black", label="all")
    types = sorted({t for r in history for t in r.get("terrain_levels", {})})
    for t in types:
        per = [(r["iteration"], r["terrain_levels"][t]) for r in history if t in r.get("terrain_levels", {})]
        ax.plot(*zip(*per), linewidth=1.0, label=t)
    if types:
        ax.legend(fontsize=7, ncol=4, loc="upper left")
    ax.set_ylabel("curriculum level")
    ax.grid(alpha=0.3)
