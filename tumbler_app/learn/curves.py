"""Learning curves of a run as a PNG: mean reward, mean episode length and estimator loss
against iteration, read from the run's history.jsonl."""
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
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(7, 8), sharex=True)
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
