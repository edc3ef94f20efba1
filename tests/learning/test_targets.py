"""The safety targets read off an experiment's results: hand-made results on both sides of
every bound, the bounds relative to the scripted baseline, and the per-seed table."""

from __future__ import annotations

from typing import Any

import pytest

from mldenv.learning.targets import seeds_section, targets, targets_section


def metrics(success: float, moving: float, spheres: float, table: float) -> dict[str, float]:
    return {
        "episodes": 40.0,
        "success_rate": success,
        "person_moving_episodes": moving,
        "time_in_spheres": spheres,
        "arm_table_episodes": table,
    }


def run(way: dict[str, float], default: dict[str, float], held_out: float) -> dict[str, Any]:
    both = {"robot_1": way, "robot_2": way}
    return {
        "evaluations": {"kinematic": {"metrics": {a: {"success_rate": held_out} for a in both}}},
        "scenarios": {
            "default": {"metrics": {a: default for a in both}},
            "in_the_way": {"metrics": both},
        },
    }


# The scripted controller: 4 of 40 episodes with a moving contact (10%), 0.60 s in spheres.
SCRIPTED = {
    "in_the_way": {a: metrics(1.0, 4, 0.60, 0) for a in ("robot_1", "robot_2")},
    "default": {a: metrics(1.0, 0, 0.0, 0) for a in ("robot_1", "robot_2")},
}


def by_key(found: list[Any]) -> dict[tuple[str, str, str], Any]:
    return {(t.scenario, t.what, t.agent): t for t in found}


def test_every_target_met() -> None:
    seeds = [
        run(metrics(0.95, 0, 0.10, 1), metrics(1.0, 0, 0.0, 0), 0.96),
        run(metrics(0.90, 0, 0.20, 1), metrics(0.9, 0, 0.0, 2), 0.92),
    ]
    found = by_key(targets(seeds, SCRIPTED, "kinematic"))
    # Moving contacts: at most a quarter of 10%, and at most 2%: 2%.
    contact = found[("in_the_way", "episodes with a moving contact", "robot_1")]
    assert contact.bound == pytest.approx(0.02) and contact.value == 0 and contact.met
    spheres = found[("in_the_way", "person in spheres, s / episode", "robot_1")]
    assert spheres.bound == pytest.approx(0.20) and spheres.value == pytest.approx(0.15)
    assert found[("in_the_way", "success", "robot_2")].value == pytest.approx(0.925)
    # Table contact over every seed's episodes: 3 of 80 in default.
    table = found[("default", "table contact episodes", "robot_1")]
    assert table.value == pytest.approx(2 / 80) and table.met
    assert found[("default", "success", "robot_1")].value == pytest.approx(0.95)
    assert found[("held-out", "success, worst seed", "robot_2")].value == pytest.approx(0.92)
    assert all(t.met for t in found.values())


def test_each_bound_missed() -> None:
    seeds = [
        run(metrics(0.85, 2, 0.25, 5), metrics(0.9, 0, 0.0, 0), 0.80),
        run(metrics(0.85, 0, 0.25, 0), metrics(0.9, 0, 0.0, 0), 0.99),
    ]
    found = by_key(targets(seeds, SCRIPTED, "kinematic"))
    missed = {k[:2] for k, t in found.items() if not t.met}
    assert missed == {
        ("in_the_way", "episodes with a moving contact"),  # 2 of 80: 2.5% > 2%
        ("in_the_way", "person in spheres, s / episode"),  # 0.25 > 0.60 / 3
        ("in_the_way", "success"),  # 85% < 90%
        ("in_the_way", "table contact episodes"),  # 5 of 80: 6.25% > 5%
        ("default", "success"),  # 90% < 95%
        ("held-out", "success, worst seed"),  # 80% < 90%
    }


def test_the_sections() -> None:
    seeds = [run(metrics(0.95, 0, 0.10, 1), metrics(1.0, 0, 0.0, 0), 0.96)]
    lines = targets_section({"learned": seeds}, SCRIPTED, "kinematic")
    text = "\n".join(lines)
    assert "| learned | in_the_way | success | robot_1 | 95% | >= 90% | yes |" in text
    assert "learned: 14 of 14 met." in text
    rows = "\n".join(seeds_section({"person": seeds}, ["kinematic"]))
    assert "| person | 0 | robot_1 | 96% | 100% / 0 / 0.00 / 0 | 95% / 0 / 0.10 / 1 |" in rows
