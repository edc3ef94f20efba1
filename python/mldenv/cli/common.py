"""What every command shares: options read from a TOML file (flags given on the command
line win over it)."""

from __future__ import annotations

import argparse
import tomllib
from collections.abc import Sequence
from typing import Any

__all__ = ["config_file", "overrides"]


def config_file(path: str | None, section: str = "train") -> dict[str, Any]:
    """The table ``[section]`` of the TOML file at ``path`` (or its top level when it has
    no such table); nothing without a path."""
    if path is None:
        return {}
    with open(path, "rb") as f:
        data = tomllib.load(f)
    table = data.get(section, data)
    if not isinstance(table, dict):
        raise SystemExit(f"{path}: [{section}] must be a table")
    return dict(table)


def overrides(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The flags among ``names`` that were given."""
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
