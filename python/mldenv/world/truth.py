"""The simulation's truth about an arm and the people after a step, whatever the arm
perceived: what the safety figures are taken from.

:class:`Truth` holds an arm's gaps to each person's body, whether a person's body is inside
its safety spheres, its speed over the step, whether it was driven, and (on a step with a
person contact) the speed of its point nearest to a person. :func:`contact_speed` works
that point out from the arm's link frames before and after the step: the point of the
arm's skeleton (the segments joining its link frames' origins, each rigid on the link it
leaves: a joint's origin is fixed on both of its links) nearest to a person's body, and how
far the same material point moved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv.sim.people import body_distances

__all__ = [
    "REACH",
    "REST_SPEED",
    "Truth",
    "contact_speed",
    "driven",
    "frame_speeds",
    "in_spheres",
    "moving",
]

FloatArray = npt.NDArray[np.float64]

#: Below this speed (m/s) an arm, or a point of it, is at rest.
REST_SPEED = 0.01
#: The farthest a point of the arm lies from any of its joint axes, m (the UR10's reach):
#: joint speeds under ``REST_SPEED / REACH`` move no point of it faster than REST_SPEED.
REACH = 1.3
#: Points per segment of the arm's skeleton that :func:`contact_speed` measures.
SKELETON_SAMPLES = 8


@dataclass(frozen=True)
class Truth:
    """An arm's true safety state after a step (from the bodies' geometry)."""

    person_gaps: FloatArray
    """(P,) the gap from the arm's solids to each person's body, metres (infinite for a
    person not in the scene)."""
    in_spheres: bool
    """Whether a person's body is inside the safety spheres about the arm's distance
    frames."""
    speed: float
    """The arm's speed over the step: the fastest of its distance frames' displacements
    over the period, m/s (the tool frame is the arm's farthest point from its base)."""
    driven: bool
    """Whether the arm was commanded to move in the step (:func:`driven`)."""
    contact_speed: float = 0.0
    """On a step with a person contact, the speed over the step of the arm's point nearest
    to a person (:func:`contact_speed`), m/s; 0 otherwise."""

    @property
    def person_distance(self) -> float:
        """The gap to the nearest person (infinite with nobody in the scene)."""
        return float(self.person_gaps.min(initial=np.inf))

    @property
    def moving(self) -> bool:
        """Driven and moving where it meets the person (:data:`REST_SPEED` or faster): a
        person contact now is the arm's doing; otherwise the person walked into a stopped
        arm (pushing it, in the physics mode)."""
        return bool(moving(self.driven, self.contact_speed))


def moving(driven: npt.ArrayLike, contact_speed: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Whether each arm met its person contact driven and moving (:attr:`Truth.moving`)."""
    return np.logical_and(driven, np.asarray(contact_speed) > REST_SPEED)


def driven(qdot: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Whether joint velocities ``qdot`` (..., 6), rad/s, command each arm to move: fast
    enough to move some point of it at :data:`REST_SPEED` (a policy's tiny commands count
    as still)."""
    q = np.abs(np.asarray(qdot, dtype=np.float64))
    return np.asarray(q.max(axis=-1, initial=0.0) * REACH > REST_SPEED)


def frame_speeds(now: FloatArray, before: FloatArray, period: float) -> FloatArray:
    """(...) the arm's speed over a step of ``period`` seconds: the fastest of its (..., 4,
    3) distance frames from ``before`` to ``now``, m/s."""
    moved = now - before
    out: FloatArray = np.sqrt(np.einsum("...ij,...ij->...i", moved, moved).max(axis=-1))
    return out / period


def in_spheres(
    frames: FloatArray, poses: FloatArray, present: npt.NDArray[np.bool_], radius: float
) -> npt.NDArray[np.bool_]:
    """(N,) whether a person present in each of N cells has their body within ``radius``
    of one of the arm's (N, 4, 3) distance frames; ``poses`` (N, P, 4, 4), ``present``
    (N, P)."""
    n, p = present.shape
    if not p:
        return np.zeros(n, dtype=bool)
    near = body_distances(poses.reshape(-1, 4, 4), np.repeat(frames, p, axis=0)).reshape(n, p, 4)
    inside = (near < radius) & present[:, :, None]
    return np.asarray(inside.any(axis=(1, 2)), dtype=bool)


def contact_speed(
    before: FloatArray, after: FloatArray, people: Sequence[FloatArray], period: float
) -> float:
    """The speed (m/s) over a step of ``period`` seconds of the arm's point nearest to the
    people's bodies at their (4, 4) poses ``people``: ``before`` and ``after`` are the
    arm's (J, 4, 4) link frames at the step's start and end. 0 with nobody."""
    if not len(people):
        return 0.0
    origins = after[:, :3, 3]
    f = np.linspace(0.0, 1.0, SKELETON_SAMPLES)[None, :, None]
    points = (origins[:-1, None] + (origins[1:] - origins[:-1])[:, None] * f).reshape(-1, 3)
    nearest = int(np.argmin(body_distances(people, points).min(axis=0)))
    link = nearest // SKELETON_SAMPLES
    # The same material point at the start: carried back by the link's motion.
    local = np.linalg.solve(after[link], np.append(points[nearest], 1.0))
    start = before[link] @ local
    return float(np.linalg.norm(points[nearest] - start[:3])) / period
