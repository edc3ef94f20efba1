"""Geometry of the MLDEnv obstacle pipeline, computed by mldenv's Rust core.

This package is the only importer of :mod:`mldenv._core`, one module per kernel family:
:mod:`~mldenv.geometry.clustering` (DBSCAN), :mod:`~mldenv.geometry.distances` (link
sampling, nearest points, distances), :mod:`~mldenv.geometry.frames` (rigid transforms),
:mod:`~mldenv.geometry.reward` (the paper's Eq. 1), :mod:`~mldenv.geometry.features` (the
per-step obstacle state), :mod:`~mldenv.geometry.camera` (the ray-cast camera and
de-projection), :mod:`~mldenv.geometry.solids` (collision solids and arm models),
:mod:`~mldenv.geometry.cells` (the kinematic cells and the cell field) and
:mod:`~mldenv.geometry.separation` (the ISO/TS 15066 monitor). Every public name is
importable from here, as ``mldenv.geometry.NAME``.

Every function accepts any real array-like of the right shape (float32 or float64, C- or
Fortran-ordered, views, lists); a wrong shape, a NaN or inf, or an out-of-range parameter
raises :class:`ValueError` naming the argument. Heavy work runs with the GIL released.
Distances are in metres.

Layer 0: imports only :mod:`mldenv._core`.
"""

from mldenv.geometry.camera import (
    PinholeCamera,
    PlanarScanner,
    PrimitiveKind,
    RayScene,
    deproject,
    render_depth,
)
from mldenv.geometry.cells import CONTACT_KINDS, STOP_GAP, CellField, KinematicCells
from mldenv.geometry.clustering import dbscan
from mldenv.geometry.distances import (
    DEFAULT_LINK_SAMPLES,
    body_distances,
    nearest_points,
    nearest_points_per_cluster,
    point_capsule_distance,
    point_segment_distance,
    sample_link,
    sample_links,
)
from mldenv.geometry.features import ObstacleFeatures, obstacle_features, obstacle_features_batch
from mldenv.geometry.frames import (
    invert_transform,
    matrix_to_pose,
    pose_to_matrix,
    poses_to_matrices,
    transform_points,
    world_to_base,
)
from mldenv.geometry.reward import (
    DEFAULT_REWARD_WEIGHTS,
    RewardCase,
    piecewise_reward,
    piecewise_reward_batch,
    piecewise_reward_case,
)
from mldenv.geometry.separation import SeparationMonitor, Verdicts
from mldenv.geometry.solids import ArmModel, Solid, axis_frame

__all__ = [
    "CONTACT_KINDS",
    "DEFAULT_LINK_SAMPLES",
    "DEFAULT_REWARD_WEIGHTS",
    "STOP_GAP",
    "ArmModel",
    "CellField",
    "KinematicCells",
    "ObstacleFeatures",
    "PinholeCamera",
    "PlanarScanner",
    "PrimitiveKind",
    "RayScene",
    "RewardCase",
    "SeparationMonitor",
    "Solid",
    "Verdicts",
    "axis_frame",
    "body_distances",
    "dbscan",
    "deproject",
    "invert_transform",
    "matrix_to_pose",
    "nearest_points",
    "nearest_points_per_cluster",
    "obstacle_features",
    "obstacle_features_batch",
    "piecewise_reward",
    "piecewise_reward_batch",
    "piecewise_reward_case",
    "point_capsule_distance",
    "point_segment_distance",
    "pose_to_matrix",
    "poses_to_matrices",
    "render_depth",
    "sample_link",
    "sample_links",
    "transform_points",
    "world_to_base",
]
