"""The paper's Eq. 1: hand-worked cases of every branch, its boundaries, and the batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mldenv.geometry import (
    DEFAULT_REWARD_WEIGHTS,
    RewardCase,
    piecewise_reward,
    piecewise_reward_batch,
    piecewise_reward_case,
)

INF = math.inf


def eq1(d_goal, d, weights=(0.25,) * 4, safety_radius=0.4, l1=5.0, l2=0.15):
    """Eq. 1 written out independently."""
    if d_goal <= l2:
        return 2.0, RewardCase.GOAL
    if any(di < safety_radius for di in d):
        d_min = sum(w * di for w, di in zip(weights, d, strict=True))
        return 2.0 * d_min - l1 - d_goal / 2.0, RewardCase.UNSAFE
    return -d_goal / 2.0, RewardCase.FREE


def test_defaults() -> None:
    assert DEFAULT_REWARD_WEIGHTS == (0.25, 0.25, 0.25, 0.25)
    assert [int(c) for c in RewardCase] == [0, 1, 2]


@pytest.mark.parametrize(
    ("d_goal", "d", "want_reward", "want_case"),
    [
        # Goal: within l2 = 0.15 of the goal.
        (0.1, [1.0, 1.0, 1.0, 1.0], 2.0, RewardCase.GOAL),
        (0.0, [INF] * 4, 2.0, RewardCase.GOAL),
        # The goal case wins even with obstacles inside every sphere.
        (0.1, [0.0, 0.0, 0.0, 0.0], 2.0, RewardCase.GOAL),
        (0.05, [0.1, 0.2, 0.3, 0.01], 2.0, RewardCase.GOAL),
        # Unsafe: D_min = 0.25 * (0.2 + 1 + 1 + 1) = 0.8; 2 * 0.8 - 5 - 1 / 2 = -3.9.
        (1.0, [0.2, 1.0, 1.0, 1.0], -3.9, RewardCase.UNSAFE),
        # D_min = 0.25 * (0.1 + 0.2 + 0.3 + 0.39) = 0.2475; 0.495 - 5 - 0.25 = -4.755.
        (0.5, [0.1, 0.2, 0.3, 0.39], -4.755, RewardCase.UNSAFE),
        # Only the last joint is inside: D_min = 0.25 * 3.3 = 0.825; 1.65 - 5 - 1 = -4.35.
        (2.0, [1.0, 1.0, 1.0, 0.3], -4.35, RewardCase.UNSAFE),
        (0.16, [0.0, 0.0, 0.0, 0.0], -5.08, RewardCase.UNSAFE),
        # Free: -d_goal / 2.
        (1.0, [1.0, 1.0, 1.0, 1.0], -0.5, RewardCase.FREE),
        (3.0, [0.5, 0.41, 2.0, 0.6], -1.5, RewardCase.FREE),
        # No obstacle at all.
        (2.0, [INF] * 4, -1.0, RewardCase.FREE),
    ],
)
def test_hand_worked_branches(d_goal, d, want_reward, want_case) -> None:
    reward, case = piecewise_reward_case(d_goal, d)
    assert isinstance(case, RewardCase)
    assert case is want_case
    assert isinstance(reward, float)
    assert reward == pytest.approx(want_reward, abs=1e-12)
    assert piecewise_reward(d_goal, d) == reward
    ref_reward, ref_case = eq1(d_goal, d)
    assert case is ref_case
    assert reward == pytest.approx(ref_reward, abs=1e-12)


@pytest.mark.parametrize(
    ("d_goal", "d", "want_case"),
    [
        # d_goal == l2 exactly is the goal.
        (0.15, [1.0] * 4, RewardCase.GOAL),
        (0.15, [0.0] * 4, RewardCase.GOAL),
        (0.150001, [1.0] * 4, RewardCase.FREE),
        # A joint exactly on its sphere (d_i == 0.4) is not inside it.
        (0.2, [0.4, 0.4, 0.4, 0.4], RewardCase.FREE),
        (0.2, [0.4, 0.4, 0.4, 0.399999], RewardCase.UNSAFE),
        (0.2, [math.nextafter(0.4, 0.0), 0.4, 0.4, 0.4], RewardCase.UNSAFE),
    ],
)
def test_boundaries(d_goal, d, want_case) -> None:
    assert piecewise_reward_case(d_goal, d)[1] is want_case


def test_on_the_sphere_reward_is_free_value() -> None:
    assert piecewise_reward(0.2, [0.4] * 4) == -0.1
    # D_min = 0.25 * (0.4 * 3 + 0.399999) = 0.39999975; 2 * D_min - 5 - 0.1.
    got = piecewise_reward(0.2, [0.4, 0.4, 0.4, 0.399999])
    assert got == pytest.approx(2 * 0.39999975 - 5.1, abs=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "d_goal", "d", "want_reward", "want_case"),
    [
        # Wider goal tolerance: 0.3 is now the goal.
        ({"l2": 0.5}, 0.3, [0.1] * 4, 2.0, RewardCase.GOAL),
        # l2 = 0: only d_goal == 0 is the goal.
        ({"l2": 0.0}, 0.0, [1.0] * 4, 2.0, RewardCase.GOAL),
        ({"l2": 0.0}, 0.01, [1.0] * 4, -0.005, RewardCase.FREE),
        # Larger sphere: 0.45 is inside a 0.5 sphere. D_min = 0.45 (weights sum to 1).
        ({"safety_radius": 0.5}, 1.0, [0.45] * 4, 0.9 - 5.0 - 0.5, RewardCase.UNSAFE),
        # Smaller sphere: 0.3 is outside a 0.2 sphere.
        ({"safety_radius": 0.2}, 1.0, [0.3] * 4, -0.5, RewardCase.FREE),
        # Other penalty: 2 * 0.8 - 10 - 0.5.
        ({"l1": 10.0}, 1.0, [0.2, 1.0, 1.0, 1.0], -8.9, RewardCase.UNSAFE),
        ({"l1": 0.0}, 1.0, [0.2, 1.0, 1.0, 1.0], 1.1, RewardCase.UNSAFE),
        # Weights: D_min = 1 * 0.2 + 0 + 0 + 2 * 1.0 = 2.2; 4.4 - 5 - 0.5.
        ({"weights": (1.0, 0.0, 0.0, 2.0)}, 1.0, [0.2, 1.0, 1.0, 1.0], -1.1, RewardCase.UNSAFE),
        # Weights that ignore the inside joint still take the unsafe branch: D_min = 0.5.
        ({"weights": (0.0, 0.5, 0.0, 0.0)}, 1.0, [0.1, 1.0, 3.0, 3.0], -4.5, RewardCase.UNSAFE),
        # All together.
        (
            {"weights": (0.1, 0.2, 0.3, 0.4), "safety_radius": 0.3, "l1": 2.0, "l2": 0.05},
            0.4,
            [0.25, 0.5, 0.5, 1.0],
            2 * (0.025 + 0.1 + 0.15 + 0.4) - 2.0 - 0.2,
            RewardCase.UNSAFE,
        ),
    ],
)
def test_non_default_parameters(kwargs, d_goal, d, want_reward, want_case) -> None:
    reward, case = piecewise_reward_case(d_goal, d, **kwargs)
    assert case is want_case
    assert reward == pytest.approx(want_reward, abs=1e-12)
    ref = eq1(d_goal, d, **kwargs)
    assert case is ref[1]
    assert reward == pytest.approx(ref[0], abs=1e-12)


def test_positional_parameters_and_array_input() -> None:
    reward, case = piecewise_reward_case(
        1.0, np.array([0.2, 1.0, 1.0, 1.0], dtype=np.float32), [0.25] * 4, 0.4, 5.0, 0.15
    )
    assert case is RewardCase.UNSAFE
    d = np.float32([0.2, 1.0, 1.0, 1.0]).astype(np.float64)
    assert reward == pytest.approx(2 * 0.25 * d.sum() - 5.5, abs=1e-12)


@pytest.fixture(scope="module")
def batch_input() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2024)
    b = 2000
    d_goal = rng.uniform(0.0, 1.0, size=b)
    d = rng.uniform(0.0, 1.5, size=(b, 4))
    d[rng.random(b) < 0.1] = np.inf  # environments without obstacles
    # Boundary values exactly.
    d_goal[:20] = 0.15
    d[20:40] = 0.4
    return d_goal, d


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"weights": (0.1, 0.2, 0.3, 0.4), "safety_radius": 0.6, "l1": 3.0, "l2": 0.3},
    ],
)
def test_batch_equals_single_calls(batch_input, kwargs) -> None:
    d_goal, d = batch_input
    rewards, cases = piecewise_reward_batch(d_goal, d, **kwargs)
    assert rewards.dtype == np.float64 and rewards.shape == d_goal.shape
    assert cases.dtype == np.uint8 and cases.shape == d_goal.shape
    seen = set()
    for i in range(len(d_goal)):
        r, c = piecewise_reward_case(float(d_goal[i]), d[i], **kwargs)
        assert rewards[i] == r
        assert cases[i] == int(c)
        seen.add(c)
        ref = eq1(float(d_goal[i]), d[i].tolist(), **kwargs)
        assert c is ref[1]
        assert r == pytest.approx(ref[0], abs=1e-12)
    assert seen == set(RewardCase)


def test_empty_batch() -> None:
    rewards, cases = piecewise_reward_batch(np.zeros(0), np.zeros((0, 4)))
    assert rewards.shape == (0,) and cases.shape == (0,)
    assert cases.dtype == np.uint8
