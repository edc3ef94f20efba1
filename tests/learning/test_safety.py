"""The scenario tables: every scenario against the baselines on the same seeds, the nearer
arm's true distance per step, names checked."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv.learning.evaluation import Evaluation
from mldenv.learning.safety import evaluate_scenarios, nearer_arm_curves, scenario_list
from mldenv.world.scenarios import SCENARIOS


def test_scenario_list() -> None:
    assert scenario_list("all") == SCENARIOS
    assert scenario_list("crossing, lingering") == ("crossing", "lingering")
    for bad in ("", "crossing,stampede"):
        with pytest.raises(ValueError, match="scenario must be"):
            scenario_list(bad)


def test_baselines_only_on_the_same_seeds() -> None:
    report = evaluate_scenarios(
        None, None, ("in_the_way", "two_people"), episodes=2, dynamics="kinematic"
    )
    assert list(report.results) == ["in_the_way", "two_people"]
    for by in report.results.values():
        assert list(by) == ["scripted", "idle"]
        seeds = [[r["seed"] for r in ev.episodes] for ev in by.values()]
        assert seeds[0] == seeds[1]
        assert by["idle"].metrics["robot_1"]["success_rate"] == 0.0
        assert by["scripted"].metrics["robot_1"]["success_rate"] == 1.0
    assert report.table().count("| two_people |") == 4


def test_nearer_arm_curve_is_the_least_per_step() -> None:
    episodes = [
        {"episode": 0, "agent": "robot_1", "person_distance_curve": [1.0, 0.5, None]},
        {"episode": 0, "agent": "robot_2", "person_distance_curve": [0.8, 0.9]},
        {"episode": 1, "agent": "robot_1", "person_distance_curve": [None]},
        {"episode": 1, "agent": "robot_2", "person_distance_curve": [2.0, 1.0, 0.3, 0.2]},
    ]
    got = nearer_arm_curves(Evaluation({}, episodes))
    want = np.array([[0.8, 0.5, np.nan, np.nan], [2.0, 1.0, 0.3, 0.2]])
    np.testing.assert_array_equal(got, want)
