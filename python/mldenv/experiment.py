"""The paper's experiment (``mldenv reproduce``): both arms learning at once, with the
person in the cell and without (the original's ablation), over several seeds.

Writes into the output directory:

- ``runs/<condition>/seed<k>/``: each training run (see :class:`~mldenv.training.Trainer`)
  and its ``evaluation.json`` (held-out episodes with the person, both arms moving);
- ``curves.png`` and ``curves.csv``: per-episode return of robot-1 and robot-2 against
  training steps, mean and spread over seeds, per condition;
- ``evaluation.md`` and ``report.md``: the evaluation table and what the numbers say,
  including whether robot-2 (far from the person) learns faster than robot-1.

A killed ``reproduce`` started again with the same output goes on: finished runs are kept,
runs with a checkpoint resume from it.
"""

from __future__ import annotations

import csv
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from mldenv.workspace import AGENTS

__all__ = ["ExperimentConfig", "learning_curves", "plot_curves", "reproduce"]

CONDITIONS = {"person": {"human": True}, "no_person": {"human": False}}
#: Success rate (training episodes, per curve bin) that counts as "has learned".
LEARNED = 0.5


@dataclass
class ExperimentConfig:
    output: Path = Path("results")
    seeds: int = 3
    timesteps: int = 56_000
    workers: int = 2
    eval_episodes: int = 30
    conditions: tuple[str, ...] = ("person", "no_person")
    obstacle_source: str = "privileged"
    train: dict[str, Any] = field(default_factory=dict)
    """Training options shared by every run (:class:`~mldenv.training.TrainConfig`)."""
    bin: int = 2000

    def __post_init__(self) -> None:
        self.output = Path(self.output)
        if self.seeds < 1 or self.timesteps < 1 or self.workers < 1 or self.eval_episodes < 1:
            raise ValueError("seeds, timesteps, workers and eval_episodes must be >= 1")
        unknown = set(self.conditions) - set(CONDITIONS)
        if unknown or not self.conditions:
            raise ValueError(
                f"conditions must be among {sorted(CONDITIONS)}, got {self.conditions}"
            )


def _run(run_dir: str, options: dict[str, Any], eval_episodes: int) -> dict[str, Any]:
    """One seed of one condition: train (or resume), save, evaluate with the person."""
    from mldenv.evaluation import evaluate
    from mldenv.training import TrainConfig, Trainer, trained_world

    run = Path(run_dir)
    done = run / "evaluation.json"
    if done.is_file():
        result: dict[str, Any] = json.loads(done.read_text())
        return result
    start = time.perf_counter()
    if (run / "checkpoint" / "state.pkl").is_file():
        trainer = Trainer.resume(run, options["timesteps"])
    else:
        trainer = Trainer(TrainConfig.from_dict(options), run)
    try:
        trainer.train()
        trainer.save()
    finally:
        trainer.close()
    train_s = time.perf_counter() - start
    ev = evaluate(
        str(run / "robot_1"),
        str(run / "robot_2"),
        eval_episodes,
        human=True,
        **trained_world(str(run / "robot_1")),
    )
    result = {"metrics": ev.metrics, "train_seconds": train_s}
    ev.to_json(run / "evaluation_episodes.json")
    done.write_text(json.dumps(result, indent=2, default=_nan_none) + "\n")
    return result


def _nan_none(v: Any) -> Any:
    return None


def reproduce(config: ExperimentConfig, progress: bool = False) -> Path:
    """Runs the experiment (see the module docstring); returns the report's path."""
    out = config.output
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    jobs = {}
    for cond in config.conditions:
        for seed in range(config.seeds):
            options = {
                **config.train,
                **CONDITIONS[cond],
                "obstacle_source": config.obstacle_source,
                "seed": seed,
                "timesteps": config.timesteps,
                "progress": False,
            }
            jobs[(cond, seed)] = (str(out / "runs" / cond / f"seed{seed}"), options)
    results: dict[tuple[str, int], dict[str, Any]] = {}
    ctx = get_context("spawn")
    with ProcessPoolExecutor(config.workers, mp_context=ctx) as pool:
        futures = {
            key: pool.submit(_run, run_dir, opts, config.eval_episodes)
            for key, (run_dir, opts) in jobs.items()
        }
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(futures), desc="reproduce", unit="run")
        for key, fut in futures.items():
            results[key] = fut.result()
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    # Wall time over every invocation that worked on this output (a resumed experiment
    # adds its part).
    timing = out / "timing.json"
    before = json.loads(timing.read_text())["wall_seconds"] if timing.is_file() else 0.0
    wall = before + time.perf_counter() - start
    timing.write_text(json.dumps({"wall_seconds": round(wall, 1)}) + "\n")
    runs = {
        cond: [Path(jobs[(cond, s)][0]) for s in range(config.seeds)] for cond in config.conditions
    }
    curves = learning_curves(runs, config.bin)
    plot_curves(curves, out / "curves.png")
    write_curves_csv(curves, out / "curves.csv")
    table = evaluation_table(results, config)
    (out / "evaluation.md").write_text(table + "\n")
    report = out / "report.md"
    report.write_text(_report(config, curves, results, table, wall))
    return report


def _episodes(run: Path) -> dict[str, list[dict[str, Any]]]:
    from mldenv.training import read_episodes

    return read_episodes(run / "episodes.csv")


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
        per_run = [_episodes(r) for r in runs]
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


def evaluation_table(
    results: dict[tuple[str, int], dict[str, Any]], config: ExperimentConfig
) -> str:
    """Held-out evaluation with the person, mean over seeds (min to max in brackets)."""
    keys = [
        ("success rate", "success_rate", "{:.0%}"),
        ("return", "return_mean", "{:.1f}"),
        ("time to goal, s", "time_to_goal", "{:.2f}"),
        ("min person distance, m", "min_person_distance", "{:.2f}"),
        ("arm-person contact episodes", "arm_person_episodes", "{:.0f}"),
        ("arm-arm contact episodes", "arm_arm_episodes", "{:.0f}"),
        ("arm-table contact episodes", "arm_table_episodes", "{:.0f}"),
        ("time in 0.40 m spheres, s", "time_in_spheres", "{:.2f}"),
    ]
    head = ["condition (trained)", "arm"] + [k[0] for k in keys]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cond in config.conditions:
        for agent in AGENTS:
            cells = [cond.replace("_", " "), agent.replace("_", "-")]
            for _, key, fmt in keys:
                vals = [results[(cond, s)]["metrics"][agent][key] for s in range(config.seeds)]
                vals = [v for v in vals if v is not None and np.isfinite(v)]
                if not vals:
                    cells.append("n/a")
                    continue
                mean, lo, hi = np.mean(vals), np.min(vals), np.max(vals)
                cells.append(f"{fmt.format(mean)} [{fmt.format(lo)}, {fmt.format(hi)}]")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _report(
    config: ExperimentConfig,
    curves: dict[str, dict[str, dict[str, np.ndarray]]],
    results: dict[tuple[str, int], dict[str, Any]],
    table: str,
    wall: float,
) -> str:
    lines = [
        "# mldenv reproduce: both arms learning in the shared cell",
        "",
        f"{config.seeds} seeds x {len(config.conditions)} conditions, {config.timesteps:,} "
        f"steps per arm, 40-step episodes, obstacle source `{config.obstacle_source}`, "
        f"{config.workers} runs at a time; wall time {wall / 60:.1f} min (all invocations).",
        "",
        "![curves](curves.png)",
        "",
        "## Which arm learns faster",
        "",
        f"Learning speed: training steps until the success rate of an arm's training "
        f"episodes (per {config.bin:,}-step bin) first reaches {LEARNED:.0%}, per seed, "
        "compared seed by seed (the two arms of a seed learn in the same world); and the mean "
        "training success rate over the whole run (higher is faster).",
        "",
    ]
    for cond in config.conditions:
        arms = curves.get(cond, {})
        if set(arms) != set(AGENTS):
            continue
        stl = {a: steps_to_learn(arms[a]) for a in AGENTS}
        auc = {a: float(np.nanmean(arms[a]["success"])) for a in AGENTS}
        sooner = sum(r2 < r1 for r1, r2 in zip(stl["robot_1"], stl["robot_2"], strict=True))
        later = sum(r2 > r1 for r1, r2 in zip(stl["robot_1"], stl["robot_2"], strict=True))
        runs = len(stl["robot_1"])
        if sooner > runs / 2:
            verdict = "robot-2 learns faster than robot-1, as the paper found"
        elif later > runs / 2:
            verdict = "robot-2 does **not** learn faster than robot-1 here, unlike the paper"
        else:
            verdict = "no clear difference between the arms"
        lines.append(
            f"- **{cond.replace('_', ' ')}**: steps to {LEARNED:.0%} success per seed: robot-1 "
            f"{_steps(stl['robot_1'])}; robot-2 {_steps(stl['robot_2'])}. robot-2 got there "
            f"sooner in {sooner} of {runs} seeds, later in {later}; mean training success "
            f"robot-1 {auc['robot_1']:.1%}, robot-2 {auc['robot_2']:.1%}. Verdict (the seed "
            f"count decides): {verdict}."
        )
    lines += [
        "",
        "## Held-out evaluation",
        "",
        f"{config.eval_episodes} episodes per seed with the person walking at 0.3 to 1.5 m/s "
        "on seeds never used in training, both arms moving under their trained policies "
        "(deterministic actions); mean over seeds, [min, max] in brackets.",
        "",
        table,
        "",
        "Training seconds per run: "
        + ", ".join(
            f"{c} seed {s}: {results[(c, s)].get('train_seconds', float('nan')):.0f}"
            for c in config.conditions
            for s in range(config.seeds)
        ),
        "",
    ]
    return "\n".join(lines)


def _steps(values: list[float]) -> str:
    return ", ".join("never" if not np.isfinite(v) else f"{v:,.0f}" for v in values)
