"""PNG plots of the evaluation results (matplotlib, no display)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_paper(result: dict, path: Path) -> Path:
    terrains = result["terrains"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in terrains.items():
        steps = [int(k) for k in r["success_mean"]]
        a.errorbar(steps, list(r["success_mean"].values()), yerr=list(r["success_std"].values()), marker="o",
                   capsize=3, label=name)
        if r.get("vx_trace") and name.startswith("uneven"):
            b.plot(np.arange(len(r["vx_trace"])) * 0.02, r["vx_trace"], label=f"{name}")
    a.set(xlabel="control step", ylabel="success rate", ylim=(-0.02, 1.02),
          title=f"Fig. 6a: {result['mode']}, {result['agents']} agents x {result['repeats']} repeats")
    a.legend()
    b.axhline(result.get("command_mps", 0.8), color="k", ls="--", lw=1, label="command")
    b.set(xlabel="time since command (s)", ylabel="mean forward velocity (m/s)", title="Fig. 6b: forward velocity")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_push(results: list, path: Path) -> Path:
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="polar")
    for r in results:
        ang = np.radians([float(k) for k in r["max_survived_mps"]])
        val = list(r["max_survived_mps"].values())
        ax.plot(np.append(ang, ang[0]), np.append(val, val[0]), marker="o", label=r.get("label", r["mode"]))
    ax.set_title("Fig. 4c: largest kick survived (m/s)\n0 deg = pushed forward")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_estimator(result: dict, path: Path) -> Path:
    e, y = np.array(result["trace_estimate"]), np.array(result["trace_true"])
    t = np.arange(len(e)) * 0.02
    names = ["v_x (m/s)", "v_y (m/s)", "v_z (m/s)", "c_x (m)", "c_y (m)", "c_z (m)"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 5), sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(t, y[:, i], color="tab:green", lw=1.2, label="true")
        ax.plot(t, e[:, i], color="tab:orange", lw=1.0, label="estimate")
        ax.set_title(names[i], fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Fig. 1c: estimator, {result['mode']} (agent 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_ablation(result: dict, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    variants = list(result["variants"])
    x = np.arange(len(variants))
    for j, terrain in enumerate(("uneven4", "uneven8")):
        means = [result["variants"][v].get(terrain, {}).get("mean", np.nan) for v in variants]
        stds = [result["variants"][v].get(terrain, {}).get("std", 0.0) for v in variants]
        ax.bar(x + (j - 0.5) * 0.38, means, 0.38, yerr=stds, capsize=3, label=terrain)
    ax.set_xticks(x, variants)
    ax.set(ylabel="success at the last step", ylim=(0, 1.05), title="Fig. 1d / 7: ablations")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_robustness(result: dict, path: Path) -> Path:
    names = list(result["conditions"])
    rates = [result["conditions"][n]["upright_rate"] for n in names]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.bar(names, rates, color=["tab:green" if r >= result["bar"] else "tab:red" for r in rates])
    ax.axhline(result["bar"], color="k", ls="--", lw=1, label=f"bar {result['bar']}")
    ax.set(ylabel="upright rate", ylim=(0, 1.02), title=f"Robustness: {result['mode']}, {result['agents']} agents, 20 s")
    ax.tick_params(axis="x", rotation=30)
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
