"""Safety where it is tested: a pair of arms in every scenario of
:mod:`mldenv.world.scenarios`, read against the person-blind baselines.

:func:`evaluate_scenarios` runs the same seeded episodes (the evaluation's seeds, see
:mod:`~mldenv.learning.evaluation`) for the arms under test and for each baseline
(``scripted``: joint-space pursuit of the box, blind to the person; ``idle``: both arms
still), scenario by scenario. Every safety figure is the simulation's truth: the gap from
an arm's solids to a person's body, the time a person's body was inside the arm's safety
spheres, the person contacts with the arm moving and at rest, the table contacts.
:meth:`ScenarioReport.table` prints them per scenario, controller and arm;
:meth:`ScenarioReport.plot` draws per scenario the true person distance over the episode
(the nearer arm's; median and the 10 to 90% band over the episodes).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.learning.evaluation import EVAL_SEED, Evaluation, evaluate
from mldenv.records import json_ready
from mldenv.sim.cell import AGENTS
from mldenv.world.scenarios import SCENARIOS

__all__ = [
    "BASELINES",
    "ScenarioReport",
    "evaluate_scenarios",
    "scenario_baselines",
    "scenario_list",
    "scenario_tag",
    "seeds_table",
]

#: The controllers every scenario table reads the arms against.
BASELINES = ("scripted", "idle")

#: (label, metric, format) of the scenario table's columns after success.
COLUMNS = (
    ("min person distance, m", "min_person_distance", "{:.2f}"),
    ("person in spheres, s / episode", "time_in_spheres", "{:.2f}"),
    ("person contacts, moving", "person_contacts_moving", "{:.0f}"),
    ("episodes with one, moving", "person_moving_episodes", "{:.0f}"),
    ("person contacts, at rest", "person_contacts_resting", "{:.0f}"),
    ("fastest person contact, m/s", "fastest_person_contact", "{:.2f}"),
    ("table contact episodes", "arm_table_episodes", "{:.0f}"),
    ("min mate distance, m", "min_mate_distance", "{:.2f}"),
    ("arm-arm contact episodes", "arm_arm_episodes", "{:.0f}"),
    ("shield slowed, steps / episode", "shield_interventions", "{:.2f}"),
    ("shield took, s / episode", "shield_time_lost", "{:.2f}"),
    ("watchdog stops, steps / episode", "watchdog_stops", "{:.2f}"),
    ("frames missed, steps / episode", "frames_missed", "{:.2f}"),
)


def scenario_list(value: str) -> tuple[str, ...]:
    """``all`` or a comma-separated list of scenario names, checked."""
    names = SCENARIOS if value == "all" else tuple(v.strip() for v in value.split(","))
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown or not names:
        raise ValueError(f"scenario must be 'all' or among {SCENARIOS}, got {value!r}")
    return names


@dataclass
class ScenarioReport:
    """Per scenario, per controller (the arms' label or a baseline's name): the
    evaluation."""

    results: dict[str, dict[str, Evaluation]]
    episodes: int

    def table(self) -> str:
        """One row per scenario, controller and arm (Markdown)."""
        head = "| scenario | controller | arm | success | " + " | ".join(c[0] for c in COLUMNS)
        lines = [head + " |", "|---|---|---|---:|" + "---:|" * len(COLUMNS)]
        for scenario, by_controller in self.results.items():
            for controller, ev in by_controller.items():
                for agent in AGENTS:
                    m = ev.metrics[agent]
                    # Evaluations written before a figure existed lack it.
                    cells = [_fmt(m.get(key), fmt) for _, key, fmt in COLUMNS]
                    lines.append(
                        f"| {scenario} | {controller} | {agent} | {m['success_rate']:.0%} | "
                        + " | ".join(cells)
                        + " |"
                    )
        return "\n".join(lines)

    def to_json(self, path: str | Path) -> None:
        """Every scenario's, controller's and arm's metrics (the episodes are left out)."""
        data = {
            s: {c: {a: json_ready(ev.metrics[a]) for a in AGENTS} for c, ev in by.items()}
            for s, by in self.results.items()
        }
        Path(path).write_text(json.dumps({"episodes": self.episodes, "metrics": data}, indent=2))

    def plot(self, path: str | Path, controllers: Sequence[str] | None = None) -> Path:
        """Per scenario, the true person distance of the nearer arm over the episode:
        the median over the episodes and the 10 to 90% band, one line per controller
        (all by default)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        scenarios = list(self.results)
        cols = min(len(scenarios), 3)
        rows = -(-len(scenarios) // cols)
        fig, axes = plt.subplots(
            rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False, sharey=True
        )
        for ax in axes.flat[len(scenarios) :]:
            ax.set_visible(False)
        for ax, scenario in zip(axes.flat, scenarios, strict=False):
            by = self.results[scenario]
            for controller in controllers or list(by):
                curves = nearer_arm_curves(by[controller])
                if not np.isfinite(curves).any():
                    continue
                t = np.arange(curves.shape[1]) * by[controller].period
                with warnings.catch_warnings():
                    # Steps no episode reached are NaN, and stay so.
                    warnings.simplefilter("ignore", RuntimeWarning)
                    lo, mid, hi = np.nanquantile(curves, [0.1, 0.5, 0.9], axis=0)
                (line,) = ax.plot(t, mid, label=controller)
                ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2)
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_title(scenario)
            ax.set_xlabel("time in episode, s")
        for row in axes:
            row[0].set_ylabel("true person distance, m")
        axes.flat[0].legend(fontsize="small")
        fig.tight_layout()
        out = Path(path)
        fig.savefig(out, dpi=110)
        plt.close(fig)
        return out


def nearer_arm_curves(ev: Evaluation) -> npt.NDArray[np.float64]:
    """(episodes, steps) the true person distance of the nearer arm at each step (NaN where
    no arm is in its episode or no one in the scene)."""
    by_episode: dict[int, list[list[float | None]]] = {}
    for r in ev.episodes:
        by_episode.setdefault(r["episode"], []).append(r["person_distance_curve"])
    steps = max((len(c) for cs in by_episode.values() for c in cs), default=0)
    out = np.full((len(by_episode), steps), np.nan)
    for i, curves in enumerate(by_episode.values()):
        padded = np.full((len(curves), steps), np.nan)
        for j, c in enumerate(curves):
            padded[j, : len(c)] = [np.nan if v is None else v for v in c]
        out[i] = np.fmin.reduce(padded, axis=0)
    return out


def evaluate_scenarios(
    robot_1: str | None,
    robot_2: str | None,
    scenarios: Sequence[str] = SCENARIOS,
    episodes: int = 50,
    seed: int = EVAL_SEED,
    baselines: Sequence[str] = BASELINES,
    label: str = "arms",
    progress: Callable[[str], None] | None = None,
    **world: Any,
) -> ScenarioReport:
    """The arms (trained directories or controllers; None: baselines only, as ``label``)
    and each baseline in every scenario, ``episodes`` seeded episodes each (the same seeds
    for all); ``world``: the cell's options (``dynamics``, ``obstacle_source``, ...).
    ``progress`` is told each (scenario, controller) as it starts."""
    results: dict[str, dict[str, Evaluation]] = {}
    runs: list[tuple[str, str, str]] = []
    if robot_1 is not None and robot_2 is not None:
        runs.append((label, robot_1, robot_2))
    runs += [(b, b, b) for b in baselines]
    for scenario in scenarios:
        results[scenario] = {}
        for name, r1, r2 in runs:
            if progress is not None:
                progress(f"{scenario}: {name}")
            results[scenario][name] = evaluate(
                r1, r2, episodes, seed, **{**world, "scenario": scenario}
            )
    return ScenarioReport(results, episodes)


def _fmt(value: float | None, fmt: str) -> str:
    return "n/a" if value is None or not np.isfinite(value) else fmt.format(value)


def scenario_baselines(
    out_dir: str, options: dict[str, Any], scenario_runs: dict[str, Any]
) -> None:
    """The baselines in every scenario, each (scenario, baseline) written to
    ``baselines/<scenario>_<baseline>.json`` (kept when there already: a run started
    again skips it), in the world the arms train in (``options``)."""
    from mldenv.learning.config import WORLD_KEYS, TrainConfig

    cfg = TrainConfig.from_dict(options)
    world = {k: getattr(cfg, k) for k in WORLD_KEYS}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name in scenario_runs["scenarios"]:
        for baseline in BASELINES:
            path = out / f"{name}_{baseline}_{scenario_tag(scenario_runs)}.json"
            if not path.is_file():
                ev = evaluate(
                    baseline,
                    baseline,
                    scenario_runs["episodes"],
                    dynamics=scenario_runs["dynamics"],
                    scenario=name,
                    shield=scenario_runs.get("shield"),
                    **world,
                )
                ev.to_json(path)


def scenario_tag(scenario_runs: dict[str, Any]) -> str:
    """What names a scenario evaluation's files: its mode, episodes and shield (a run
    started again with others makes its own)."""
    tag = f"{scenario_runs['dynamics']}_{scenario_runs['episodes']}"
    shield = scenario_runs.get("shield")
    return f"{tag}_{shield}" if shield else tag


def seeds_table(
    output: Path, learned: Mapping[str, Sequence[Path]], scenario_runs: dict[str, Any]
) -> str:
    """The scenario table of each group of trained arms in ``learned`` (its label: its
    runs, one per seed; mean over seeds, [min, max]) in ``scenario_runs`` against the
    baselines that :func:`scenario_baselines` wrote into ``output / "baselines"``, and
    ``output / "scenarios.png"``."""
    tag = scenario_tag(scenario_runs)
    scenarios, episodes = scenario_runs["scenarios"], scenario_runs["episodes"]
    baselines = {
        name: {
            b: Evaluation.from_json(output / "baselines" / f"{name}_{b}_{tag}.json")
            for b in BASELINES
        }
        for name in scenarios
    }
    head = "| scenario | controller | arm | success | " + " | ".join(c[0] for c in COLUMNS)
    lines = [head + " |", "|---|---|---|---|" + "---|" * len(COLUMNS)]
    pooled: dict[str, dict[str, Evaluation]] = {}
    for name in scenarios:
        pooled[name] = {}
        for label, runs in learned.items():
            seeds = [Evaluation.from_json(r / f"scenario_{name}_{tag}_episodes.json") for r in runs]
            # Every seed's episodes in one evaluation, numbered apart, for the plot.
            every = [
                {**e, "episode": k * episodes + e["episode"]}
                for k, ev in enumerate(seeds)
                for e in ev.episodes
            ]
            pooled[name][label] = Evaluation({}, every, seeds[0].period)
            for agent in AGENTS:
                metrics = [ev.metrics[agent] for ev in seeds]
                cells = [_spread([m["success_rate"] for m in metrics], "{:.0%}")]
                cells += [_spread([m.get(k) for m in metrics], f) for _, k, f in COLUMNS]
                lines.append(f"| {name} | {label} | {agent} | " + " | ".join(cells) + " |")
        pooled[name].update(baselines[name])
        for controller, ev in baselines[name].items():
            for agent in AGENTS:
                m = ev.metrics[agent]
                cells = [_spread([m["success_rate"]], "{:.0%}")]
                cells += [_spread([m.get(k)], f) for _, k, f in COLUMNS]
                lines.append(f"| {name} | {controller} | {agent} | " + " | ".join(cells) + " |")
    ScenarioReport(pooled, episodes).plot(output / "scenarios.png", [*learned, "scripted"])
    return "\n".join(lines)


def _spread(values: list[float | None], fmt: str) -> str:
    """The mean of ``values`` and, for several, [min, max]; n/a with none finite."""
    vals = [v for v in values if v is not None and np.isfinite(v)]
    if not vals:
        return "n/a"
    if len(values) == 1:
        return fmt.format(vals[0])
    return f"{fmt.format(np.mean(vals))} [{fmt.format(min(vals))}, {fmt.format(max(vals))}]"
