"""A sweep of ``mldenv train``: the grid of training options as Ray Tune trials.

Every point of the grid is one training run, in ``<run_dir>/<name>=<value>,...`` with the
same files as ``mldenv train --run-dir`` writes there (:class:`~mldenv.learning.trainer.
Trainer`), trained in a Tune trial that reserves ``cpus_per_trial`` CPUs and reports the
steps and each learner's recent training success after every rollout. A sweep started
again with the same ``run_dir`` skips the runs marked trained (their arms saved whole) and
resumes the others from their checkpoints, so a killed driver loses at most a checkpoint
interval per run. Tune's own records go to ``<run_dir>/tune/``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mldenv.cluster.runtime import check_cpus, check_reservation, ray_session
from mldenv.learning.config import TrainConfig, check_kept
from mldenv.learning.progress import TRAINED, read_progress
from mldenv.records import json_ready, write_text_atomic

__all__ = ["SUMMARY", "run_name", "sweep"]

#: The sweep's summary in ``run_dir``: one entry per run, its options and last report.
SUMMARY = "sweep.json"
#: Options that name a trained arm's directory: made absolute in the driver, since a Tune
#: trial runs in a working directory of its own.
PATH_OPTIONS = ("robot_1", "robot_2")


def run_name(point: Mapping[str, Any]) -> str:
    """The directory name of a grid point: ``name=value`` pairs in the grid's order."""
    return ",".join(f"{k}={v}" for k, v in point.items())


def _trial(config: dict[str, Any]) -> None:
    """One grid point (``config["run"]``: its options and ``run_dir``), in a Tune trial:
    train (or resume, or skip a run already trained) and report after each rollout."""
    from ray import tune

    from mldenv.learning.trainer import train_run

    params = dict(config["run"])
    run = Path(params.pop("run_dir"))
    progress = read_progress(run)
    if progress is None or progress["phase"] != TRAINED:
        train_run(
            TrainConfig.from_dict(params),
            run,
            lambda steps, success: tune.report(_metrics(steps, success, finished=False)),
        )
        progress = read_progress(run)
        assert progress is not None
    tune.report(_metrics(progress["steps"], progress["success"], finished=True))


def _metrics(steps: int, success: Mapping[str, float], finished: bool) -> dict[str, Any]:
    return {
        "timesteps": steps,
        "finished": finished,
        **{f"success_{a}": v for a, v in success.items()},
    }


def _check_types(grid: Mapping[str, Sequence[Any]]) -> None:
    """Each swept value of the type of its option's default (an int for a float, too): a
    string "false" for ``human`` would train with the person."""
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    for name, values in grid.items():
        default = defaults.get(name, dataclasses.MISSING)
        kind: tuple[type, ...]
        if isinstance(default, bool):
            kind = (bool,)
        elif isinstance(default, int | float):
            kind = (int,) if isinstance(default, int) else (int, float)
        elif isinstance(default, str):
            kind = (str,)
        else:
            continue
        # bool is an int to isinstance, but true is no seed.
        wrong = [v for v in values if not isinstance(v, kind) or _bool_for_number(v, kind)]
        if wrong:
            raise ValueError(
                f"grid[{name!r}] holds {wrong[:3]}: {name} takes "
                + " or ".join(k.__name__ for k in kind)
            )


def _bool_for_number(value: Any, kind: tuple[type, ...]) -> bool:
    return isinstance(value, bool) and bool not in kind


def _absolute(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` with the trained arms' directories made absolute."""
    out = dict(options)
    for name in PATH_OPTIONS:
        if name in out and Path(str(out[name]), "model.zip").is_file():
            out[name] = str(Path(str(out[name])).resolve())
    return out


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

    Raises ``ValueError`` (before any trial starts) for an empty grid, an option of no
    values, of repeated values, of a value of the wrong type or with a ``/`` in it, an
    option set both in ``grid`` and ``base``, any point :class:`TrainConfig` refuses, a
    run directory holding a run of other options, and a reservation of more CPUs than
    the embedded Ray has.
    """
    if not grid:
        raise ValueError("grid must name at least one training option to sweep")
    for name, values in grid.items():
        if isinstance(values, str) or not len(values):
            raise ValueError(f"grid[{name!r}] must be a non-empty list of values")
        names = [str(v) for v in values]
        if len(set(names)) < len(names):
            raise ValueError(f"grid[{name!r}] repeats a value: {list(values)}")
        if any("/" in v for v in names):
            raise ValueError(f"grid[{name!r}]: a value with '/' cannot name a run directory")
    _check_types(grid)
    both = sorted(set(grid) & set(base))
    if both:
        raise ValueError(f"options {both} are both swept and fixed: give each once")
    check_cpus(cpus_per_trial, "cpus_per_trial")
    root = Path(run_dir).resolve()
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    runs = []
    for point in points:
        options = _absolute({**base, **point, "progress": False})
        TrainConfig.from_dict(options)
        check_kept(root / run_name(point), options, "start the sweep in another run_dir")
        runs.append({**options, "run_dir": str(root / run_name(point))})
    with ray_session(address, num_cpus) as ray:
        check_reservation(ray, address, cpus_per_trial, "cpus_per_trial")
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
    return key in ("timesteps", "finished") or key.startswith("success_")
