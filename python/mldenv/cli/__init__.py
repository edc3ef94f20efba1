"""``mldenv``: train, evaluate, plot, reproduce the paper's experiment, record a demo, make
datasets and train the segmenter, run sorting shifts.

Every command takes ``--config FILE.toml`` (training options as
:class:`~mldenv.learning.config.TrainConfig` names them, at the top level or under
``[train]``); flags given on the command line win over the file. ``mldenv <command>
--help`` lists them. Commands import what they run when they run, so ``--help`` is quick.

Layer 9, the top: may import every layer below it.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from importlib.metadata import version

from mldenv.cli.arms import add_arm_parsers
from mldenv.cli.perception import add_perception_parsers
from mldenv.cli.shift import add_shift_parser

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mldenv", description=(__doc__ or "").splitlines()[0])
    # The installed distribution's version, read without importing the package's layers.
    parser.add_argument("--version", action="version", version=f"mldenv {version('mldenv')}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_arm_parsers(sub)
    add_perception_parsers(sub)
    add_shift_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    result: int = args.func(args)
    return result
