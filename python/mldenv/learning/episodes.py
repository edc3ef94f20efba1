"""Episode summaries: one arm's episode accumulated step by step from the env's rewards
and infos (:class:`EpisodeStats`, the training log's row and the evaluation's record), and
the training log ``episodes.csv`` (one row per finished episode per arm).

The safety figures are the simulation's truth (``info["true_*"]``, the contacts): the
least gap from the arm's solids to a person's body, the time a person's body spent inside
the safety spheres, the person contacts with the arm moving and at rest, and the fastest
the arm met a person (its speed at the contact). What the arm
perceived through its observation source is kept beside them, prefixed ``perceived_``.
With a shield (``shield="ssm"``): the steps it slowed or stopped a moving command, its
protective stops, and the time it took away (each slowed step's ``(1 - scale)`` of the
period).
"""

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
    "person_contacts_moving",
    "person_contacts_resting",
    "fastest_person_contact",
    "time_in_spheres",
    "perceived_min_person_distance",
    "perceived_time_in_spheres",
    "shield_interventions",
    "shield_stops",
    "shield_time_lost",
]


class EpisodeStats:
    """One arm's episode summary (the training log's row, the evaluation's record),
    accumulated step by step from the env's rewards and infos."""

    def __init__(self) -> None:
        self.ret, self.length = 0.0, 0
        self.in_spheres, self.perceived_in_spheres = 0.0, 0.0
        self.person, self.perceived_person, self.mate = np.inf, np.inf, np.inf
        self.success = False
        self.collisions = dict(NO_CONTACTS)
        self.moving, self.resting = 0, 0
        self.fastest_contact = 0.0
        self.interventions, self.stops, self.time_lost = 0, 0, 0.0
        #: Steps the watchdog stopped the arms in, and steps without a new camera frame.
        self.watchdog, self.missed = 0, 0

    def add(
        self, reward: float, info: dict[str, Any], terminated: bool, radius: float, period: float
    ) -> None:
        """One step; ``radius`` is the safety spheres', ``period`` the step's seconds."""
        self.ret += reward
        self.length += 1
        self.success = self.success or terminated
        self.person = min(self.person, float(info["true_person_distance"]))
        if info["true_in_spheres"]:
            self.in_spheres += period
        seen = float(np.min(info["person_distances"]))
        mate = float(np.min(info["mate_distances"]))
        self.perceived_person, self.mate = min(self.perceived_person, seen), min(self.mate, mate)
        if min(seen, mate) < radius:
            self.perceived_in_spheres += period
        for k, v in info["collisions"].items():
            self.collisions[k] += v
        self.moving += int(info["person_contacts_moving"])
        self.resting += int(info["person_contacts_resting"])
        if info["collisions"]["arm_person"]:
            self.fastest_contact = max(self.fastest_contact, float(info["person_contact_speed"]))
        if info["shield_intervened"]:
            self.interventions += 1
            self.time_lost += (1.0 - float(info["shield_scale"])) * period
        self.stops += int(info["shield_stop"])
        self.watchdog += int(info["watchdog_stop"])
        self.missed += int(info["camera_frame"] in ("lost", "frozen", "failed"))

    def row(self, agent: str, episode: int, timesteps: int) -> dict[str, Any]:
        return {
            "agent": agent,
            "episode": episode,
            "timesteps": timesteps,
            "return": round(self.ret, 6),
            "length": self.length,
            "success": int(self.success),
            "min_person_distance": _finite(self.person),
            "min_mate_distance": round(self.mate, 6),
            **self.collisions,
            "person_contacts_moving": self.moving,
            "person_contacts_resting": self.resting,
            "fastest_person_contact": round(self.fastest_contact, 6),
            "time_in_spheres": round(self.in_spheres, 6),
            "perceived_min_person_distance": _finite(self.perceived_person),
            "perceived_time_in_spheres": round(self.perceived_in_spheres, 6),
            "shield_interventions": self.interventions,
            "shield_stops": self.stops,
            "shield_time_lost": round(self.time_lost, 6),
        }


def _finite(x: float) -> float | str:
    """``x`` rounded for the log, or empty where no one was in the scene."""
    return round(x, 6) if np.isfinite(x) else ""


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
