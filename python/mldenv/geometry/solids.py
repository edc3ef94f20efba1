"""Collision solids and arm models, as the kinematic cells, the cell field and the separation
monitor take them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mldenv.geometry._types import ArrayLike, FloatArray, IntArray

__all__ = [
    "ArmModel",
    "Solid",
    "axis_frame",
]


def axis_frame(axis: ArrayLike) -> FloatArray:
    """(3, 3) orthonormal rows ``u, v, w``: ``u`` along ``axis`` (3,), ``v`` and ``w``
    spanning the plane across it (a capsule's cross-section).

    Raises:
        ValueError: ``axis`` not 3 finite values of non-zero length.
    """
    try:
        a = np.asarray(axis, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"axis must be 3 real numbers: {e}") from None
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if not (np.isfinite(norm) and norm > 0.0):
        raise ValueError(f"axis must be 3 finite values of non-zero length, got {axis!r}")
    u = a / norm
    # Crossing with the coordinate axis least aligned with u keeps v well conditioned.
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(u, helper)
    v /= np.linalg.norm(v)
    return np.stack([u, v, np.cross(u, v)])


class Solid(NamedTuple):
    """A collision solid in its own frame: ``"capsule"`` (params: radius, half height of
    the cylinder along local z, -), ``"box"`` (half extents; ``margin`` rounds its edges
    and corners inside them), ``"ball"`` (radius, -, -) or ``"convex"`` (the hull of
    ``vertices`` (V, 3) grown by ``margin``; params unused). PyBullet keeps a box's
    collision margin inside its extents and grows a hull by its margin."""

    kind: str
    params: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vertices: FloatArray | None = None
    margin: float = 0.0


class ArmModel(NamedTuple):
    """A fixed-base arm in PyBullet's link order: link ``j`` is the child of joint ``j``.

    Attributes:
        base: (4, 4) the base's URDF frame in the world.
        parents: (J,) each link's parent link, -1 for the base.
        origins: (J, 4, 4) each joint's frame in its parent link's frame (URDF origins).
        axes: (J, 3) each joint's axis in its frame; zero for a fixed joint.
        actuated: (D,) the joint each joint angle turns.
        lower, upper: (D,) joint limits, rad.
        parts: ``(link, local (4, 4), solid)`` per collision solid, ``link`` -1 for the
            base, ``local`` the solid's frame in the link's URDF frame.
    """

    base: FloatArray
    parents: IntArray
    origins: FloatArray
    axes: FloatArray
    actuated: IntArray
    lower: FloatArray
    upper: FloatArray
    parts: Sequence[tuple[int, FloatArray, Solid]]


def _solid_args(
    s: Solid,
) -> tuple[str, tuple[float, float, float], FloatArray | None, float]:
    return s.kind, s.params, s.vertices, s.margin


def _arm_args(a: ArmModel) -> tuple[object, ...]:
    parts = [(link, local, *_solid_args(solid)) for link, local, solid in a.parts]
    return (a.base, a.parents, a.origins, a.axes, a.actuated, a.lower, a.upper, parts)
