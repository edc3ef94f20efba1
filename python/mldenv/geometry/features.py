"""The paper's per-step obstacle state: the points nearest to the arm's joints per obstacle."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray, IntArray
from mldenv.geometry.reward import DEFAULT_REWARD_WEIGHTS

__all__ = [
    "ObstacleFeatures",
    "obstacle_features",
    "obstacle_features_batch",
]


class ObstacleFeatures(NamedTuple):
    """The obstacle state of one step (leading batch axis B for the batched call).

    Slots hold obstacles ordered by ``D_min`` descending, the closest last (the order the
    paper's LSTM reads them in), then padding; ``mask`` tells which slots are real.
    """

    points: FloatArray
    """(K_max, 4, 3): per slot, the point nearest to each joint, in the base frame."""
    distances: FloatArray
    """(K_max, 4): the distances of those points to the joints."""
    d_min: FloatArray
    """(K_max,): weighted distance ``D_min`` per slot."""
    mask: npt.NDArray[np.bool_]
    """(K_max,): whether the slot holds an obstacle."""
    sources: IntArray
    """(K_max,): cluster ``c`` as ``c``, mate link ``l`` as ``n_clusters + l``, -1 empty."""
    joint_min_distances: FloatArray
    """(4,): per joint, the distance to the nearest obstacle point of *all* obstacles
    (``inf`` if none), the reward's ``d_i``."""
    person_min_distances: FloatArray
    """(4,): the same over the person's clusters only."""
    mate_min_distances: FloatArray
    """(4,): the same over the mate's links only."""
    n_obstacles: IntArray
    """(): obstacles before truncation to K_max."""


def obstacle_features(
    joints: ArrayLike,
    base_transform: ArrayLike,
    cloud: ArrayLike,
    labels: ArrayLike,
    mate_links: ArrayLike,
    k_max: int = 8,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    pad_value: float = 0.0,
) -> ObstacleFeatures:
    """The per-step obstacle pipeline of the paper, in one call.

    Args:
        joints: (4, 3) world positions of the master's 4 joints (upper arm, forearm,
            wrist 1, tool).
        base_transform: (4, 4) pose of the master's base in the world.
        cloud: (N, 3) world points of the person (N may be 0).
        labels: (N,) DBSCAN labels of ``cloud``; -1 (noise) is ignored, each cluster is an
            obstacle.
        mate_links: (L, M, 3) the mate arm's sampled links (L may be 0); each link is an
            obstacle.
        k_max: slots in the output, >= 1; the closest ``k_max`` obstacles are kept.
        weights: (4,) weights of ``D_min``.
        pad_value: value of the points and distances in empty slots.
    """
    out = _core.obstacle_features(
        joints, base_transform, cloud, labels, None, mate_links, k_max, weights, pad_value
    )
    return ObstacleFeatures(**out)


def obstacle_features_batch(
    joints: ArrayLike,
    base_transforms: ArrayLike,
    cloud: ArrayLike,
    labels: ArrayLike,
    offsets: ArrayLike,
    mate_links: ArrayLike,
    k_max: int = 8,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    pad_value: float = 0.0,
) -> ObstacleFeatures:
    """:func:`obstacle_features` for B environments at once, in parallel.

    Args:
        joints: (B, 4, 3).
        base_transforms: (B, 4, 4).
        cloud: (N, 3) the clouds of all environments stacked.
        labels: (N,) their labels, numbered per environment.
        offsets: (B + 1,) environment ``b`` owns rows ``offsets[b]:offsets[b + 1]``.
        mate_links: (B, L, M, 3).
        k_max, weights, pad_value: as in :func:`obstacle_features`.

    Returns:
        :class:`ObstacleFeatures` with a leading axis B on every field.
    """
    out = _core.obstacle_features(
        joints, base_transforms, cloud, labels, offsets, mate_links, k_max, weights, pad_value
    )
    return ObstacleFeatures(**out)
