"""Synthetic depth-camera-like point clouds of the cell, for benchmarks and tests.

A camera above the cell sees the floor, the table top, the two arms and the person; the
points are spread over those surfaces in proportion to what such a camera returns (the floor
and the table dominate), with a few millimetres of depth noise.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mldenv.geometry import axis_frame

__all__ = ["cell_cloud"]

#: Share of points per surface: floor, table top, robot-1, robot-2, person.
_SHARES = (0.40, 0.25, 0.10, 0.10, 0.15)


def _capsule_surface(
    rng: np.random.Generator, n: int, a: npt.ArrayLike, b: npt.ArrayLike, radius: float
) -> npt.NDArray[np.float64]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    axis = b - a
    length = float(np.linalg.norm(axis))
    u, v, w = axis_frame(axis)
    t = rng.uniform(0.0, length, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    ring = np.cos(phi)[:, None] * v + np.sin(phi)[:, None] * w
    points: npt.NDArray[np.float64] = a + t[:, None] * u + radius * ring
    return points


def _arm(
    rng: np.random.Generator, n: int, base: tuple[float, float], facing: float
) -> npt.NDArray[np.float64]:
    # Upper arm and forearm of a UR10 reaching towards the table, 7.5 cm link radius.
    bx, by = base
    shoulder = np.array([bx, by, 0.95])
    elbow = shoulder + np.array([facing * 0.45, 0.1, 0.4])
    wrist = elbow + np.array([facing * 0.5, -0.1, -0.25])
    half = n // 2
    return np.vstack(
        [
            _capsule_surface(rng, half, shoulder, elbow, 0.075),
            _capsule_surface(rng, n - half, elbow, wrist, 0.075),
        ]
    )


def _person(rng: np.random.Generator, n: int, at: tuple[float, float]) -> npt.NDArray[np.float64]:
    x, y = at
    parts = [  # (start, end, radius, share of the person's points)
        ((x, y, 0.95), (x, y, 1.45), 0.17, 0.35),  # torso
        ((x, y, 1.55), (x, y, 1.70), 0.10, 0.10),  # head
        ((x - 0.08, y, 0.05), (x - 0.08, y, 0.90), 0.07, 0.17),  # legs
        ((x + 0.08, y, 0.05), (x + 0.08, y, 0.90), 0.07, 0.17),
        ((x - 0.22, y, 1.40), (x - 0.25, y + 0.2, 0.95), 0.05, 0.105),  # arms
        ((x + 0.22, y, 1.40), (x + 0.25, y - 0.2, 0.95), 0.05, 0.105),
    ]
    counts = [round(share * n) for *_, share in parts]
    counts[0] += n - sum(counts)
    return np.vstack(
        [_capsule_surface(rng, c, s, e, r) for (s, e, r, _), c in zip(parts, counts, strict=True)]
    )


def cell_cloud(
    n: int, seed: int = 0, person_at: tuple[float, float] = (0.3, 1.1)
) -> npt.NDArray[np.float64]:
    """A seeded (n, 3) float64 cloud of the cell, metres, world frame (z up, floor at 0).

    Floor 4 x 4 m, a 1.2 x 0.8 m table top at 0.75 m, two arms on bases 2 m apart, a person
    standing at ``person_at``; rows are shuffled, as a downsampled camera frame would be.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    counts = [int(share * n) for share in _SHARES]
    counts[0] += n - sum(counts)
    floor = np.column_stack(
        [rng.uniform(-2.0, 2.0, counts[0]), rng.uniform(-2.0, 2.0, counts[0]), np.zeros(counts[0])]
    )
    table = np.column_stack(
        [
            rng.uniform(-0.6, 0.6, counts[1]),
            rng.uniform(-0.4, 0.4, counts[1]),
            np.full(counts[1], 0.75),
        ]
    )
    cloud = np.vstack(
        [
            floor,
            table,
            _arm(rng, counts[2], (-1.0, 0.0), 1.0),
            _arm(rng, counts[3], (1.0, 0.0), -1.0),
            _person(rng, counts[4], person_at),
        ]
    )
    cloud[:, 2] += rng.normal(0.0, 0.003, n)
    return cloud[rng.permutation(n)]
