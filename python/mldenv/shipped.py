"""The trained models that ship inside the package: the arms of one seed of
``mldenv reproduce``, so ``mldenv evaluate`` and ``mldenv demo`` work right after install,
and the PointNet of the ``pointnet`` obstacle source. A ``TRAINED.md`` beside each gives
the command that reproduces it."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from mldenv.workspace import AGENTS

__all__ = ["shipped_arm", "shipped_segmenter"]


def shipped_arm(agent: str) -> Path:
    """The directory of the shipped trained ``agent`` (``model.zip``, ``vecnormalize.pkl``)."""
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
    path = Path(str(files("mldenv") / "assets" / "policies" / agent))
    if not (path / "model.zip").is_file():
        raise FileNotFoundError(f"this install ships no trained {agent} ({path})")
    return path


def shipped_segmenter() -> Path:
    """The shipped PointNet of the ``pointnet`` obstacle source (``TRAINED.md`` beside it
    gives the command that reproduces it)."""
    path = Path(str(files("mldenv") / "assets" / "perception" / "pointnet.pt"))
    if not path.is_file():
        raise FileNotFoundError(f"this install ships no PointNet ({path})")
    return path
