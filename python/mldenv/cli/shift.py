"""``mldenv shift``: N seeded shifts of a sorting cell, written to a folder (``shift.json``,
the table, the plot of items sorted over time, a demo, a Rerun recording)."""

from __future__ import annotations

import argparse
from typing import Any

from mldenv.cli.common import config_file

__all__ = ["add_shift_parser"]

#: The cell's controllers (:data:`mldenv.learning.shift.CONTROLLERS`; named here so that
#: the parser does not import the simulation).
CONTROLLER_NAMES = ("blind", "turns")


def _fail(value: str) -> tuple[str, float]:
    """``--fail ARM@SECONDS``."""
    agent, sep, at = value.partition("@")
    try:
        if not sep:
            raise ValueError
        return agent, float(at)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--fail takes ARM@SECONDS (robot_1@60), got {value!r}"
        ) from None


def cmd_shift(args: argparse.Namespace) -> int:
    from mldenv.learning.shift import run_shifts, shift_table, write_shifts
    from mldenv.sim.cell import AGENTS
    from mldenv.world.shift import ShiftConfig

    options: dict[str, Any] = config_file(args.config, "shift")
    for name in ("items", "duration", "layout", "batch", "piles"):
        if getattr(args, name) is not None:
            options[name] = getattr(args, name)
    if args.scenario is not None:
        names = tuple(v.strip() for v in args.scenario.split(","))
        options["scenario"] = names[0] if len(names) == 1 else names
    world = dict(options.pop("world", {}))
    for name in ("dynamics", "shield", "obstacle_source"):
        if getattr(args, name) is not None:
            world[name] = getattr(args, name)
    active = tuple(a.strip() for a in args.active.split(",")) if args.active else AGENTS
    try:
        config = ShiftConfig.from_dict({**options, "world": world})
        records = run_shifts(
            args.controllers,
            config,
            args.shifts,
            args.seed,
            active=active,
            fail=args.fail,
            progress=True,
            demo=args.demo,
            record=args.record,
        )
    except ValueError as e:
        raise SystemExit(f"mldenv shift: {e}") from None
    except ModuleNotFoundError as e:
        # Rerun is an optional extra; any other missing module is a broken install.
        if e.name != "rerun":
            raise
        raise SystemExit(f"mldenv shift: {e}") from None
    summary = {
        "controllers": args.controllers,
        "shifts": args.shifts,
        "seed": args.seed,
        "active": list(active),
        "fail": list(args.fail) if args.fail else None,
        **config.to_dict(),
    }
    out = write_shifts(records, args.output, summary)
    print(shift_table(records))
    print(f"wrote {out / 'shift.json'}, {out / 'shift.md'}, {out / 'sorted.png'}")
    if args.demo:
        print(f"wrote {args.demo}")
    if args.record:
        print(f"wrote {args.record} (open it with: rerun {args.record})")
    return 0


def add_shift_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "shift",
        help="shifts of two arms sorting a heap of bolts and nuts beside a person: items per "
        "minute, wrong boxes, drops, contacts",
    )
    p.add_argument(
        "--controllers",
        choices=CONTROLLER_NAMES,
        default="turns",
        help="the scripted cell: blind (each arm on its own) or turns (taking "
        "turns in the shared part of the table; default)",
    )
    p.add_argument("--shifts", type=int, default=10)
    p.add_argument("--seed", type=int, default=20_000, help="the first shift's seed")
    p.add_argument("--duration", type=float, help="seconds of shift (120)")
    p.add_argument("--items", type=int, help="items in the heap at the start (12)")
    p.add_argument("--piles", type=int, help="piles the heap is dropped in (3)")
    p.add_argument("--batch", type=int, help="items the operator tips per visit (6)")
    p.add_argument(
        "--scenario",
        help="operator (default: comes to tip new batches), none "
        "(an empty cell), or scenario families (a comma-separated mix)",
    )
    p.add_argument(
        "--layout",
        choices=["paper", "shared"],
        help="where the boxes stand: paper (each arm's on its own side; "
        "default) or shared (both within reach of both arms)",
    )
    p.add_argument("--active", help="the arms at work, comma-separated (default: both)")
    p.add_argument(
        "--fail",
        type=_fail,
        metavar="ARM@SECONDS",
        help="that arm stops for good at that time (a protective stop that does not clear)",
    )
    p.add_argument(
        "--dynamics", choices=["physics", "kinematic"], help="how the cell steps (physics)"
    )
    p.add_argument(
        "--obstacle-source",
        dest="obstacle_source",
        choices=["privileged", "camera_labels", "pointnet"],
        help="where the people in the arms' state come from (privileged)",
    )
    p.add_argument(
        "--shield", choices=["ssm"], help="speed and separation monitoring of both arms' commands"
    )
    p.add_argument("--output", default="shifts", help="the folder written to")
    p.add_argument("--demo", help="draw the first shift into this .webp or .gif (640 x 480)")
    p.add_argument(
        "--record",
        metavar="FILE.rrd",
        help="stream the first shift into this Rerun recording, one row per control period "
        "(needs: pip install 'mldenv[viewer]')",
    )
    p.add_argument("--config", help="a TOML file: [shift] options, its [shift.world] the cell's")
    p.set_defaults(func=cmd_shift)
