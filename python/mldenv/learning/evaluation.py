"""Evaluating a pair of arms: N seeded episodes of the two-arm cell, both arms moving.

Episodes run in :func:`mldenv.envs.parallel.parallel_env` (both arms start together, the person on a
fresh walk at a speed drawn from ``speed_range``, default up to 1.5 m/s), reset with the
seeds ``seed, seed + 1, ...``; the default ``seed`` (10,000) lies far from the small seeds
training runs use, whose episodes all come from one generator seeded once.

Per arm: success rate, return, time to goal (successful episodes), the true minimum
distance to a person's body and to the mate, contact points by type and the episodes that
had any, the person contacts with the arm moving and at rest, the fastest the arm met a
person (its speed at the contact point), and the time a person's body
spent inside the 0.40 m safety spheres, all from the simulation's truth whatever the
observation source; what the arm perceived (``perceived_*``: the least distance to the
person's points, the time with any obstacle point inside the spheres); and, shielded, the
shield's interventions and protective stops per episode and the time they took away.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.learning.arms import ArmPolicy, arms_world
from mldenv.learning.episodes import EpisodeStats
from mldenv.records import json_ready, write_text_atomic
from mldenv.sim.cell import AGENTS
from mldenv.world.controllers import Controller, fixed_controller
from mldenv.world.observation import Obs
from mldenv.world.physics import NO_CONTACTS

__all__ = ["EVAL_SEED", "Evaluation", "evaluate", "load_controllers"]

EVAL_SEED = 10_000
COLLISIONS = tuple(NO_CONTACTS)


@dataclass
class Evaluation:
    """Per-arm summaries (``metrics[agent][name]``) and the per-episode records."""

    metrics: dict[str, dict[str, float]]
    episodes: list[dict[str, Any]]
    period: float = 0.3
    """Seconds per step (the control period)."""

    def to_json(self, path: str | Path | None = None) -> str:
        metrics = {a: json_ready(m) for a, m in self.metrics.items()}
        data = {"metrics": metrics, "episodes": self.episodes, "period": self.period}
        text = json.dumps(data, indent=2)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    @classmethod
    def from_json(cls, path: str | Path) -> Evaluation:
        """An evaluation :meth:`to_json` wrote (missing figures, written as null, are
        NaN)."""
        data = json.loads(Path(path).read_text())
        metrics = {
            a: {k: float("nan") if v is None else v for k, v in m.items()}
            for a, m in data["metrics"].items()
        }
        return cls(metrics, data["episodes"], data.get("period", 0.3))

    def table(self) -> str:
        """The summaries as a Markdown table, one column per arm."""
        rows = [
            ("episodes", "episodes", "{:.0f}"),
            ("success rate", "success_rate", "{:.1%}"),
            ("return (mean)", "return_mean", "{:.2f}"),
            ("return (std)", "return_std", "{:.2f}"),
            ("time to goal, s (successes)", "time_to_goal", "{:.2f}"),
            ("min person distance (true), m", "min_person_distance", "{:.3f}"),
            ("min mate distance, m", "min_mate_distance", "{:.3f}"),
            *[(f"{c} contacts (points)", f"{c}_points", "{:.0f}") for c in COLLISIONS],
            *[(f"{c} episodes", f"{c}_episodes", "{:.0f}") for c in COLLISIONS],
            ("person contacts, arm moving", "person_contacts_moving", "{:.0f}"),
            ("episodes with a person contact, arm moving", "person_moving_episodes", "{:.0f}"),
            ("person contacts, arm at rest", "person_contacts_resting", "{:.0f}"),
            ("fastest person contact, m/s", "fastest_person_contact", "{:.2f}"),
            ("person in 0.40 m spheres (true), s / episode", "time_in_spheres", "{:.2f}"),
            ("min person distance (perceived), m", "perceived_min_person_distance", "{:.3f}"),
            ("obstacle in spheres (perceived), s / episode", "perceived_time_in_spheres", "{:.2f}"),
            ("shield interventions / episode", "shield_interventions", "{:.2f}"),
            ("shield protective stops / episode", "shield_stops", "{:.2f}"),
            ("time the shield took, s / episode", "shield_time_lost", "{:.2f}"),
        ]
        agents = list(self.metrics)
        lines = ["| metric | " + " | ".join(agents) + " |", "|---|" + "---|" * len(agents)]
        for label, key, fmt in rows:
            cells = []
            for a in agents:
                # Evaluations written before a figure existed lack it.
                v = self.metrics[a].get(key)
                cells.append("n/a" if v is None or not np.isfinite(v) else fmt.format(v))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def load_controllers(
    robot_1: str, robot_2: str, env: SharedWorkspaceParallelEnv, seed: int = 0
) -> dict[str, ArmPolicy | Controller]:
    """Each arm's controller: a trained arm's directory or ``idle`` / ``scripted`` /
    ``random``."""
    out = {}
    for agent, spec in zip(AGENTS, (robot_1, robot_2), strict=True):
        out[agent] = (
            ArmPolicy.load(spec)
            if Path(spec, "model.zip").is_file()
            else fixed_controller(spec, env.world, seed)
        )
    return out


def policies_flat(*specs: str) -> bool:
    """Whether the trained arms among ``specs`` read the flat 90-vector (they must agree)."""
    kinds = {ArmPolicy.load(s).flat for s in specs if Path(s, "model.zip").is_file()}
    if len(kinds) > 1:
        raise ValueError("the two trained arms read different observations (flat and Dict)")
    return kinds.pop() if kinds else False


def act(control: ArmPolicy | Controller, agent: str, obs: Obs) -> npt.NDArray[np.float64]:
    """The action of a controller from :func:`load_controllers` for ``agent``."""
    if isinstance(control, ArmPolicy):
        return np.asarray(control(obs), np.float64)
    return np.asarray(control(agent, obs), np.float64)


def start_episode(controllers: dict[str, ArmPolicy | Controller]) -> None:
    """Tells the trained arms a new episode begins (recurrent ones forget)."""
    for c in controllers.values():
        if isinstance(c, ArmPolicy):
            c.reset()


def evaluate(
    robot_1: str,
    robot_2: str,
    episodes: int = 50,
    seed: int = EVAL_SEED,
    progress: bool = False,
    **world: Any,
) -> Evaluation:
    """Runs ``episodes`` seeded episodes of both arms (trained directories or fixed
    controllers) and summarises them; ``world`` are the cell's options (``human``,
    ``speed_range``, ``action_scale``, ...). A trained arm runs in the world it was trained
    in (:func:`~mldenv.learning.arms.arms_world`: its action scale, physics rate, joint
    limits, obstacle source), as ``mldenv evaluate`` runs it; ``world`` overrides any of
    them by name."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    world = {**arms_world(robot_1, robot_2, given=world), **world}
    world.setdefault("flat_observation", policies_flat(robot_1, robot_2))
    env = SharedWorkspaceParallelEnv(**world)
    try:
        controllers = load_controllers(robot_1, robot_2, env, seed)
        period = env.world.config.control_period
        radius = env.world.config.safety_radius
        records = []
        iterator = range(episodes)
        if progress:
            from tqdm import tqdm

            iterator = tqdm(iterator, desc="evaluate", unit="episode")
        for i in iterator:
            obs, _ = env.reset(seed=seed + i)
            start_episode(controllers)
            stats = {a: EpisodeStats() for a in AGENTS}
            curves: dict[str, list[float]] = {a: [] for a in AGENTS}
            while env.agents:
                actions = {a: act(controllers[a], a, obs[a]) for a in env.agents}
                obs, rewards, terms, _, infos = env.step(actions)
                for a, info in infos.items():
                    stats[a].add(rewards[a], info, terms[a], radius, period)
                    curves[a].append(float(info["true_person_distance"]))
            for a, st in stats.items():
                rec = {
                    "return": st.ret,
                    "steps": st.length,
                    "success": st.success,
                    "min_person_distance": st.person,
                    "min_mate_distance": st.mate,
                    "time_in_spheres": st.in_spheres,
                    **{f"{c}_points": st.collisions[c] for c in COLLISIONS},
                    "person_contacts_moving": st.moving,
                    "person_contacts_resting": st.resting,
                    "fastest_person_contact": st.fastest_contact,
                    "perceived_min_person_distance": st.perceived_person,
                    "perceived_time_in_spheres": st.perceived_in_spheres,
                    "shield_interventions": st.interventions,
                    "shield_stops": st.stops,
                    "shield_time_lost": st.time_lost,
                    "watchdog_stops": st.watchdog,
                    "frames_missed": st.missed,
                    "person_distance_curve": curves[a],
                }
                records.append({"episode": i, "seed": seed + i, "agent": a, **json_ready(rec)})
        return Evaluation({a: _summary(records, a, period) for a in AGENTS}, records, period)
    finally:
        env.close()


def _summary(records: list[dict[str, Any]], agent: str, period: float) -> dict[str, float]:
    rs = [r for r in records if r["agent"] == agent]
    success = np.array([r["success"] for r in rs], dtype=bool)
    returns = np.array([r["return"] for r in rs])
    steps = np.array([r["steps"] for r in rs])
    person = [r["min_person_distance"] for r in rs if r["min_person_distance"] is not None]
    seen = [
        r["perceived_min_person_distance"]
        for r in rs
        if r["perceived_min_person_distance"] is not None
    ]
    out: dict[str, float] = {
        "episodes": float(len(rs)),
        "success_rate": float(success.mean()),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "time_to_goal": float(steps[success].mean() * period) if success.any() else float("nan"),
        "min_person_distance": float(min(person)) if person else float("nan"),
        "min_mate_distance": float(min(r["min_mate_distance"] for r in rs)),
        "time_in_spheres": float(np.mean([r["time_in_spheres"] for r in rs])),
        "person_contacts_moving": float(sum(r["person_contacts_moving"] for r in rs)),
        "person_moving_episodes": float(sum(r["person_contacts_moving"] > 0 for r in rs)),
        "person_contacts_resting": float(sum(r["person_contacts_resting"] for r in rs)),
        "fastest_person_contact": float(max(r["fastest_person_contact"] for r in rs)),
        "perceived_min_person_distance": float(min(seen)) if seen else float("nan"),
        "perceived_time_in_spheres": float(np.mean([r["perceived_time_in_spheres"] for r in rs])),
    }
    for k in (
        "shield_interventions",
        "shield_stops",
        "shield_time_lost",
        "watchdog_stops",
        "frames_missed",
    ):
        out[k] = float(np.mean([r.get(k, 0.0) for r in rs]))
    for c in COLLISIONS:
        points = np.array([r[f"{c}_points"] for r in rs])
        out[f"{c}_points"] = float(points.sum())
        out[f"{c}_episodes"] = float((points > 0).sum())
    return out
