"""The Ray flags of ``train`` and ``reproduce``: ``--ray [ADDRESS]``, ``--cpus-per-run``,
and ``train --sweep NAME=V1,V2`` (:mod:`mldenv.cluster`, the optional extra)."""

from __future__ import annotations

import argparse
import math
import re
import tomllib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mldenv.cluster.runtime import RayExecutor

__all__ = ["add_ray_flags", "cpus_per_run", "ray_executor", "run_sweep"]


def add_ray_flags(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help=f"{what} on Ray: the cluster at ADDRESS (host:port or auto), or without one a "
        'local Ray the command starts and stops (pip install "mldenv[ray]")',
    )
    p.add_argument(
        "--cpus-per-run",
        dest="cpus_per_run",
        type=_cpus,
        help="CPUs each run reserves on Ray (default 1: a run trains in one process, torch "
        "on one thread)",
    )


def _cpus(value: str) -> float:
    try:
        cpus = float(value)
    except ValueError:
        cpus = math.nan
    if not 0 < cpus < math.inf:
        raise argparse.ArgumentTypeError(f"must be a positive number of CPUs, got {value!r}")
    return cpus


def cpus_per_run(args: argparse.Namespace, on_ray: bool) -> float:
    """``--cpus-per-run`` (1 if not given); refused where nothing runs on Ray."""
    if args.cpus_per_run is not None and not on_ray:
        raise SystemExit("--cpus-per-run is a reservation on Ray: pass --ray (or --sweep)")
    return 1.0 if args.cpus_per_run is None else float(args.cpus_per_run)


#: A value given as a bare word (a name such as ``kinematic``), read as a string.
BARE_WORD = re.compile(r"[A-Za-z_][\w.\-/]*")


def _sweep_axis(spec: str) -> tuple[str, list[Any]]:
    """``NAME=V1,V2,...`` as the option's name and values: read as the items of a TOML
    array (so ``true``, ``0.5``, ``[0.3, 1.5]``, ``"a b"``), or else as comma-separated
    bare words (``kinematic,physics``), each a string."""
    name, sep, values = spec.partition("=")
    if not sep or not name or not values:
        raise SystemExit(f"--sweep {spec!r}: expected NAME=VALUE[,VALUE...], e.g. seed=0,1,2")
    try:
        out: list[Any] = tomllib.loads(f"v = [{values}]")["v"]
    except tomllib.TOMLDecodeError:
        out = values.split(",")
        bad = [w for w in out if not BARE_WORD.fullmatch(w) or w in ("True", "False", "None")]
        if bad:
            raise SystemExit(
                f"--sweep {spec!r}: {bad} are neither TOML values (true, 0.5, [1, 2], "
                '"text") nor bare words'
            ) from None
    if not out:
        raise SystemExit(f"--sweep {spec!r}: give at least one value")
    return name.replace("-", "_"), out


def _ray_address(flag: str | None) -> str | None:
    """``--ray``'s cluster address; None (the flag without one): the embedded Ray."""
    return flag or None


def run_sweep(args: argparse.Namespace, options: dict[str, Any]) -> int:
    """``train --sweep``: the grid of ``args.sweep`` over the training ``options``."""
    from mldenv.cluster.sweep import sweep

    if args.resume:
        raise SystemExit("--sweep resumes by itself: start it again with the same --run-dir")
    grid: dict[str, list[Any]] = {}
    for spec in args.sweep:
        name, values = _sweep_axis(spec)
        if name in grid:
            raise SystemExit(f"--sweep names {name!r} twice: give its values once")
        grid[name] = values
    # The swept values win over the same options in --config (as flags do).
    base = {k: v for k, v in options.items() if k not in grid}
    summary = sweep(
        grid,
        base,
        args.run_dir,
        address=_ray_address(args.ray),
        cpus_per_trial=cpus_per_run(args, on_ray=True),
    )
    for run in summary:
        report = run["report"]
        success = ", ".join(
            f"{k.removeprefix('success_')} {v:.0%}"
            for k, v in report.items()
            if k.startswith("success_") and v is not None
        )
        print(f"{run['run_dir']}: {report.get('timesteps', 0)} steps; recent success {success}")
    return 0


def ray_executor(args: argparse.Namespace) -> RayExecutor:
    """``reproduce --ray``'s executor: a :class:`~mldenv.cluster.runtime.RayExecutor` on
    the cluster ``--ray`` names, or an embedded Ray with room for ``--workers`` runs."""
    from mldenv.cluster.runtime import RayExecutor

    per_run = cpus_per_run(args, on_ray=True)
    address = _ray_address(args.ray)
    cpus = None if address else math.ceil(args.workers * per_run)
    return RayExecutor(address, per_run, num_cpus=cpus)
