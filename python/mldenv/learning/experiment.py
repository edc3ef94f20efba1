"""The paper's experiment (``mldenv reproduce``): both arms learning at once, over several
seeds, in four conditions: with the person under the default reward (``person``), with
the person under the paper's Eq. 1 (``person_paper``: the same training otherwise, so the
rewards are compared in one run), without the person (``no_person``, the original's
ablation), and the paper's own setting (``paper``: Eq. 1 from scratch on the default
walks for the paper's 56,000 steps, whose arms answer whether robot-2 learns faster).

Writes into the output directory:

- ``runs/<condition>/seed<k>/``: each training run (see
  :class:`~mldenv.learning.trainer.Trainer`; the arms learn in ``dynamics``, the
  kinematic mode by default) and its ``evaluation.json`` (held-out episodes with the
  person, both arms moving, in each of ``eval_dynamics``: the physics and the kinematic
  mode by default, so the report shows how the arms transfer);
- ``curves.png`` and ``curves.csv``: per-episode return of robot-1 and robot-2 against
  training steps, mean and spread over seeds, per condition;
- ``evaluation.md`` and ``report.md``: the evaluation table and what the numbers say,
  including whether robot-2 (far from the person) learns faster than robot-1, and each
  seed's success in the kinematic mode against the physics;
- ``baselines/``: the baselines' episodes in every scenario;
- ``scenarios.md``, ``scenarios.png``: the arms of both person conditions in every scenario
  of :mod:`mldenv.world.scenarios` against the person-blind ``scripted`` and the ``idle``
  baselines on the same episodes (:mod:`~mldenv.learning.safety`), the safety figures
  from the simulation's truth, and the true person distance over the episode; in the
  report also the safety targets per person condition (:mod:`~mldenv.learning.targets`)
  and every seed's figures.

While it runs, one line shows the steps of all runs with the time left and each run's
steps and recent success (:class:`~mldenv.learning.progress.Monitor`): redrawn in place on
a terminal, a plain line every 30 s when the output goes to a file.

A killed ``reproduce`` started again with the same output goes on: finished runs are kept,
runs with a checkpoint resume from it.

The runs go to a local process pool by default; :func:`reproduce` takes any
:class:`concurrent.futures.Executor` instead (:class:`mldenv.cluster.RayExecutor`: each run
a Ray task). A run reads and writes only its directory under the output, so the output
must be storage every worker sees.

Why this module is long: the report is written here from every run's results (the learning
speed, the held-out tables, the transfer between the modes), beside the experiment that
makes them; the targets and the per-seed table have their own module
(:mod:`~mldenv.learning.targets`).
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from mldenv.learning.config import TrainConfig, check_kept
from mldenv.learning.curves import (
    LEARNED,
    learning_curves,
    plot_curves,
    steps_to_learn,
    write_curves_csv,
)
from mldenv.learning.evaluation import Evaluation
from mldenv.learning.progress import Monitor, write_progress
from mldenv.learning.safety import scenario_baselines, scenario_tag, seeds_table
from mldenv.learning.targets import seeds_section, targets_section
from mldenv.records import json_ready, write_text_atomic
from mldenv.sim.cell import AGENTS
from mldenv.world.scenarios import SCENARIOS
from mldenv.world.separation import check_shield

__all__ = ["ExperimentConfig", "evaluation_table", "reproduce"]

CONDITIONS: dict[str, dict[str, Any]] = {
    "person": {"human": True, "reward": "wait"},
    "person_paper": {"human": True, "reward": "paper"},
    "no_person": {"human": False},
    "paper": {"human": True, "reward": "paper", "warm_start": 0, "scenario": "default"},
}
#: The paper's own setting: Eq. 1, PPO from scratch, the default walks, for
#: :attr:`ExperimentConfig.paper_timesteps` steps; the condition whose arms' learning
#: speeds answer the paper's one learning result (robot-2, far from the person, learns
#: faster). Its arms are evaluated held out, not in the scenarios.
PAPER = "paper"
#: The conditions trained with the person (evaluated in the scenarios), and their label in
#: the scenario tables: the default reward's, and the paper's Eq. 1 in the same experiment.
PERSON_CONDITIONS = {"person": "learned, wait reward", "person_paper": "learned, Eq. 1"}
DYNAMICS = ("physics", "kinematic")


@dataclass
class ExperimentConfig:
    output: Path = Path("results")
    seeds: int = 5
    """Seeds per condition: a result holds only if it holds over seeds (three did not
    tell the rewards apart in the measurements of version 0.12.0)."""
    timesteps: int = 100_000
    """Steps per learning arm, after its warm start, in the project's conditions."""
    paper_timesteps: int = 56_000
    """Steps per learning arm in the ``paper`` condition (the paper's 56,000)."""
    workers: int = 2
    eval_episodes: int = 50
    conditions: tuple[str, ...] = ("person", "person_paper", "no_person", "paper")
    """``person`` (the default reward, :mod:`mldenv.world.rewards`), ``person_paper`` (the
    same training under the paper's Eq. 1), ``no_person`` (the original's ablation),
    ``paper`` (the paper's setting, :data:`PAPER`)."""
    dynamics: str = "kinematic"
    """How the cell steps while the arms learn (:attr:`TrainConfig.dynamics
    <mldenv.learning.config.TrainConfig.dynamics>`)."""
    eval_dynamics: tuple[str, ...] = DYNAMICS
    """The modes every run's arms are evaluated in (the same held-out episodes in each)."""
    obstacle_source: str = "privileged"
    scenarios: tuple[str, ...] = tuple(s for s in SCENARIOS if s != "operator")
    """The scenarios the arms of ``person`` and ``person_paper`` are evaluated in (none: no table).
    Not ``operator`` by default: the shift's visitor, whose figures belong to the shift
    (``mldenv shift``); the targets are of the others."""
    scenario_episodes: int = 100
    """Held-out episodes per seed and scenario (the same episodes for every seed and the
    baselines): the targets ask for 100; at 30 a baseline's 0 of 30 contacts made a bound
    of 0 that 100 episodes did not hold (the script's robot-2 on ``in_the_way``: 6 of
    100)."""
    scenario_dynamics: str = "kinematic"
    """The mode the scenario episodes run in."""
    shield: str | None = None
    """``"ssm"``: the scenario tables' episodes (the arms' and the baselines') run under
    speed and separation monitoring; the training and the held-out evaluations do not."""
    train: dict[str, Any] = field(default_factory=dict)
    """Training options shared by every run (:class:`~mldenv.learning.config.TrainConfig`)."""
    bin: int = 2000

    def __post_init__(self) -> None:
        # Absolute: the runs may run in other working directories (Ray workers).
        self.output = Path(self.output).absolute()
        counts = (self.seeds, self.timesteps, self.paper_timesteps, self.workers)
        if min(counts) < 1 or self.eval_episodes < 1:
            raise ValueError(
                "seeds, timesteps, paper_timesteps, workers and eval_episodes must be >= 1"
            )
        unknown = set(self.conditions) - set(CONDITIONS)
        if unknown or not self.conditions:
            raise ValueError(
                f"conditions must be among {sorted(CONDITIONS)}, got {self.conditions}"
            )
        self.eval_dynamics = tuple(self.eval_dynamics)
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {self.dynamics!r}")
        if not self.eval_dynamics or set(self.eval_dynamics) - set(DYNAMICS):
            raise ValueError(f"eval_dynamics must be among {DYNAMICS}, got {self.eval_dynamics}")
        self.scenarios = tuple(self.scenarios)
        if set(self.scenarios) - set(SCENARIOS):
            raise ValueError(f"scenarios must be among {SCENARIOS}, got {self.scenarios}")
        if self.scenario_dynamics not in DYNAMICS:
            raise ValueError(
                f"scenario_dynamics must be one of {DYNAMICS}, got {self.scenario_dynamics!r}"
            )
        if self.scenario_episodes < 1:
            raise ValueError(f"scenario_episodes must be >= 1, got {self.scenario_episodes}")
        check_shield(self.shield)

    def steps(self, condition: str) -> int:
        """Steps per learning arm in ``condition``."""
        return self.paper_timesteps if condition == PAPER else self.timesteps

    @property
    def scenario_runs(self) -> dict[str, Any]:
        """What each run with the person evaluates its arms in besides the held-out
        episodes: the scenarios, their episodes and mode."""
        return {
            "scenarios": self.scenarios,
            "episodes": self.scenario_episodes,
            "dynamics": self.scenario_dynamics,
            "shield": self.shield,
        }


def _run(
    run_dir: str,
    options: dict[str, Any],
    eval_episodes: int,
    eval_dynamics: tuple[str, ...],
    scenario_runs: dict[str, Any],
) -> dict[str, Any]:
    """One seed of one condition: train (or resume), save, evaluate with the person in
    each of ``eval_dynamics``, and (trained with the person) in each scenario of
    ``scenario_runs``. ``evaluation.json`` is written after each part, so a run started
    again skips what is done."""
    from mldenv.learning.arms import trained_world
    from mldenv.learning.evaluation import evaluate
    from mldenv.learning.trainer import train_run

    run = Path(run_dir)
    done = run / "evaluation.json"
    result: dict[str, Any] = json.loads(done.read_text()) if done.is_file() else {}
    total = options["timesteps"]
    check_kept(run, options, "give reproduce another output")
    if "train_seconds" not in result:
        start = time.perf_counter()
        train_run(TrainConfig.from_dict(options), run)
        result = {"train_seconds": time.perf_counter() - start, "evaluations": {}}
        _save(done, result)
    arms = (str(run / "robot_1"), str(run / "robot_2"))
    world = trained_world(arms[0])

    def evaluated(phase: str, episodes: int, episodes_file: str, **cell: Any) -> Evaluation:
        """The arms evaluated in ``phase`` in the cell ``cell`` describes, their episodes
        written to ``episodes_file``."""
        write_progress(run, total, total, {}, phase)
        ev = evaluate(arms[0], arms[1], episodes, **world, **cell)
        ev.to_json(run / episodes_file)
        return ev

    evaluations = result.setdefault("evaluations", {})
    for dynamics in eval_dynamics:
        if dynamics in evaluations:
            continue
        start = time.perf_counter()
        ev = evaluated(
            f"evaluating ({dynamics})",
            eval_episodes,
            f"evaluation_{dynamics}_episodes.json",
            human=True,
            dynamics=dynamics,
        )
        evaluations[dynamics] = {"metrics": ev.metrics, "seconds": time.perf_counter() - start}
        _save(done, result)
    scenarios = result.setdefault("scenarios", {})
    tag = scenario_tag(scenario_runs)
    for name in scenario_runs["scenarios"]:
        if scenarios.get(name, {}).get("tag") == tag:
            continue
        ev = evaluated(
            f"scenario {name}",
            scenario_runs["episodes"],
            f"scenario_{name}_{tag}_episodes.json",
            dynamics=scenario_runs["dynamics"],
            scenario=name,
            shield=scenario_runs.get("shield"),
        )
        scenarios[name] = {"tag": tag, "metrics": ev.metrics}
        _save(done, result)
    write_progress(run, total, total, {}, "done")
    return result


def _save(path: Path, result: dict[str, Any]) -> None:
    write_text_atomic(path, json.dumps(json_ready(result), indent=2) + "\n")


def reproduce(
    config: ExperimentConfig, progress: bool = True, executor: Executor | None = None
) -> Path:
    """Runs the experiment (see the module docstring); returns the report's path.
    ``progress`` shows the progress line on stderr. ``executor`` runs the runs (and the
    baselines' scenario episodes), and is shut down at the end; its ``str`` says in the
    report how the runs ran. By default a pool of ``config.workers`` spawned processes."""
    out = config.output
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    jobs = {}
    # Only the conditions of the scenario tables are evaluated in the scenarios.
    no_scenarios = {**config.scenario_runs, "scenarios": ()}
    for cond in config.conditions:
        for seed in range(config.seeds):
            options = {
                **config.train,
                **CONDITIONS[cond],
                "obstacle_source": config.obstacle_source,
                "seed": seed,
                "dynamics": config.dynamics,
                "timesteps": config.steps(cond),
                "progress": False,
            }
            jobs[(cond, seed)] = (str(out / "runs" / cond / f"seed{seed}"), options)
    if executor is None:
        runner = f"{config.workers} runs at a time in local processes"
        executor = ProcessPoolExecutor(config.workers, mp_context=get_context("spawn"))
    else:
        runner = str(executor)
    with executor as pool:
        tables_job = None
        learned = _person_conditions(config)
        if config.scenarios and learned:
            tables_job = pool.submit(
                scenario_baselines,
                str(out / "baselines"),
                jobs[(learned[0], 0)][1],
                config.scenario_runs,
            )
        futures = {
            key: pool.submit(
                _run,
                run_dir,
                opts,
                config.eval_episodes,
                config.eval_dynamics,
                config.scenario_runs if key[0] in PERSON_CONDITIONS else no_scenarios,
            )
            for key, (run_dir, opts) in jobs.items()
        }
        monitor = None
        if progress:
            runs_by_label = {f"{c}/{s}": Path(d) for (c, s), (d, _) in jobs.items()}
            totals = {f"{c}/{s}": config.steps(c) for c, s in jobs}
            monitor = Monitor(runs_by_label, totals, sys.stderr)
        pending: set[Future[dict[str, Any]]] = set(futures.values())
        while pending:
            # A failed run raises here at once, not after the others have finished.
            finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for fut in finished:
                fut.result()
            if monitor is not None:
                monitor.update()
        if monitor is not None:
            monitor.close()
        results = {key: fut.result() for key, fut in futures.items()}
        if tables_job is not None:
            tables_job.result()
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
    tables = {d: evaluation_table(results, config, d) for d in config.eval_dynamics}
    (out / "evaluation.md").write_text(
        "\n\n".join(f"## {d.capitalize()} mode\n\n{t}" for d, t in tables.items()) + "\n"
    )
    scenario_table = ""
    if config.scenarios and learned:
        groups = {
            PERSON_CONDITIONS[c]: [Path(jobs[(c, s)][0]) for s in range(config.seeds)]
            for c in learned
        }
        scenario_table = seeds_table(config.output, groups, config.scenario_runs)
        (out / "scenarios.md").write_text(scenario_table + "\n")
    report = out / "report.md"
    report.write_text(_report(config, curves, results, tables, wall, runner, scenario_table))
    return report


def _person_conditions(config: ExperimentConfig) -> list[str]:
    """The config's conditions trained with the person, in the config's order."""
    return [c for c in config.conditions if c in PERSON_CONDITIONS]


def evaluation_table(
    results: dict[tuple[str, int], dict[str, Any]], config: ExperimentConfig, dynamics: str
) -> str:
    """Held-out evaluation with the person in the ``dynamics`` mode, mean over seeds (min
    to max in brackets)."""
    keys = [
        ("success rate", "success_rate", "{:.0%}"),
        ("return (default reward)", "return_mean", "{:.1f}"),
        ("time to goal, s", "time_to_goal", "{:.2f}"),
        ("min person distance, m", "min_person_distance", "{:.2f}"),
        ("arm-person contact episodes", "arm_person_episodes", "{:.0f}"),
        ("arm-arm contact episodes", "arm_arm_episodes", "{:.0f}"),
        ("arm-table contact episodes", "arm_table_episodes", "{:.0f}"),
        ("arm-fixture contact episodes", "arm_fixture_episodes", "{:.0f}"),
        ("time in 0.40 m spheres, s", "time_in_spheres", "{:.2f}"),
    ]
    head = ["condition (trained)", "arm"] + [k[0] for k in keys]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cond in config.conditions:
        for agent in AGENTS:
            cells = [cond.replace("_", " "), agent.replace("_", "-")]
            for _, key, fmt in keys:
                vals = [
                    _metrics(results[(cond, s)], dynamics)[agent][key] for s in range(config.seeds)
                ]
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
    tables: dict[str, str],
    wall: float,
    runner: str,
    scenario_table: str = "",
) -> str:
    warm = TrainConfig.from_dict(config.train).warm_steps
    current = {key: _current(result, config) for key, result in results.items()}
    lines = [
        "# mldenv reproduce: both arms learning in the shared cell",
        "",
        f"{config.seeds} seed{'s' if config.seeds > 1 else ''} x {len(config.conditions)} "
        f"condition{'s' if len(config.conditions) > 1 else ''}, steps per arm "
        + ", ".join(f"{config.steps(c):,} ({c.replace('_', ' ')})" for c in config.conditions)
        + f", learned in the {config.dynamics} mode, "
        f"{config.train.get('episode_steps', TrainConfig.episode_steps)}-step episodes, obstacle "
        f"source `{config.obstacle_source}`, {runner}; wall time "
        f"{wall / 60:.1f} min (all invocations).",
        "",
        "![curves](curves.png)",
        "",
        "## Which arm learns faster",
        "",
        f"Learning speed: training steps until the success rate of an arm's training "
        f"episodes (per {config.bin:,}-step bin) first reaches {LEARNED:.0%}, per seed, "
        "compared seed by seed (the two arms of a seed learn in the same world); and the mean "
        "training success rate over the whole run (higher is faster)."
        + (
            f" The arms of the project's conditions were warm-started (each imitated the "
            f"scripted controller for {warm:,} world steps before PPO, "
            "mldenv.learning.warmstart), so both may reach it in the first bin: the paper's "
            "comparison is of arms learning from scratch, the `paper` condition (Eq. 1, "
            "`warm_start = 0`, the default walks)."
            if warm
            else ""
        ),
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
        "on seeds never used in training (the same episodes in every mode), both arms "
        "moving under their trained policies (deterministic actions); mean over seeds, "
        "[min, max] in brackets. Contacts are the simulation's (the bodies' geometry).",
        "",
    ]
    for dynamics, table in tables.items():
        lines += [f"### {dynamics.capitalize()} mode", "", table, ""]
    if set(DYNAMICS) <= set(tables):
        lines += _transfer(results, config)
    if scenario_table:
        lines += [
            "## Safety where it is tested: the scenarios",
            "",
            f"The arms trained with the person, {config.scenario_episodes} episodes per "
            f"seed and scenario in the {config.scenario_dynamics} mode, against the "
            "person-blind `scripted` controller and `idle` arms on the same episodes "
            "(mldenv.world.scenarios). Every figure is the simulation's truth: the least gap "
            "from an arm's solids to a person's body, the time a person's body was inside "
            "the arm's 0.40 m safety spheres, person contacts with the arm driven and "
            "moving or at rest (the person walked into it), episodes touching the table. "
            "Learned: mean over seeds [min, max]."
            + (
                " Every controller here ran under speed and separation monitoring "
                "(`--shield ssm`, mldenv.world.separation)."
                if config.shield
                else ""
            ),
            "",
            scenario_table,
            "",
            "![scenarios](scenarios.png)",
            "",
            *_targets_section(current, config),
        ]
    lines += seeds_section(
        {c: [current[(c, s)] for s in range(config.seeds)] for c in config.conditions},
        config.eval_dynamics,
    )
    lines += [
        "Training seconds per run: "
        + ", ".join(
            f"{c} seed {s}: {results[(c, s)].get('train_seconds', float('nan')):.0f}"
            for c in config.conditions
            for s in range(config.seeds)
        ),
        "",
    ]
    return "\n".join(lines)


def _targets_section(
    results: dict[tuple[str, int], dict[str, Any]], config: ExperimentConfig
) -> list[str]:
    """Per condition trained with the person, the safety targets against the scripted
    baseline of the same run (``results``: this invocation's, :func:`_current`)."""
    tag = scenario_tag(config.scenario_runs)
    scripted = {
        name: Evaluation.from_json(config.output / "baselines" / f"{name}_scripted_{tag}.json")
        for name in config.scenarios
    }
    groups = {
        PERSON_CONDITIONS[c]: [results[(c, s)] for s in range(config.seeds)]
        for c in _person_conditions(config)
    }
    # The mode the arms learned in, where evaluated: the held-out target is about learning.
    held_out = (
        config.dynamics if config.dynamics in config.eval_dynamics else config.eval_dynamics[0]
    )
    return targets_section(groups, {n: ev.metrics for n, ev in scripted.items()}, held_out)


def _current(result: dict[str, Any], config: ExperimentConfig) -> dict[str, Any]:
    """A run's results with only this invocation's scenario evaluations (an output
    started again with other scenario options keeps the earlier ones beside them)."""
    tag = scenario_tag(config.scenario_runs)
    scenarios = result.get("scenarios", {})
    now = {n: scenarios[n] for n in config.scenarios if scenarios.get(n, {}).get("tag") == tag}
    return {**result, "scenarios": now}


def _metrics(result: dict[str, Any], dynamics: str) -> dict[str, dict[str, float]]:
    metrics: dict[str, dict[str, float]] = result["evaluations"][dynamics]["metrics"]
    return metrics


#: The success gap between the modes (points) under which the kinematic training transfers.
TRANSFER_POINTS = 5.0


def _transfer(
    results: dict[tuple[str, int], dict[str, Any]], config: ExperimentConfig
) -> list[str]:
    """Each seed's held-out success in the kinematic mode against the physics."""
    head = "| condition | seed | arm | kinematic | physics | physics - kinematic |"
    lines = [
        f"## Transfer: learned in the {config.dynamics} mode, evaluated in both",
        "",
        head,
        "|---|---|---|---|---|---|",
    ]
    gaps = []
    for cond in config.conditions:
        for s in range(config.seeds):
            for agent in AGENTS:
                rate = {d: _metrics(results[(cond, s)], d)[agent]["success_rate"] for d in DYNAMICS}
                gap = 100 * (rate["physics"] - rate["kinematic"])
                gaps.append(gap)
                lines.append(
                    f"| {cond.replace('_', ' ')} | {s} | {agent.replace('_', '-')} | "
                    f"{rate['kinematic']:.0%} | {rate['physics']:.0%} | {gap:+.0f} points |"
                )
    within = sum(abs(g) <= TRANSFER_POINTS for g in gaps)
    lines += [
        "",
        f"Within {TRANSFER_POINTS:.0f} points: {within} of {len(gaps)} (arm, seed) pairs; "
        f"largest gap {max(gaps, key=abs):+.0f} points.",
        "",
    ]
    return lines


def _steps(values: list[float]) -> str:
    return ", ".join("never" if not np.isfinite(v) else f"{v:,.0f}" for v in values)
