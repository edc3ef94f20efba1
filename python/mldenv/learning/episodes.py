"""Episode summaries: one arm's episode accumulated step by step from the env's rewards
and infos (:class:`EpisodeStats`, the training log's row and the evaluation's record), and
the training log ``episodes.csv`` (one row per finished episode per arm)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from mldenv.sim.cell import AGENTS
from mldenv.world.physics import NO_CONTACTS

__all__ = ["EPISODE_FIELDS", "EpisodeStats", "read_episodes", "truncate_log"]

EPISODE_FIELDS = [
    "agent",
    "episode",
    "timesteps",
    "return",
    "length",
    "success",
    "min_person_distance",
    "min_mate_distance",
    *NO_CONTACTS,
    "time_in_spheres",
]


class EpisodeStats:
    """One arm's episode summary (the training log's row, the evaluation's record),
    accumulated step by step from the env's rewards and infos."""

    def __init__(self) -> None:
        self.ret, self.length, self.in_spheres = 0.0, 0, 0.0
        self.person, self.mate = np.inf, np.inf
        self.success = False
        self.collisions = dict(NO_CONTACTS)

    def add(
        self, reward: float, info: dict[str, Any], terminated: bool, radius: float, period: float
    ) -> None:
        """One step; ``radius`` is the safety spheres', ``period`` the step's seconds."""
        self.ret += reward
        self.length += 1
        self.success = self.success or terminated
        person = float(np.min(info["person_distances"]))
        mate = float(np.min(info["mate_distances"]))
        self.person, self.mate = min(self.person, person), min(self.mate, mate)
        if min(person, mate) < radius:
            self.in_spheres += period
        for k, v in info["collisions"].items():
            self.collisions[k] += v

    def row(self, agent: str, episode: int, timesteps: int) -> dict[str, Any]:
        return {
            "agent": agent,
            "episode": episode,
            "timesteps": timesteps,
            "return": round(self.ret, 6),
            "length": self.length,
            "success": int(self.success),
            "min_person_distance": round(self.person, 6) if np.isfinite(self.person) else "",
            "min_mate_distance": round(self.mate, 6),
            **self.collisions,
            "time_in_spheres": round(self.in_spheres, 6),
        }


def truncate_log(path: Path, episodes: dict[str, int]) -> None:
    """Keeps the first ``episodes[agent]`` rows of each arm: those the checkpoint saw."""
    if not path.is_file():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    kept = [r for r in rows if int(r["episode"]) <= episodes[r["agent"]]]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, EPISODE_FIELDS)
        writer.writeheader()
        writer.writerows(kept)


def read_episodes(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """``episodes.csv`` per arm, numbers parsed."""
    out: dict[str, list[dict[str, Any]]] = {a: [] for a in AGENTS}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {
                k: (float(v) if v not in ("", None) else np.nan)
                for k, v in r.items()
                if k != "agent"
            }
            out[r["agent"]].append(row)
    return out
