"""Where the obstacle state comes from.

The paper's obstacles are the person's clusters (from the camera, PointNet and DBSCAN) and
the mate arm's two long links as 100-point samples. Every source returns the people as a
cloud with one cluster label per point, and the mate as its sampled links, so the Rust
feature pipeline downstream is the same for all:

- ``privileged`` reads the person's exact body from the simulation: each capsule's
  surface, sampled on a fixed lattice, one cluster per present person;
- ``camera_labels`` takes the camera's cloud, keeps the points the segmentation mask
  calls human, and clusters them with DBSCAN (the paper's pipeline with a perfect
  segmenter);
- ``pointnet`` does the same with the labels of a trained PointNet instead of the mask.

A camera sees only what is in its view: a person far down a lane is no obstacle to the
camera sources, as for the paper's Kinect.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.labels import HUMAN
from mldenv.sensing.pointcloud import PointCloudSensor
from mldenv.sim.people import BODY

__all__ = [
    "CameraObstacles",
    "ObstacleSource",
    "PrivilegedObstacles",
    "check_dbscan_parameters",
]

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


class ObstacleSource(ABC):
    """The mate's links, shared by every source; subclasses say where the people are."""

    samples_per_link: int
    #: Whether the source reads PyBullet's bodies (through a camera), which must then be
    #: where the world has them.
    reads_bodies: bool = False

    @abstractmethod
    def person_cloud(self, poses: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
        """(N, 3) world points on the people and (N,) cluster labels, one per obstacle;
        ``poses`` are the (4, 4) body frames of the people present."""

    def mate_links(self, links: FloatArray) -> FloatArray:
        """(2, samples, 3) the mate's upper arm and forearm, (2, 2, 3) (start, end) pairs
        in ``links``, as sampled centre lines."""
        return geometry.sample_links(links[:, 0], links[:, 1], self.samples_per_link)


class PrivilegedObstacles(ObstacleSource):
    """Exact obstacle geometry from the simulation.

    Args:
        samples_per_link: points per mate link (the paper's 100).
        spacing: target spacing of the points on the people's surfaces, metres.
    """

    def __init__(self, samples_per_link: int = 100, spacing: float = 0.04) -> None:
        if not spacing > 0:
            raise ValueError(f"spacing must be > 0, got {spacing}")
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
        #: Points on each person's surface.
        self.points_per_person = len(self._body_cloud)

    def person_cloud(self, poses: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
        """(N, 3) world points on the present people's body surfaces and (N,) labels, one
        cluster id per present person."""
        if not poses:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        clouds = [geometry.transform_points(pose, self._body_cloud) for pose in poses]
        n = len(self._body_cloud)
        return np.vstack(clouds), np.repeat(np.arange(len(poses), dtype=np.int64), n)


def check_dbscan_parameters(eps: float, min_samples: int) -> None:
    """Raises ``ValueError`` unless ``eps`` is finite and positive and ``min_samples``
    at least 1 (named as the environments' keyword arguments)."""
    if not (math.isfinite(eps) and eps > 0):
        raise ValueError(f"dbscan_eps must be finite and > 0, got {eps}")
    if min_samples < 1:
        raise ValueError(f"dbscan_min_samples must be >= 1, got {min_samples}")


class CameraObstacles(ObstacleSource):
    """The people as the camera sees them: human-labelled points clustered by DBSCAN.

    Args:
        sensor: the cell's camera as a point-cloud sensor.
        eps, min_samples: DBSCAN's parameters (the original: 0.2 m and scikit-learn's 5).
        segmenter: labels a cloud's (N, 3) world points with classes; None uses the
            ground truth of the segmentation mask (``camera_labels``).
        samples_per_link: points per mate link (the paper's 100).
    """

    def __init__(
        self,
        sensor: PointCloudSensor,
        eps: float = 0.2,
        min_samples: int = 5,
        segmenter: Callable[[FloatArray], IntArray] | None = None,
        samples_per_link: int = 100,
    ) -> None:
        check_dbscan_parameters(eps, min_samples)
        self.sensor = sensor
        self.eps = eps
        self.min_samples = min_samples
        self.segmenter = segmenter
        self.samples_per_link = samples_per_link

    reads_bodies = True

    def person_cloud(self, poses: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
        cloud = self.sensor.capture()
        labels = cloud.labels if self.segmenter is None else self.segmenter(cloud.points)
        return self.clusters(cloud.points, labels)

    def clusters(self, points: FloatArray, labels: IntArray) -> tuple[FloatArray, IntArray]:
        """The people in a labelled cloud as this source finds them: the (M, 3) points
        labelled human that DBSCAN puts in a cluster, and (M,) their cluster ids."""
        human = points[labels == HUMAN]
        clusters = geometry.dbscan(human, self.eps, self.min_samples)
        keep = clusters >= 0
        return human[keep], clusters[keep].astype(np.int64)
