"""Learning curves of training runs: per arm, the mean return and success rate of the
training episodes that ended in each bin of steps, then their spread over a group of runs
(a condition's seeds); plotted (``curves.png``), written as CSV, and the steps each run
took to learn."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from mldenv.learning.episodes import read_episodes
from mldenv.sim.cell import AGENTS

__all__ = ["LEARNED", "learning_curves", "plot_curves", "steps_to_learn", "write_curves_csv"]

#: Success rate (training episodes, per curve bin) that counts as "has learned".
LEARNED = 0.5


def learning_curves(
    groups: dict[str, list[Path]], bin_steps: int = 2000
) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Per group (a condition's seeds) and arm: the mean return and success rate of the
    episodes that ended in each ``bin_steps`` of training, then mean, std, min and max over
    the group's runs (bins every run reached)."""
    if bin_steps < 1:
        raise ValueError(f"bin must be >= 1, got {bin_steps}")
    curves: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for label, runs in groups.items():
        curves[label] = {}
        per_run = [read_episodes(r / "episodes.csv") for r in runs]
        for agent in AGENTS:
            returns, success = [], []
            for eps in per_run:
                rows = eps[agent]
                if not rows or rows[0]["timesteps"] == 0:
                    continue
                steps = np.array([r["timesteps"] for r in rows])
                bins = ((steps - 1) // bin_steps).astype(int)
                n = int(bins.max()) + 1
                ret = np.array([r["return"] for r in rows])
                suc = np.array([r["success"] for r in rows])
                count = np.bincount(bins, minlength=n)
                with np.errstate(invalid="ignore"):
                    returns.append(np.bincount(bins, ret, n) / count)
                    success.append(np.bincount(bins, suc, n) / count)
            if not returns:
                continue
            n = min(len(r) for r in returns)
            r = np.array([x[:n] for x in returns])
            s = np.array([x[:n] for x in success])
            curves[label][agent] = {
                "steps": (np.arange(n) + 1) * bin_steps,
                "mean": np.nanmean(r, axis=0),
                "std": np.nanstd(r, axis=0),
                "min": np.nanmin(r, axis=0),
                "max": np.nanmax(r, axis=0),
                "success": np.nanmean(s, axis=0),
                "success_runs": s,
                "runs": np.array(float(len(r))),
            }
    return curves


def plot_curves(curves: dict[str, dict[str, dict[str, np.ndarray]]], path: str | Path) -> None:
    """One panel per group: each arm's mean return per episode (line) and the spread over
    seeds (shaded, min to max) against training steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(6 * len(curves), 4), squeeze=False)
    colors = {"robot_1": "tab:red", "robot_2": "tab:blue"}
    for ax, (label, arms) in zip(axes[0], curves.items(), strict=True):
        for agent, c in arms.items():
            ax.plot(
                c["steps"],
                c["mean"],
                color=colors[agent],
                label=f"{agent.replace('_', '-')} ({int(c['runs'])} seeds)",
            )
            ax.fill_between(c["steps"], c["min"], c["max"], color=colors[agent], alpha=0.2)
        ax.set_title(label.replace("_", " "))
        ax.set_xlabel("training steps per arm")
        ax.set_ylabel("cumulative reward per episode")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_curves_csv(curves: dict[str, dict[str, dict[str, np.ndarray]]], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "condition",
                "agent",
                "steps",
                "return_mean",
                "return_std",
                "return_min",
                "return_max",
                "success_mean",
                "seeds",
            ]
        )
        for label, arms in curves.items():
            for agent, c in arms.items():
                for i, step in enumerate(c["steps"]):
                    w.writerow(
                        [
                            label,
                            agent,
                            int(step),
                            *(f"{c[k][i]:.4f}" for k in ("mean", "std", "min", "max", "success")),
                            int(c["runs"]),
                        ]
                    )


def steps_to_learn(c: dict[str, np.ndarray]) -> list[float]:
    """Per run: training steps until a curve bin's success rate first reached
    :data:`LEARNED` (inf if never)."""
    out = []
    for s in c["success_runs"]:
        hit = np.flatnonzero(np.nan_to_num(s) >= LEARNED)
        out.append(float(c["steps"][hit[0]]) if hit.size else float("inf"))
    return out
