"""``python -m mldenv.bench SUITE``: runs one benchmark suite and prints its table, with
the host it ran on."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from mldenv.bench.camera import run_camera
from mldenv.bench.env import run_env
from mldenv.bench.geometry import format_table, run_geometry
from mldenv.bench.perception import run_perception
from mldenv.bench.profile import run_profile
from mldenv.bench.timing import machine
from mldenv.bench.train import run_train

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m mldenv.bench", description=__doc__.splitlines()[0] if __doc__ else None
    )
    sub = parser.add_subparsers(dest="suite", required=True)
    geo = sub.add_parser("geometry", help="DBSCAN, nearest points and transforms vs peers")
    geo.add_argument("--sizes", type=int, nargs="+", default=[20_000, 100_000])
    geo.add_argument("--eps", type=float, nargs="+", default=[0.05, 0.2])
    geo.add_argument("--repeat", type=int, default=5, help="runs per contender (median)")
    geo.add_argument("--budget", type=float, default=20.0, help="seconds per contender, at most")
    geo.add_argument("--output", type=Path, help="also write the table to this Markdown file")
    envs = sub.add_parser("env", help="env steps per second against panda-gym, both modes")
    envs.add_argument("--steps", type=int, default=400)
    envs.add_argument("--copies", type=int, default=8, help="copies in the vector env table")
    cam = sub.add_parser("camera", help="TinyRenderer against the Rust ray caster")
    cam.add_argument("--frames", type=int, default=20, help="frames per case (median)")
    cam.add_argument("--steps", type=int, default=200, help="env steps per source")
    perc = sub.add_parser("perception", help="env steps per obstacle source, per stage")
    perc.add_argument("--steps", type=int, default=200)
    perc.add_argument("--sources", nargs="+", default=["privileged", "camera_labels", "pointnet"])
    perc.add_argument("--points", type=int, default=4096, help="PointNet inference cloud")
    perc.add_argument("--camera-backend", default="rust", choices=["rust", "pybullet"])
    prof = sub.add_parser("profile", help="a kinematic env step's time: Rust, NumPy, Python")
    prof.add_argument("--steps", type=int, default=3000)
    train = sub.add_parser(
        "train", help="training speed: LSTM and MLP policies, physics and kinematic mode"
    )
    train.add_argument("--steps", type=int, default=2048, help="steps per arm per run")
    train.add_argument("--repeat", type=int, default=2, help="runs per policy (best kept)")
    args = parser.parse_args(argv)
    suites: dict[str, Callable[[], str]] = {
        "train": lambda: run_train(args.steps, args.repeat),
        "profile": lambda: run_profile(args.steps),
        "env": lambda: run_env(args.steps, args.copies),
        "camera": lambda: run_camera(args.frames, args.steps),
        "perception": lambda: run_perception(
            args.steps, args.sources, args.points, args.camera_backend
        ),
    }
    if args.suite in suites:
        print(suites[args.suite]())
        print(f"\nMachine: {machine()}")
        return 0

    rows = run_geometry(args.sizes, args.eps, args.repeat, args.budget)
    table = format_table(rows)
    given = sys.argv[1:] if argv is None else argv
    command = "python -m mldenv.bench " + " ".join(given)
    print(table)
    print(f"\nMachine: {machine()}")
    if args.output is not None:
        args.output.write_text(
            f"# Geometry benchmark\n\nCommand: `{command.strip()}`\n\nMachine: {machine()}\n\n"
            f"{table}\n"
        )
    return 0
