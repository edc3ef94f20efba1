"""A sweep of ``mldenv train``: the grid of training options as Ray Tune trials.

Every point of the grid is one training run, in ``<run_dir>/<name>=<value>,...`` with the
same files as ``mldenv train --run-dir`` writes there (:class:`~mldenv.learning.trainer.
Trainer`), trained in a Tune trial that reserves ``cpus_per_trial`` CPUs and reports the
steps and each learner's recent training success after every rollout. A sweep started
again with the same ``run_dir`` skips the finished runs (their arms saved) and resumes the
others from their checkpoints, so a killed driver loses at most a checkpoint interval per
run. Tune's own records go to ``<run_dir>/tune/``.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mldenv.cluster.runtime import ray_session
from mldenv.learning.config import TrainConfig
from mldenv.records import json_ready, write_text_atomic

__all__ = ["SUMMARY", "run_name", "sweep"]

#: The sweep's summary in ``run_dir``: one entry per run, its options and last report.
SUMMARY = "sweep.json"


def run_name(point: Mapping[str, Any]) -> str:
    """The directory name of a grid point: ``name=value`` pairs in the grid's order."""
    return ",".join(f"{k}={v}" for k, v in point.items())


def _finished(run: Path, learners: Sequence[str]) -> bool:
    return all((run / a / "model.zip").is_file() for a in learners)


def _trial(config: dict[str, Any]) -> None:
    """One grid point (``config["run"]``: its options and ``run_dir``), in a Tune trial:
    train (or resume, or skip a finished run) and report after each rollout."""
    from ray import tune

    from mldenv.learning.trainer import Trainer

    params = dict(config["run"])
    run = Path(params.pop("run_dir"))
    options = TrainConfig.from_dict(params)
    if _finished(run, options.learners):
        progress = json.loads((run / "progress.json").read_text())
        tune.report(_metrics(progress["steps"], progress["success"], done=True))
        return
    if (run / "checkpoint" / "state.pkl").is_file():
        trainer = Trainer.resume(run, options.timesteps)
    else:
        trainer = Trainer(options, run)
    try:
        trainer.train(lambda steps, success: tune.report(_metrics(steps, success, done=False)))
        trainer.save()
    finally:
        trainer.close()
    progress = json.loads((run / "progress.json").read_text())
    tune.report(_metrics(progress["steps"], progress["success"], done=True))


def _metrics(steps: int, success: Mapping[str, float], done: bool) -> dict[str, Any]:
    return {"timesteps": steps, "done": done, **{f"success_{a}": v for a, v in success.items()}}


def sweep(
    grid: Mapping[str, Sequence[Any]],
    base: Mapping[str, Any],
    run_dir: str | Path,
    address: str | None = None,
    cpus_per_trial: float = 1.0,
    num_cpus: int | None = None,
) -> list[dict[str, Any]]:
    """Trains every point of ``grid`` (option name -> values) over the options ``base``,
    as Tune trials on the Ray cluster at ``address`` (``None``: an embedded local Ray of
    ``num_cpus`` CPUs); returns, per run in the grid's order, its directory, options and
    last report, also written to ``<run_dir>/sweep.json``.

    Raises ``ValueError`` for an empty grid, an option of no values, an option set both in
    ``grid`` and ``base``, and (before any trial starts) any point :class:`TrainConfig`
    refuses.
    """
    if not grid:
        raise ValueError("grid must name at least one training option to sweep")
    for name, values in grid.items():
        if isinstance(values, str) or not len(values):
            raise ValueError(f"grid[{name!r}] must be a non-empty list of values")
    both = sorted(set(grid) & set(base))
    if both:
        raise ValueError(f"options {both} are both swept and fixed: give each once")
    if not cpus_per_trial > 0:
        raise ValueError(f"cpus_per_trial must be > 0, got {cpus_per_trial}")
    root = Path(run_dir).resolve()
    names = list(grid)
    points = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]
    runs = []
    for point in points:
        options = {**base, **point, "progress": False}
        TrainConfig.from_dict(options)
        runs.append({**options, "run_dir": str(root / run_name(point))})
    with ray_session(address, num_cpus):
        from ray import tune

        tuner = tune.Tuner(
            tune.with_resources(_trial, {"cpu": cpus_per_trial}),
            param_space={"run": tune.grid_search(runs)},
            run_config=tune.RunConfig(storage_path=str(root / "tune"), verbose=0),
        )
        results = tuner.fit()
        by_dir = {r.config["run"]["run_dir"]: r for r in (results[i] for i in range(len(results)))}
        summary = []
        for run in runs:
            result = by_dir[run["run_dir"]]
            if result.error is not None:
                raise RuntimeError(f"the sweep's run {run['run_dir']} failed") from result.error
            summary.append(
                {
                    "run_dir": run["run_dir"],
                    "options": {k: v for k, v in run.items() if k != "run_dir"},
                    "report": {k: result.metrics[k] for k in result.metrics if _reported(k)},
                }
            )
    root.mkdir(parents=True, exist_ok=True)
    write_text_atomic(root / SUMMARY, json.dumps(json_ready(summary), indent=2) + "\n")
    return summary


def _reported(key: str) -> bool:
    return key in ("timesteps", "done") or key.startswith("success_")
