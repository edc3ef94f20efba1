"""The step rewards: ``"paper"`` is Eq. 1 exactly, ``"wait"`` its distance term with the
person priced by proximity, by the arm's speed near them and by contacts, checked on
hand-worked steps and against a NumPy transcription of the formula."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv import geometry
from mldenv.world.config import WorkspaceConfig
from mldenv.world.rewards import WaitTerms, step_rewards

INF4 = [np.inf] * 4
W = (0.25, 0.25, 0.25, 0.25)
TERMS = WaitTerms()


def wait(d_goal, joints, person, speed, contacts, terms=TERMS):
    rewards, _ = step_rewards(
        "wait", terms, [d_goal], [joints], [person], [speed], [contacts], W, 0.4, 5.0, 0.15
    )
    return float(rewards[0])


def test_paper_is_eq_1_whatever_the_speed_and_contacts() -> None:
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 2, 200)
    joints = rng.uniform(0, 1, (200, 4))
    got, cases = step_rewards(
        "paper",
        WaitTerms(),
        d,
        joints,
        joints,
        rng.uniform(0, 2, 200),
        rng.integers(0, 3, (200, 4)),
        W,
        0.4,
        5.0,
        0.15,
    )
    want, want_cases = geometry.piecewise_reward_batch(d, joints, W, 0.4, 5.0, 0.15)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(cases, want_cases)


def test_hand_worked_steps() -> None:
    # Nobody near: Eq. 1's free case, -d/2.
    assert wait(0.8, INF4, INF4, 1.0, [0, 0, 0, 0]) == pytest.approx(-0.4)
    # At the goal with nobody inside a sphere: the bonus.
    assert wait(0.1, [0.5] * 4, [0.5] * 4, 0.3, [0, 0, 0, 0]) == pytest.approx(2.0)
    # At the goal with the person 0.2 m from the tool (closeness 0.5), the arm at
    # 0.5 m/s: no bonus; -0.05 - 1 (inside) - 1 * 0.5 - 4 * 0.5 * 0.5.
    person = [1.0, 0.9, 0.6, 0.2]
    assert wait(0.1, person, person, 0.5, [0, 0, 0, 0]) == pytest.approx(-0.05 - 1 - 0.5 - 1.0)
    # The same arm standing still pays the person's presence and nearness alone.
    assert wait(0.1, person, person, 0.0, [0, 0, 0, 0]) == pytest.approx(-1.55)
    # Just outside every sphere: nothing for the person.
    assert wait(0.6, [0.4] * 4, [0.4] * 4, 1.0, [0, 0, 0, 0]) == pytest.approx(-0.3)
    # The mate inside a sphere is Eq. 1's business, not this reward's person terms.
    assert wait(0.6, [0.1] * 4, INF4, 1.0, [0, 0, 0, 0]) == pytest.approx(-0.3)
    # A moving person contact, a mate contact, a table contact (counts count once).
    assert wait(0.6, INF4, INF4, 0.0, [3, 0, 0, 0]) == pytest.approx(-0.3 - 10)
    assert wait(0.6, INF4, INF4, 0.0, [0, 1, 0, 0]) == pytest.approx(-0.3 - 10)
    assert wait(0.6, INF4, INF4, 0.0, [0, 0, 2, 0]) == pytest.approx(-0.3 - 0.5)
    assert wait(0.6, INF4, INF4, 0.0, [0, 0, 0, 1]) == pytest.approx(-0.3 - 0.5)
    assert wait(0.6, INF4, INF4, 0.0, [1, 1, 1, 1]) == pytest.approx(-0.3 - 11.0)
    terms = WaitTerms(proximity=0.0, inside=0.0, speed=0.0, contact=0.0, table=0.0, fixture=0.0)
    assert wait(0.1, person, person, 2.0, [1, 1, 1, 1], terms) == pytest.approx(-0.05)


def test_against_a_numpy_transcription() -> None:
    rng = np.random.default_rng(7)
    n = 500
    d = rng.uniform(0, 1.5, n)
    person = rng.uniform(0, 1.0, (n, 4))
    person[rng.random(n) < 0.3] = np.inf
    mate = rng.uniform(0.2, 2.0, (n, 4))
    joints = np.minimum(person, mate)
    speed = rng.uniform(0, 2, n)
    contacts = rng.integers(0, 2, (n, 4))
    terms = WaitTerms(proximity=1.5, inside=0.5, speed=3.0, contact=7.0, table=0.25, fixture=0.75)
    got, _ = step_rewards("wait", terms, d, joints, person, speed, contacts, W, 0.4, 5.0, 0.15)
    for i in range(n):
        near = max(0.0, 1.0 - min(person[i]) / 0.4)
        inside = min(person[i]) < 0.4
        r = 2.0 if (d[i] <= 0.15 and not inside) else -d[i] / 2
        r -= 1.5 * near + 0.5 * inside + 3.0 * near * speed[i]
        r -= 7.0 * (contacts[i, 0] or contacts[i, 1]) + 0.25 * contacts[i, 2]
        r -= 0.75 * contacts[i, 3]
        assert got[i] == pytest.approx(r), i


def test_bad_reward_options_are_named() -> None:
    with pytest.raises(ValueError, match="reward must be one of"):
        WorkspaceConfig(reward="eq2")
    with pytest.raises(ValueError, match=r"wait_terms\.speed must be finite and >= 0, got -1"):
        WaitTerms(speed=-1)
    with pytest.raises(ValueError, match=r"wait_terms\.table must be finite"):
        WorkspaceConfig(wait_terms={"table": float("nan")})
    with pytest.raises(ValueError, match=r"wait_terms has no \['proxmity'\]"):
        WorkspaceConfig(wait_terms={"proxmity": 1.0})
    with pytest.raises(ValueError, match=r"wait_terms\.inside must be a number, got 'x'"):
        WaitTerms(inside="x")  # type: ignore[arg-type]
    one = ([0.5], [INF4], [INF4], [0.0], [[0, 0, 0, 0]])
    bad = [
        (2, [[0.1, 0.2, 0.3]], r"person_distances must have shape \(1, 4\), got \(1, 3\)"),
        (2, [[np.nan] * 4], "person_distances must be non-NaN"),
        (3, [0.0, 1.0], r"arm_speed must have shape \(1,\), got \(2,\)"),
        (3, [np.inf], "arm_speed must be finite"),
        (4, [[0, 0, 0]], r"contacts must have shape \(1, 4\)"),
        (4, [[0, -1, 0, 0]], "contacts must be >= 0"),
    ]
    for slot, value, match in bad:
        args = list(one)
        args[slot] = value
        with pytest.raises(ValueError, match=match):
            step_rewards("wait", WaitTerms(), *args, W, 0.4, 5.0, 0.15)
    with pytest.raises(ValueError, match="wait_terms must be a WaitTerms"):
        WorkspaceConfig(wait_terms=3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reward must be one of"):
        step_rewards(
            "eq2", WaitTerms(), [1.0], [INF4], [INF4], [0.0], [[0, 0, 0, 0]], W, 0.4, 5, 0.15
        )
    assert WorkspaceConfig(wait_terms={"speed": 2.0}).wait_terms == WaitTerms(speed=2.0)
    assert WorkspaceConfig().reward == "wait"
