"""What a step is worth: the paper's Eq. 1 (``reward="paper"``) or the default, ``"wait"``,
a reward under which holding back while a person is near pays, step by step.

Under Eq. 1 dashing in wins: the goal case (+2, and the episode ends) fires even with a
person inside a sphere, and a step with someone inside costs ``l1 - 2 D_min`` (about 4.5)
whatever the arm does, so finishing fast is the cheapest way out and a still arm is priced
like a moving one. ``"wait"`` keeps Eq. 1's distance term (``-d_goal / 2`` a step) and
changes what the person costs (the mate's nearness costs nothing here, only touching it;
Eq. 1 prices the mate inside a sphere as a person):

- the goal bonus (+2) only while no person is perceived inside a sphere (the episode
  still ends on reaching the goal: success is the task's, not the reward's);
- a proximity term ``proximity * c`` with the closeness ``c = max_i max(0, 1 - p_i / r)``
  of the perceived person to the nearest of the four joints (0 outside every sphere, 1 at
  contact), so the cost rises as the arm nears the person, and ``inside`` a step while a
  person is inside a sphere at all (Eq. 1's ``l1 - 2 D_min``, about 4.5, is both at once);
- a speed term ``speed * c * v``, ``v`` the arm's own fastest distance frame (m/s): moving
  near a person costs, standing still does not, so a step of waiting costs less than a
  step of dashing past (over an episode, finishing still ends the costs: the weights
  decide which pays, see :class:`WaitTerms`);
- per step, ``contact`` for touching a person with the arm moving or touching the mate,
  ``table`` for touching the table and ``fixture`` for touching a box or a stand (the
  learned arms cut over their box's rim, the script does not).

The distances are what the arm perceived (its observation source's, as Eq. 1's); the
arm's own speed and its contacts are what an arm knows of itself (joint encoders, contact
sensing).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from mldenv import geometry

__all__ = ["REWARDS", "WaitTerms", "step_rewards"]

FloatArray = npt.NDArray[np.float64]
REWARDS = ("wait", "paper")


@dataclass(frozen=True)
class WaitTerms:
    """The weights of the ``"wait"`` reward's terms (see the module docstring).

    Chosen so that a dash past a person costs more than the goal bonus it would bring: at
    1 m/s with the person half a radius from the joints (closeness 0.5) a step costs
    ``inside + proximity * 0.5 + speed * 0.5 = 3.5``, while a still arm there pays 1.5 and
    one outside every sphere nothing. Without ``inside`` (0) the arms spent 0.46 and
    0.51 s an episode with the person in their spheres in ``in_the_way`` (one seed; with
    it 0.19 and 0.03 s, and 0.16 and 0.11 in a second seed)."""

    proximity: float = 1.0
    inside: float = 1.0
    speed: float = 4.0
    contact: float = 10.0
    table: float = 0.5
    fixture: float = 0.5

    def __post_init__(self) -> None:
        for term in fields(self):
            name, value = term.name, getattr(self, term.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"wait_terms.{name} must be a number, got {value!r}")
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"wait_terms.{name} must be finite and >= 0, got {value}")


def step_rewards(
    reward: str,
    terms: WaitTerms,
    d_goal: npt.ArrayLike,
    joint_distances: npt.ArrayLike,
    person_distances: npt.ArrayLike,
    arm_speed: npt.ArrayLike,
    contacts: npt.ArrayLike,
    weights: Sequence[float],
    safety_radius: float,
    l1: float,
    l2: float,
) -> tuple[FloatArray, npt.NDArray[np.uint8]]:
    """Rewards and Eq. 1's cases of N arm steps.

    Args:
        reward: ``"paper"`` or ``"wait"``.
        terms: the ``"wait"`` reward's weights.
        d_goal: (N,) tool-to-goal distances, m.
        joint_distances: (N, 4) each joint's perceived distance to its nearest obstacle
            (Eq. 1's ``d_i``; ``inf`` for none).
        person_distances: (N, 4) the same over the person's points only.
        arm_speed: (N,) the arm's fastest distance frame over the step, m/s.
        contacts: (N, 4) per step the moving-arm person contacts, the mate contacts, the
            table contacts and the fixture contacts (counts; any counts once).
        weights, safety_radius, l1, l2: Eq. 1's parameters.

    Returns:
        ``(rewards (N,), cases (N,))``: the cases are Eq. 1's for both rewards.
    """
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    d = np.asarray(d_goal, dtype=float)
    n = len(d)
    person = _checked("person_distances", person_distances, (n, 4), allow_inf=True)
    speed = _checked("arm_speed", arm_speed, (n,), allow_inf=False)
    touched = _checked("contacts", contacts, (n, 4), allow_inf=False) > 0
    paper, cases = geometry.piecewise_reward_batch(
        d, joint_distances, weights, safety_radius, l1, l2
    )
    if reward == "paper":
        return paper, cases
    closeness = np.clip(1.0 - person.min(axis=1) / safety_radius, 0.0, 1.0)
    person_inside = (person < safety_radius).any(axis=1)
    goal = (d <= l2) & ~person_inside
    out = np.where(goal, 2.0, -d / 2.0)
    out -= closeness * (terms.proximity + terms.speed * speed)
    out -= terms.inside * person_inside
    out -= terms.contact * (touched[:, 0] | touched[:, 1])
    out -= terms.table * touched[:, 2] + terms.fixture * touched[:, 3]
    return out, cases


def _checked(
    name: str, value: npt.ArrayLike, shape: tuple[int, ...], allow_inf: bool
) -> FloatArray:
    """``value`` as a float array of ``shape``, without NaN (or inf unless allowed) and
    without negative entries, or ``ValueError`` naming ``name``."""
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if np.isnan(a).any() or (not allow_inf and np.isinf(a).any()):
        raise ValueError(f"{name} must be {'non-NaN' if allow_inf else 'finite'}, got {a}")
    if (a < 0).any():
        raise ValueError(f"{name} must be >= 0, got {a}")
    return a
