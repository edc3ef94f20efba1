"""Bad input to every public function of mldenv.geometry raises ValueError naming the
argument, never a PanicException (a BaseException, which ``pytest.raises(ValueError)``
does not catch) nor a crash of the interpreter."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pytest

from mldenv import geometry as g

NAN, INF = float("nan"), float("inf")

P = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [1.0, 1.0, 1.0], [1.05, 1.0, 1.0], [3.0, 0.0, 0.0]])
LABELS = np.array([0, 0, 1, 1, -1])
JOINTS = np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0], [1.2, 0.0, 0.8]])
LINKS = np.zeros((2, 5, 3))
EYE = np.eye(4)

# Per public function: keyword arguments of a valid call.
GOOD: dict[str, dict[str, Any]] = {
    "dbscan": {"points": P, "eps": 0.2, "min_samples": 2},
    "deproject": {
        "depth": np.ones((3, 4)),
        "intrinsics": (4.0, 4.0, 2.0, 1.5),
        "camera_to_world": EYE,
        "max_depth": 5.0,
        "lower": [-9.0] * 3,
        "upper": [9.0] * 3,
        "pixel_offset": (0.0, 1.0),
    },
    "render_depth": {
        "camera": g.PinholeCamera(4, 3, (4.0, 4.0, 2.0, 1.5), EYE, 0.1, 5.0),
        "kinds": [2],
        "params": [[0.5, 0.0, 0.0]],
        "poses": [np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1]])],
        "seg_ids": [1],
    },
    "poses_to_matrices": {"positions": [[0.0, 0.0, 0.0]], "quaternions": [[0.0, 0.0, 0.0, 1.0]]},
    "sample_link": {"start": [0.0, 0.0, 0.0], "end": [1.0, 1.0, 1.0], "n": 5},
    "sample_links": {"starts": np.zeros((3, 3)), "ends": np.ones((3, 3)), "n": 5},
    "nearest_points": {"cloud": P, "queries": JOINTS},
    "nearest_points_per_cluster": {"cloud": P, "labels": LABELS, "queries": JOINTS},
    "point_segment_distance": {"points": P, "a": [0.0, 0.0, 0.0], "b": [0.0, 0.0, 1.0]},
    "point_capsule_distance": {
        "points": P,
        "a": [0.0, 0.0, 0.0],
        "b": [0.0, 0.0, 1.0],
        "radius": 0.1,
    },
    "transform_points": {"transform": EYE, "points": P},
    "body_distances": {
        "poses": np.stack([EYE, EYE]),
        "points": P,
        "capsules": [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.1]],
    },
    "axis_frame": {"axis": [0.0, 0.0, 2.0]},
    "pose_to_matrix": {"position": [1.0, 2.0, 3.0], "quaternion": [0.0, 0.0, 0.0, 1.0]},
    "matrix_to_pose": {"transform": EYE},
    "invert_transform": {"transform": EYE},
    "world_to_base": {
        "points": P,
        "base_position": [1.0, 2.0, 3.0],
        "base_orientation": [0.0, 0.0, 0.0, 1.0],
    },
    "piecewise_reward": {"d_goal": 1.0, "joint_distances": [1.0, 1.0, 1.0, 1.0]},
    "piecewise_reward_case": {"d_goal": 1.0, "joint_distances": [1.0, 1.0, 1.0, 1.0]},
    "piecewise_reward_batch": {"d_goal": [1.0, 0.1], "joint_distances": np.ones((2, 4))},
    "obstacle_features": {
        "joints": JOINTS,
        "base_transform": EYE,
        "cloud": P,
        "labels": LABELS,
        "mate_links": LINKS,
    },
    "obstacle_features_batch": {
        "joints": np.stack([JOINTS, JOINTS]),
        "base_transforms": np.stack([EYE, EYE]),
        "cloud": P,
        "labels": np.array([0, 0, 0, 1, -1]),
        "offsets": np.array([0, 2, 5]),
        "mate_links": np.zeros((2, 2, 5, 3)),
    },
}

PUBLIC = sorted(
    name
    for name in g.__all__
    if callable(getattr(g, name)) and not isinstance(getattr(g, name), type)
)


def test_every_public_function_is_covered() -> None:
    assert sorted(GOOD) == PUBLIC


@pytest.mark.parametrize("name", sorted(GOOD))
def test_good_calls_succeed(name: str) -> None:
    # The baseline every case below breaks in one place.
    getattr(g, name)(**GOOD[name])


def call(name: str, **override: Any) -> Any:
    return getattr(g, name)(**{**GOOD[name], **override})


def names_argument(message: str, arg: str) -> bool:
    return re.search(rf"(?<!\w){re.escape(arg)}(?!\w)", message) is not None


# (function, argument, bad value, text the message must contain besides the argument).
SHAPE_CASES: list[tuple[str, str, Any]] = [
    ("dbscan", "points", np.zeros((5, 4))),
    ("dbscan", "points", np.zeros(5)),
    ("dbscan", "points", np.zeros((2, 3, 3))),
    ("dbscan", "points", 5.0),
    ("deproject", "depth", np.ones(12)),
    ("deproject", "intrinsics", (4.0, 4.0, 2.0)),
    ("deproject", "pixel_offset", (0.5,)),
    ("render_depth", "poses", np.zeros((1, 3, 4))),
    ("render_depth", "params", np.zeros((1, 2))),
    ("poses_to_matrices", "quaternions", [[0.0, 0.0, 1.0]]),
    ("sample_link", "start", [0.0, 0.0, 0.0, 0.0]),
    ("sample_link", "end", np.zeros((1, 3))),
    ("sample_links", "starts", np.zeros((3, 2))),
    ("sample_links", "ends", np.zeros((2, 3))),
    ("sample_links", "ends", np.zeros(9)),
    ("nearest_points", "cloud", np.zeros((5, 4))),
    ("nearest_points", "queries", np.zeros((4, 2))),
    ("nearest_points", "queries", np.zeros(3)),
    ("nearest_points_per_cluster", "cloud", np.zeros((5, 2))),
    ("nearest_points_per_cluster", "labels", np.zeros(4, dtype=np.int64)),
    ("nearest_points_per_cluster", "labels", np.zeros((5, 1), dtype=np.int64)),
    ("nearest_points_per_cluster", "queries", np.zeros((4, 4))),
    ("point_segment_distance", "points", np.zeros((5, 2))),
    ("point_segment_distance", "a", [0.0, 0.0]),
    ("point_segment_distance", "b", np.zeros((3, 1))),
    ("point_capsule_distance", "points", np.zeros((3, 3, 1))),
    ("point_capsule_distance", "a", [0.0, 0.0, 0.0, 0.0]),
    ("point_capsule_distance", "b", [0.0]),
    ("transform_points", "transform", np.zeros((3, 4))),
    ("transform_points", "transform", np.eye(3)),
    ("transform_points", "points", np.zeros((5, 4))),
    ("body_distances", "poses", EYE),
    ("body_distances", "poses", np.zeros((2, 3, 4))),
    ("body_distances", "points", np.zeros((5, 2))),
    ("body_distances", "points", np.zeros((3, 5, 3))),
    ("body_distances", "capsules", np.zeros((1, 6))),
    ("body_distances", "capsules", np.zeros((0, 7))),
    ("pose_to_matrix", "position", [0.0, 0.0]),
    ("pose_to_matrix", "quaternion", [0.0, 0.0, 1.0]),
    ("matrix_to_pose", "transform", np.zeros((4, 3))),
    ("invert_transform", "transform", np.eye(4).ravel()),
    ("world_to_base", "points", np.zeros((5, 2))),
    ("world_to_base", "base_position", [0.0, 0.0]),
    ("world_to_base", "base_orientation", [0.0, 0.0, 1.0]),
    ("piecewise_reward", "joint_distances", [1.0, 1.0, 1.0]),
    ("piecewise_reward", "weights", (0.5, 0.5)),
    ("piecewise_reward_case", "joint_distances", np.ones((2, 4))),
    ("piecewise_reward_case", "weights", (0.2,) * 5),
    ("piecewise_reward_batch", "d_goal", np.ones((2, 1))),
    ("piecewise_reward_batch", "joint_distances", np.ones((3, 4))),
    ("piecewise_reward_batch", "joint_distances", np.ones((2, 3))),
    ("piecewise_reward_batch", "weights", (0.5, 0.5, 0.5)),
    ("obstacle_features", "joints", np.zeros((3, 3))),
    ("obstacle_features", "joints", np.zeros((4, 2))),
    ("obstacle_features", "base_transform", np.eye(3)),
    ("obstacle_features", "cloud", np.zeros((5, 2))),
    ("obstacle_features", "labels", np.zeros(6, dtype=np.int64)),
    ("obstacle_features", "mate_links", np.zeros((2, 5, 2))),
    ("obstacle_features", "mate_links", np.zeros((5, 3))),
    ("obstacle_features", "mate_links", np.zeros((2, 0, 3))),
    ("obstacle_features", "weights", (0.5, 0.5, 0.5)),
    ("obstacle_features_batch", "joints", np.zeros((2, 4, 2))),
    ("obstacle_features_batch", "joints", np.zeros((4, 3))),
    ("obstacle_features_batch", "base_transforms", np.stack([EYE] * 3)),
    ("obstacle_features_batch", "base_transforms", EYE),
    ("obstacle_features_batch", "cloud", np.zeros((5, 4))),
    ("obstacle_features_batch", "labels", np.zeros(4, dtype=np.int64)),
    ("obstacle_features_batch", "offsets", np.array([0, 5])),
    ("obstacle_features_batch", "offsets", np.array([[0, 2, 5]])),
    ("obstacle_features_batch", "mate_links", np.zeros((3, 2, 5, 3))),
    ("obstacle_features_batch", "mate_links", np.zeros((2, 2, 5, 2))),
    ("obstacle_features_batch", "mate_links", np.zeros((2, 2, 0, 3))),
    ("obstacle_features_batch", "weights", (0.5,) * 3),
]


@pytest.mark.parametrize(
    ("name", "arg", "value"),
    SHAPE_CASES,
    ids=[f"{n}-{a}-{np.shape(v)}" for n, a, v in SHAPE_CASES],
)
def test_wrong_shape_names_the_argument(name: str, arg: str, value: Any) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: value})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize(
    ("name", "arg", "value", "message"),
    [
        ("dbscan", "points", np.zeros((5, 4)), "points must have shape (N, 3), got (5, 4)"),
        ("dbscan", "points", np.zeros(5), "points must have shape (N, 3), got (5,)"),
        ("sample_link", "start", np.zeros(4), "start must have shape (3,), got (4,)"),
        (
            "transform_points",
            "transform",
            np.eye(3),
            "transform must have shape (4, 4), got (3, 3)",
        ),
        (
            "nearest_points",
            "queries",
            np.zeros((2, 2)),
            "queries must have shape (N, 3), got (2, 2)",
        ),
        (
            "nearest_points_per_cluster",
            "labels",
            np.zeros(4, dtype=np.int64),
            "labels must have shape (5,), got (4,)",
        ),
    ],
)
def test_shape_message_text(name: str, arg: str, value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        call(name, **{arg: value})


def with_bad(value: Any, bad: float, index: tuple[int, ...] | int = 0) -> np.ndarray:
    out = np.array(value, dtype=np.float64, copy=True)
    out[index] = bad
    return out


# (function, argument, value with a NaN or inf in it).
NON_FINITE_ARRAY_ARGS: list[tuple[str, str]] = [
    ("dbscan", "points"),
    ("deproject", "pixel_offset"),
    ("sample_link", "start"),
    ("sample_link", "end"),
    ("sample_links", "starts"),
    ("sample_links", "ends"),
    ("nearest_points", "cloud"),
    ("nearest_points", "queries"),
    ("nearest_points_per_cluster", "cloud"),
    ("nearest_points_per_cluster", "queries"),
    ("point_segment_distance", "points"),
    ("point_segment_distance", "a"),
    ("point_segment_distance", "b"),
    ("point_capsule_distance", "points"),
    ("point_capsule_distance", "a"),
    ("point_capsule_distance", "b"),
    ("transform_points", "transform"),
    ("transform_points", "points"),
    ("body_distances", "poses"),
    ("body_distances", "points"),
    ("body_distances", "capsules"),
    ("pose_to_matrix", "position"),
    ("pose_to_matrix", "quaternion"),
    ("matrix_to_pose", "transform"),
    ("invert_transform", "transform"),
    ("world_to_base", "points"),
    ("world_to_base", "base_position"),
    ("world_to_base", "base_orientation"),
    ("piecewise_reward", "weights"),
    ("piecewise_reward_case", "weights"),
    ("piecewise_reward_batch", "d_goal"),
    ("piecewise_reward_batch", "weights"),
    ("obstacle_features", "joints"),
    ("obstacle_features", "base_transform"),
    ("obstacle_features", "cloud"),
    ("obstacle_features", "mate_links"),
    ("obstacle_features", "weights"),
    ("obstacle_features_batch", "joints"),
    ("obstacle_features_batch", "base_transforms"),
    ("obstacle_features_batch", "cloud"),
    ("obstacle_features_batch", "mate_links"),
    ("obstacle_features_batch", "weights"),
]


def good_value(name: str, arg: str) -> Any:
    if arg == "weights":
        return g.DEFAULT_REWARD_WEIGHTS
    return GOOD[name][arg]


@pytest.mark.parametrize("bad", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(("name", "arg"), NON_FINITE_ARRAY_ARGS)
def test_non_finite_array_names_the_argument(name: str, arg: str, bad: float) -> None:
    value = np.array(good_value(name, arg), dtype=np.float64)
    # The last element: past any early exit on the first entries.
    value = with_bad(value, bad, tuple(s - 1 for s in value.shape))
    with pytest.raises(ValueError) as info:
        call(name, **{arg: value})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize(
    ("name", "arg", "value"),
    [
        ("dbscan", "eps", NAN),
        ("dbscan", "eps", INF),
        ("point_capsule_distance", "radius", NAN),
        ("point_capsule_distance", "radius", INF),
        ("piecewise_reward", "d_goal", NAN),
        ("piecewise_reward", "d_goal", INF),
        ("piecewise_reward_case", "d_goal", NAN),
        ("piecewise_reward", "safety_radius", NAN),
        ("piecewise_reward", "safety_radius", INF),
        ("piecewise_reward", "l1", NAN),
        ("piecewise_reward", "l1", -INF),
        ("piecewise_reward", "l2", NAN),
        ("piecewise_reward", "l2", INF),
        ("piecewise_reward_batch", "safety_radius", NAN),
        ("piecewise_reward_batch", "l1", INF),
        ("piecewise_reward_batch", "l2", NAN),
        ("obstacle_features", "pad_value", NAN),
        ("obstacle_features", "pad_value", INF),
        ("obstacle_features_batch", "pad_value", NAN),
    ],
)
def test_non_finite_scalar_names_the_argument(name: str, arg: str, value: float) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: value})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize(
    ("name", "arg", "value"),
    [
        ("dbscan", "eps", -0.1),
        ("dbscan", "eps", 0.0),
        ("dbscan", "eps", -0.0),
        ("dbscan", "min_samples", 0),
        ("dbscan", "min_samples", -3),
        ("sample_link", "n", 1),
        ("sample_link", "n", 0),
        ("sample_link", "n", -5),
        ("sample_links", "n", 1),
        ("point_capsule_distance", "radius", -0.1),
        ("piecewise_reward", "d_goal", -0.1),
        ("piecewise_reward_case", "d_goal", -1e-12),
        ("piecewise_reward", "safety_radius", 0.0),
        ("piecewise_reward", "safety_radius", -0.4),
        ("piecewise_reward_case", "safety_radius", 0.0),
        ("piecewise_reward_batch", "safety_radius", 0.0),
        ("piecewise_reward", "l2", -0.15),
        ("piecewise_reward", "weights", (0.25, -0.25, 0.25, 0.25)),
        ("piecewise_reward_batch", "weights", (0.25, 0.25, 0.25, -1.0)),
        ("piecewise_reward_batch", "d_goal", [1.0, -0.5]),
        ("obstacle_features", "k_max", 0),
        ("obstacle_features", "k_max", -2),
        ("obstacle_features_batch", "k_max", 0),
        ("obstacle_features", "weights", (0.25, 0.25, -0.25, 0.25)),
        ("obstacle_features_batch", "weights", (-1.0, 0.0, 0.0, 0.0)),
    ],
)
def test_out_of_range_parameter_names_the_argument(name: str, arg: str, value: Any) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: value})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize(
    "axis",
    [[0.0, 0.0], [0.0, 0.0, 0.0], [0.0, NAN, 1.0], [INF, 0.0, 0.0], ["a", "b", "c"]],
    ids=["shape", "zero", "nan", "inf", "strings"],
)
def test_bad_axis_is_rejected(axis: list[Any]) -> None:
    with pytest.raises(ValueError, match=r"^axis must be"):
        g.axis_frame(axis)


@pytest.mark.parametrize("eps", [-1.0, 0.0])
def test_eps_message(eps: float) -> None:
    with pytest.raises(ValueError, match=r"^eps must be finite and > 0"):
        g.dbscan(P, eps, 2)


def test_min_samples_message() -> None:
    with pytest.raises(ValueError, match=r"^min_samples must be >= 1, got 0"):
        g.dbscan(P, 0.1, 0)


def test_sample_link_n_message() -> None:
    with pytest.raises(ValueError, match=r"^n must be in 2\.\.="):
        g.sample_link([0, 0, 0], [1, 1, 1], 1)


@pytest.mark.parametrize(
    "joint_distances",
    [
        [NAN, 1.0, 1.0, 1.0],
        [1.0, 1.0, 1.0, NAN],
        [1.0, -0.1, 1.0, 1.0],
        [-INF, 1.0, 1.0, 1.0],
    ],
)
@pytest.mark.parametrize("name", ["piecewise_reward", "piecewise_reward_case"])
def test_bad_joint_distances(name: str, joint_distances: list[float]) -> None:
    with pytest.raises(ValueError) as info:
        call(name, joint_distances=joint_distances)
    assert names_argument(str(info.value), "joint_distances")


def test_bad_joint_distances_in_batch() -> None:
    d = np.ones((2, 4))
    d[1, 3] = NAN
    with pytest.raises(ValueError, match="joint_distances"):
        g.piecewise_reward_batch([1.0, 1.0], d)


def scaled(m: np.ndarray, s: float) -> np.ndarray:
    out = m.copy()
    out[:3, :3] *= s
    return out


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


NON_RIGID = {
    "scaled": scaled(rotation_z(0.3), 2.0),
    "slightly-scaled": scaled(rotation_z(0.3), 1.001),
    "shear": np.array([[1.0, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
    "mirror": np.diag([-1.0, 1.0, 1.0, 1.0]),
    "zero": np.zeros((4, 4)),
    "last-row-translation": np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0, 0, 1]]),
    "last-row-scale": np.diag([1.0, 1.0, 1.0, 2.0]),
}


@pytest.mark.parametrize("matrix", list(NON_RIGID.values()), ids=list(NON_RIGID))
@pytest.mark.parametrize(
    ("name", "arg"),
    [
        ("transform_points", "transform"),
        ("matrix_to_pose", "transform"),
        ("invert_transform", "transform"),
        ("obstacle_features", "base_transform"),
    ],
)
def test_non_rigid_transform_is_rejected(name: str, arg: str, matrix: np.ndarray) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: matrix})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize("matrix", list(NON_RIGID.values()), ids=list(NON_RIGID))
def test_non_rigid_transform_in_batch_is_rejected(matrix: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"base_transforms\[1\]"):
        call("obstacle_features_batch", base_transforms=np.stack([EYE, matrix]))


def test_last_row_message() -> None:
    with pytest.raises(ValueError, match="last row"):
        g.transform_points(NON_RIGID["last-row-scale"], P)
    with pytest.raises(ValueError, match="det"):
        g.invert_transform(NON_RIGID["mirror"])


@pytest.mark.parametrize(
    "quaternion", [[0.0, 0.0, 0.0, 0.0], [1e-14, 0.0, 0.0, 0.0]], ids=["zero", "tiny"]
)
def test_zero_quaternion_is_rejected(quaternion: list[float]) -> None:
    with pytest.raises(ValueError, match=r"^quaternion must have a non-zero norm"):
        g.pose_to_matrix([0.0, 0.0, 0.0], quaternion)


@pytest.mark.parametrize(
    "quaternion", [[0.0, 0.0, 0.0, 0.0], [1e-14, 0.0, 0.0, 0.0]], ids=["zero", "tiny"]
)
def test_zero_base_orientation_is_rejected(quaternion: list[float]) -> None:
    with pytest.raises(ValueError) as info:
        g.world_to_base(P, [0.0, 0.0, 0.0], quaternion)
    assert names_argument(str(info.value), "base_orientation"), str(info.value)


BAD_DTYPES = {
    "str": lambda shape: np.full(shape, "a"),
    "complex": lambda shape: np.ones(shape, dtype=np.complex128),
    "bool": lambda shape: np.ones(shape, dtype=bool),
    "object": lambda shape: np.full(shape, None, dtype=object),
    "datetime": lambda shape: np.zeros(shape, dtype="datetime64[s]"),
    "longdouble": lambda shape: np.ones(shape, dtype=np.longdouble),
}

FLOAT_ARRAY_ARGS = [
    ("dbscan", "points"),
    ("sample_link", "start"),
    ("sample_links", "ends"),
    ("nearest_points", "cloud"),
    ("nearest_points", "queries"),
    ("nearest_points_per_cluster", "cloud"),
    ("point_segment_distance", "points"),
    ("point_capsule_distance", "b"),
    ("transform_points", "transform"),
    ("transform_points", "points"),
    ("pose_to_matrix", "quaternion"),
    ("matrix_to_pose", "transform"),
    ("invert_transform", "transform"),
    ("world_to_base", "points"),
    ("piecewise_reward", "joint_distances"),
    ("piecewise_reward_batch", "d_goal"),
    ("obstacle_features", "joints"),
    ("obstacle_features", "cloud"),
    ("obstacle_features", "mate_links"),
    ("obstacle_features_batch", "base_transforms"),
    ("obstacle_features_batch", "cloud"),
]

if np.dtype(np.longdouble).itemsize <= 8:  # where long double is double, it is valid
    del BAD_DTYPES["longdouble"]


@pytest.mark.parametrize("kind", list(BAD_DTYPES))
@pytest.mark.parametrize(("name", "arg"), FLOAT_ARRAY_ARGS)
def test_wrong_dtype_names_the_argument(name: str, arg: str, kind: str) -> None:
    shape = np.shape(GOOD[name][arg])
    with pytest.raises(ValueError) as info:
        call(name, **{arg: BAD_DTYPES[kind](shape)})
    assert names_argument(str(info.value), arg), str(info.value)


@pytest.mark.parametrize(("name", "arg"), FLOAT_ARRAY_ARGS[:6])
def test_ragged_list_names_the_argument(name: str, arg: str) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: [[0.0, 0.0, 0.0], [0.0, 0.0]]})
    assert names_argument(str(info.value), arg), str(info.value)


INT_ARRAY_ARGS = [
    ("nearest_points_per_cluster", "labels"),
    ("obstacle_features", "labels"),
    ("obstacle_features_batch", "labels"),
    ("obstacle_features_batch", "offsets"),
]


@pytest.mark.parametrize(
    "convert",
    [
        pytest.param(lambda a: a.astype(np.float64), id="float"),
        pytest.param(lambda a: a.astype(str), id="str"),
        pytest.param(lambda a: a.astype(np.complex128), id="complex"),
        pytest.param(lambda a: a.astype(object), id="object"),
    ],
)
@pytest.mark.parametrize(("name", "arg"), INT_ARRAY_ARGS)
def test_non_integer_labels_and_offsets(name: str, arg: str, convert) -> None:
    with pytest.raises(ValueError) as info:
        call(name, **{arg: convert(np.asarray(GOOD[name][arg]))})
    assert names_argument(str(info.value), arg), str(info.value)


BAD_LABELS = {
    "gap": np.array([0, 0, 2, 2, -1]),
    "no-zero": np.array([1, 1, 1, 1, -1]),
    "below-minus-one": np.array([0, 0, -2, 1, -1]),
    "very-negative": np.array([0, 0, 1, 1, -(2**40)]),
}


@pytest.mark.parametrize("labels", list(BAD_LABELS.values()), ids=list(BAD_LABELS))
@pytest.mark.parametrize("name", ["nearest_points_per_cluster", "obstacle_features"])
def test_bad_labels(name: str, labels: np.ndarray) -> None:
    with pytest.raises(ValueError) as info:
        call(name, labels=labels)
    assert names_argument(str(info.value), "labels"), str(info.value)


@pytest.mark.parametrize("labels", list(BAD_LABELS.values()), ids=list(BAD_LABELS))
def test_bad_labels_in_batch(labels: np.ndarray) -> None:
    with pytest.raises(ValueError, match="labels"):
        call("obstacle_features_batch", labels=labels, offsets=[0, 5, 5])


def test_gap_message() -> None:
    with pytest.raises(ValueError, match="cluster 1 has no points"):
        g.nearest_points_per_cluster(P, [0, 0, 2, 2, -1], JOINTS)


@pytest.mark.parametrize(
    "offsets",
    [
        pytest.param([0, 4, 3], id="decreasing"),
        pytest.param([1, 2, 5], id="not-from-zero"),
        pytest.param([0, 2, 4], id="short-of-cloud"),
        pytest.param([0, 2, 6], id="past-cloud"),
        pytest.param([0, -1, 5], id="negative"),
        pytest.param([0, 7, 5], id="overshoot"),
    ],
)
def test_bad_offsets(offsets: list[int]) -> None:
    with pytest.raises(ValueError, match="offsets must rise"):
        call("obstacle_features_batch", offsets=np.array(offsets))


def test_offsets_as_uint64_wrapping_negative() -> None:
    offsets = np.array([0, 2**64 - 1, 5], dtype=np.uint64)
    with pytest.raises(ValueError, match="offsets"):
        call("obstacle_features_batch", offsets=offsets)


def test_empty_cloud_has_no_nearest_point() -> None:
    with pytest.raises(ValueError, match="cloud must hold at least one point"):
        g.nearest_points(np.zeros((0, 3)), JOINTS)


def test_eps_too_small_for_extent() -> None:
    with pytest.raises(ValueError, match=r"^eps"):
        g.dbscan([[0.0, 0.0, 0.0], [1e100, 0.0, 0.0]], 1e-90, 1)


# Inputs whose processing could allocate absurd amounts of memory: run in a child process,
# so an abort (which no exception handler sees) fails the test instead of the test run.
ISOLATED: list[tuple[str, str, str]] = [
    ("labels-huge-id", "g.nearest_points_per_cluster(P, [0, 0, 2**62, 1, -1], J)", "labels"),
    ("labels-max-id", "g.nearest_points_per_cluster(P, [0, 0, 2**63 - 1, 1, -1], J)", "labels"),
    (
        "features-labels-huge-id",
        "g.obstacle_features(J, np.eye(4), P, [0, 0, 2**62, 1, -1], np.zeros((0, 1, 3)))",
        "labels",
    ),
    (
        "batch-labels-huge-id",
        "g.obstacle_features_batch(np.stack([J, J]), np.stack([np.eye(4)] * 2), P,"
        " [0, 0, 0, 2**62, -1], [0, 2, 5], np.zeros((2, 0, 1, 3)))",
        "labels",
    ),
    ("sample-link-huge-n", "g.sample_link([0, 0, 0], [1, 1, 1], 2**55)", "n"),
    ("sample-link-overflowing-n", "g.sample_link([0, 0, 0], [1, 1, 1], 2**61)", "n"),
    ("sample-links-overflowing-n", "g.sample_links(np.zeros((2, 3)), np.ones((2, 3)), 2**61)", "n"),
]


def run_isolated(statement: str) -> subprocess.CompletedProcess[str]:
    program = textwrap.dedent(
        f"""
        import numpy as np
        from mldenv import geometry as g
        P = np.array({P.tolist()!r})
        J = np.array({JOINTS.tolist()!r})
        try:
            {statement}
        except (ValueError, MemoryError) as e:
            print("RAISED", type(e).__name__, e)
        else:
            print("RETURNED")
        """
    )
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    return subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120, env=env
    )


@pytest.mark.parametrize(
    ("statement", "arg"), [c[1:] for c in ISOLATED], ids=[c[0] for c in ISOLATED]
)
def test_absurd_sizes_raise_instead_of_crashing(statement: str, arg: str) -> None:
    result = run_isolated(statement)
    detail = f"rc={result.returncode}\nstdout={result.stdout}\nstderr={result.stderr[-2000:]}"
    assert result.returncode == 0, detail
    assert result.stdout.startswith("RAISED"), detail
    if "ValueError" in result.stdout:
        assert names_argument(result.stdout, arg), detail


def test_isolation_harness_reports_a_value_error() -> None:
    # The harness itself: a plain bad call comes back as a ValueError line.
    result = run_isolated("g.dbscan(P, -1.0, 2)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("RAISED ValueError eps"), result.stdout
