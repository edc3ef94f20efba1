"""The trained arms that ship inside the package (one seed of ``mldenv reproduce``), so
``mldenv evaluate`` and ``mldenv demo`` work right after install. ``TRAINED.md`` beside
them gives the command that reproduces them."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from mldenv.workspace import AGENTS

__all__ = ["shipped_arm"]


def shipped_arm(agent: str) -> Path:
    """The directory of the shipped trained ``agent`` (``model.zip``, ``vecnormalize.pkl``)."""
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
    path = Path(str(files("mldenv") / "assets" / "policies" / agent))
    if not (path / "model.zip").is_file():
        raise FileNotFoundError(f"this install ships no trained {agent} ({path})")
    return path
