"""Where the obstacle state comes from.

The paper's obstacles are the person's clusters (from the camera, PointNet and DBSCAN) and
the mate arm's two long links as 100-point samples. The ``privileged`` source here reads
the person's exact body from the simulation instead of a camera: each capsule's surface,
sampled on a fixed lattice, is one cloud with one cluster label per person, so the Rust
pipeline downstream is the same one the camera sources will feed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.human import BODY, Person
from mldenv.robot import UR10

__all__ = ["PrivilegedObstacles"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _capsule_lattice(length: float, radius: float, spacing: float) -> FloatArray:
    """Surface points of a capsule in its own terms: rows (t, cu, cv, cw) for the point
    ``a + t (b - a) + radius (cu u + cv v + cw w)``, with u along the axis and v, w across
    it; the cylinder and both hemispherical caps, about ``spacing`` apart."""
    per_ring = max(6, math.ceil(2 * math.pi * radius / spacing))
    phi = np.linspace(0.0, 2 * math.pi, per_ring, endpoint=False)
    rings = max(2, math.ceil(length / spacing) + 1)
    t = np.repeat(np.linspace(0.0, 1.0, rings), per_ring)
    ring = np.tile(phi, rings)
    rows = [np.column_stack([t, np.zeros_like(t), np.cos(ring), np.sin(ring)])]
    cap_rings = max(1, math.ceil(0.5 * math.pi * radius / spacing))
    for end, sign in ((0.0, -1.0), (1.0, 1.0)):
        theta = np.repeat(np.linspace(0.0, 0.5 * math.pi, cap_rings, endpoint=False), per_ring)
        around = np.tile(phi, cap_rings)
        rows.append(
            np.column_stack(
                [
                    np.full_like(theta, end),
                    sign * np.cos(theta),
                    np.sin(theta) * np.cos(around),
                    np.sin(theta) * np.sin(around),
                ]
            )
        )
    return np.vstack(rows)


class PrivilegedObstacles:
    """Exact obstacle geometry from the simulation.

    Args:
        people: the people in the cell (absent ones contribute nothing).
        samples_per_link: points per mate link (the paper's 100).
        spacing: target spacing of the points on the people's surfaces, metres.
    """

    def __init__(
        self, people: Sequence[Person], samples_per_link: int = 100, spacing: float = 0.04
    ) -> None:
        if not spacing > 0:
            raise ValueError(f"spacing must be > 0, got {spacing}")
        self.people = list(people)
        self.samples_per_link = samples_per_link
        # A person is one rigid body: its surface lattice is built once in the body's frame
        # and moved with one rigid transform per person and step.
        parts = []
        for _, a, b, r in BODY:
            a_, axis = np.asarray(a, dtype=float), np.subtract(b, a, dtype=float)
            lattice = _capsule_lattice(float(np.linalg.norm(axis)), r, spacing)
            parts.append(
                a_ + lattice[:, :1] * axis + r * lattice[:, 1:] @ geometry.axis_frame(axis)
            )
        self._body_cloud = np.vstack(parts)

    def person_cloud(self) -> tuple[FloatArray, IntArray]:
        """(N, 3) world points on the present people's body surfaces and (N,) labels, one
        cluster id per present person."""
        present = [p for p in self.people if p.present]
        if not present:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        clouds = [geometry.transform_points(p.pose_matrix(), self._body_cloud) for p in present]
        n = len(self._body_cloud)
        return np.vstack(clouds), np.repeat(np.arange(len(present), dtype=np.int64), n)

    def mate_links(self, mate: UR10) -> FloatArray:
        """(2, samples, 3) the mate's upper arm and forearm as sampled centre lines."""
        links = mate.long_links()
        return geometry.sample_links(links[:, 0], links[:, 1], self.samples_per_link)
