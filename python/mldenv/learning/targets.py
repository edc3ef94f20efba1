"""What the experiment's report says of each seed, and whether the arms trained with the
person meet the safety targets, read off the runs' results and the scripted baseline's
episodes in the same run (the same seeded scenario episodes).

The targets (per arm, over every seed's scenario episodes; the bound's source in brackets):

- ``in_the_way`` and ``crossing``: the share of episodes with a person contact while the arm
  moves at most a quarter of the scripted controller's and at most 2%; the time with a
  person's body inside the arm's spheres at most a third of the scripted's; success at least
  90%;
- ``default``: success at least 95%;
- every scenario: table contact in at most 5% of the episodes;
- every seed: held-out success (the default walks) at least 90%, so no trapped seed.

Every figure is the simulation's truth, as the scenario tables'.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mldenv.sim.cell import AGENTS

__all__ = ["Target", "seeds_section", "targets", "targets_section"]

#: The scenarios whose person-in-the-way figures have targets.
WAY_SCENARIOS = ("in_the_way", "crossing")
PCT = "{:.1%}"


@dataclass
class Target:
    """One target of one arm: what was measured, the bound, and whether it holds."""

    scenario: str
    what: str
    agent: str
    value: float
    bound: float
    at_most: bool
    """Whether the bound is an upper one (a contact share, a time), else a lower one."""
    fmt: str

    @property
    def met(self) -> bool:
        return self.value <= self.bound if self.at_most else self.value >= self.bound


def _scenario(result: Mapping[str, Any], name: str, agent: str) -> dict[str, float]:
    metrics: dict[str, float] = result["scenarios"][name]["metrics"][agent]
    return metrics


def _share(metrics: Sequence[Mapping[str, float]], key: str) -> float:
    """Episodes counted by ``key`` over every evaluation's episodes."""
    return sum(m[key] for m in metrics) / max(sum(m["episodes"] for m in metrics), 1.0)


def targets(
    seeds: Sequence[Mapping[str, Any]],
    scripted: Mapping[str, Mapping[str, Mapping[str, float]]],
    dynamics: str,
) -> list[Target]:
    """The targets of the module docstring for one condition's ``seeds`` (each a run's
    ``evaluation.json``), against ``scripted`` (per scenario, per arm: the scripted
    baseline's metrics); held-out success is ``dynamics``'s evaluation. Scenarios not
    evaluated have no targets."""
    out: list[Target] = []
    names = [
        n for n in seeds[0].get("scenarios", {}) if all(n in s.get("scenarios", {}) for s in seeds)
    ]
    for agent in AGENTS:
        for name in names:
            ms = [_scenario(s, name, agent) for s in seeds]
            success = float(np.mean([m["success_rate"] for m in ms]))
            if name in WAY_SCENARIOS:
                base = scripted[name][agent]
                moving = _share(ms, "person_moving_episodes")
                bound = min(_share([base], "person_moving_episodes") / 4, 0.02)
                spheres = float(np.mean([m["time_in_spheres"] for m in ms]))
                out += [
                    Target(name, "episodes with a moving contact", agent, moving, bound, True, PCT),
                    Target(
                        name,
                        "person in spheres, s / episode",
                        agent,
                        spheres,
                        base["time_in_spheres"] / 3,
                        True,
                        "{:.2f}",
                    ),
                    Target(name, "success", agent, success, 0.90, False, "{:.0%}"),
                ]
            if name == "default":
                out.append(Target(name, "success", agent, success, 0.95, False, "{:.0%}"))
            table = _share(ms, "arm_table_episodes")
            out.append(Target(name, "table contact episodes", agent, table, 0.05, True, PCT))
        held_out = [s["evaluations"][dynamics]["metrics"][agent]["success_rate"] for s in seeds]
        out.append(
            Target("held-out", "success, worst seed", agent, min(held_out), 0.90, False, "{:.0%}")
        )
    return out


def targets_section(
    groups: Mapping[str, Sequence[Mapping[str, Any]]],
    scripted: Mapping[str, Mapping[str, Mapping[str, float]]],
    dynamics: str,
) -> list[str]:
    """The report's targets table: per group of seeds (its label: each run's
    ``evaluation.json``), :func:`targets` against ``scripted``, and how many are met."""
    lines = [
        "## The targets",
        "",
        "Per arm over every seed's scenario episodes (mldenv.learning.targets): bounds from "
        "the scripted controller's figures on the same episodes where the target is "
        f"relative; held-out success in the {dynamics} mode.",
        "",
        "| trained | scenario | target | arm | measured | bound | met |",
        "|---|---|---|---|---|---|---|",
    ]
    counts = []
    for label, seeds in groups.items():
        found = targets(seeds, scripted, dynamics)
        for t in found:
            sign = "<=" if t.at_most else ">="
            lines.append(
                f"| {label} | {t.scenario} | {t.what} | {t.agent} | {t.fmt.format(t.value)} | "
                f"{sign} {t.fmt.format(t.bound)} | {'yes' if t.met else '**no**'} |"
            )
        counts.append(f"{label}: {sum(t.met for t in found)} of {len(found)} met")
    return [*lines, "", "; ".join(counts) + ".", ""]


def seeds_section(
    conditions: Mapping[str, Sequence[Mapping[str, Any]]], dynamics: Sequence[str]
) -> list[str]:
    """The report's table of every seed (per condition label, each run's
    ``evaluation.json``) and arm: held-out success in each of ``dynamics``, then per
    scenario its runs were evaluated in: success / episodes with a moving person contact /
    person in spheres (s per episode) / table contact episodes."""
    scenarios: list[str] = []
    for seeds in conditions.values():
        for result in seeds:
            scenarios += [n for n in result.get("scenarios", {}) if n not in scenarios]
    head = ["condition", "seed", "arm", *(f"held-out, {d}" for d in dynamics)]
    head += [
        f"{n}: success / moving-contact episodes / spheres, s / table episodes" for n in scenarios
    ]
    lines = ["## Each seed", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, seeds in conditions.items():
        for k, result in enumerate(seeds):
            for agent in AGENTS:
                cells = [
                    f"{result['evaluations'][d]['metrics'][agent]['success_rate']:.0%}"
                    for d in dynamics
                ]
                for name in scenarios:
                    if name not in result.get("scenarios", {}):
                        cells.append("")
                        continue
                    m = _scenario(result, name, agent)
                    cells.append(
                        f"{m['success_rate']:.0%} / {m['person_moving_episodes']:.0f} / "
                        f"{m['time_in_spheres']:.2f} / {m['arm_table_episodes']:.0f}"
                    )
                lines.append(f"| {label} | {k} | {agent} | " + " | ".join(cells) + " |")
    return [*lines, ""]
