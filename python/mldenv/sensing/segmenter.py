"""A trained segmenter as the ``pointnet`` obstacle source uses it: what it reads of each
point, the saved model's format (``model.pt``), loading it, the per-frame
:class:`Segmenter` with its BatchNorms folded for speed, and the PointNet that ships inside
the package. Training it lives in :mod:`mldenv.perception.training`.

A segmenter reads one of :data:`INPUTS` per point:

- ``"xyz"``: the coordinates alone (the paper's PointNet);
- ``"arms"``: the coordinates and each point's signed distance to each arm's surface at
  the cloud's joint angles (the arms' channels of a :class:`mldenv.geometry.CellField`,
  clipped to :data:`DISTANCE_RANGE`): the arms' geometry is known at every frame, and a
  vanilla PointNet, without local context, takes a person standing against an arm (or
  an arm reaching down where people stand) for the other over whole body parts;
- ``"cell"``: the same and the distances to the cell's fixed bodies (the table, the
  boxes, the stands: every channel of the field): a person's legs beside a box are
  otherwise taken for the box, and the box for a person, as the arms were.

And, either way, an optional *self filter* (after ROS's robot self filter): a point the
network labels human that lies within ``self_filter`` metres of the robot's known
surfaces (the arms', and the stands' where the field has them: ``robot_channels``) is
robot. Only human labels are overruled: an arm point taken for a person is a phantom
obstacle inside the arm's own safety spheres, while the bolt or nut a gripper holds (an
item) lies inside the gripper's capsule and the table is touched by arms reaching down.
"""

from __future__ import annotations

import operator
import os
from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch

from mldenv.geometry import CellField
from mldenv.sensing.labels import HUMAN, ROBOT
from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm

__all__ = [
    "DISTANCE_RANGE",
    "INPUTS",
    "MODEL_FORMAT",
    "SavedSegmenter",
    "Segmenter",
    "apply_self_filter",
    "input_channels",
    "load_segmenter",
    "point_features",
    "save_segmenter",
    "shipped_segmenter",
    "shipped_table_segmenter",
]

#: The version of ``model.pt``'s layout (1: the network alone, reading coordinates).
MODEL_FORMAT = 2
#: What a segmenter may read of each point (see the module docstring).
INPUTS = ("xyz", "arms", "cell")
#: The distances' range as the network reads them, metres: deeper inside a body tells
#: nothing more than inside it, and beyond a metre the distance tells nothing more.
DISTANCE_RANGE = (-0.1, 1.0)


def check_inputs(inputs: str) -> str:
    if inputs not in INPUTS:
        raise ValueError(f"inputs must be one of {INPUTS}, got {inputs!r}")
    return inputs


def input_channels(inputs: str, field: CellField) -> int:
    """How many of ``field``'s distances ``inputs`` reads."""
    return {"xyz": 0, "arms": field.arms, "cell": field.channels}[check_inputs(inputs)]


def check_self_filter(self_filter: float | None) -> None:
    """Raises ``ValueError`` unless ``self_filter`` is None or a finite margin >= 0."""
    if self_filter is not None and not (np.isfinite(self_filter) and self_filter >= 0):
        raise ValueError(f"self_filter must be finite and >= 0 or None, got {self_filter}")


def point_features(
    points: npt.NDArray[np.floating[Any]],
    distances: npt.NDArray[np.floating[Any]] | None,
    channels: int,
) -> npt.NDArray[np.float32]:
    """What the network reads: (..., N, 3 + channels) float32 from (..., N, 3) points and
    the first ``channels`` of their distances (..., N, C) to the cell's bodies
    (:class:`CellField`; see :func:`input_channels`)."""
    xyz = np.asarray(points, dtype=np.float32)
    if channels == 0:
        return np.ascontiguousarray(xyz)
    if distances is None:
        raise ValueError("the inputs need the points' distances to the cell's bodies")
    clipped = np.clip(distances[..., :channels], *DISTANCE_RANGE).astype(np.float32)
    return np.ascontiguousarray(np.concatenate([xyz, clipped], axis=-1))


def apply_self_filter(
    labels: npt.NDArray[np.int64], robot_distances: npt.NDArray[np.floating[Any]], margin: float
) -> npt.NDArray[np.int64]:
    """``labels`` with every point labelled human within ``margin`` metres of the robot's
    surface (its least distance over the robot's bodies, ``robot_distances`` (..., N, R))
    labelled robot, in place."""
    labels[(labels == HUMAN) & (robot_distances.min(axis=-1) <= margin)] = ROBOT
    return labels


def save_atomic(obj: dict[str, Any], path: Path) -> None:
    """``torch.save`` to a temporary file renamed into place: a run killed while writing
    leaves the previous file whole."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A file written by :func:`save_atomic`, tensors on the CPU, nothing but tensors and
    plain data unpickled."""
    data: dict[str, Any] = torch.load(Path(path), map_location="cpu", weights_only=True)
    return data


class SavedSegmenter(NamedTuple):
    """A ``model.pt`` as :func:`load_segmenter` reads it."""

    model: PointNetSeg
    """The network, in eval mode."""
    inputs: str
    """What it reads of each point (:data:`INPUTS`)."""
    self_filter: float | None
    """The self filter's margin it was trained to run with, metres (None: none)."""


def save_segmenter(
    model: PointNetSeg,
    path: str | os.PathLike[str],
    inputs: str = "xyz",
    self_filter: float | None = None,
) -> None:
    """Writes ``model`` as a ``model.pt`` that :func:`load_segmenter` reads, with what it
    reads of each point and the self filter it runs with."""
    if (check_inputs(inputs) == "xyz") != (model.in_features == 3):
        raise ValueError(f"inputs {inputs!r} do not fit a network of {model.in_features} inputs")
    check_self_filter(self_filter)
    save_atomic(
        {
            "format": MODEL_FORMAT,
            "kwargs": model.kwargs,
            "state_dict": model.state_dict(),
            "inputs": inputs,
            "self_filter": self_filter,
        },
        Path(path),
    )


def load_segmenter(path: str | os.PathLike[str]) -> SavedSegmenter:
    """The segmenter saved in ``model.pt`` by :func:`save_segmenter` (format 1, the
    network alone, reads as coordinates without a self filter)."""
    data = load_checkpoint(path)
    if data.get("format") not in (1, MODEL_FORMAT):
        raise ValueError(f"{path}: not a segmenter model (format {data.get('format')!r})")
    model = PointNetSeg(**data["kwargs"])
    model.load_state_dict(data["state_dict"])
    return SavedSegmenter(model.eval(), data.get("inputs", "xyz"), data.get("self_filter", None))


def shipped_segmenter() -> Path:
    """The shipped segmenter of the ``pointnet`` obstacle source (``TRAINED.md`` beside it
    gives the command that reproduces it)."""
    path = Path(str(files("mldenv") / "assets" / "perception" / "pointnet.pt"))
    if not path.is_file():
        raise FileNotFoundError(f"this install ships no PointNet ({path})")
    return path


def shipped_table_segmenter() -> Path:
    """The shipped segmenter of the camera over the table (the ``pointnet`` source's items
    in a shift: :mod:`mldenv.world.itemsight`; ``TRAINED.md`` beside it gives the command
    that reproduces it)."""
    path = Path(str(files("mldenv") / "assets" / "perception" / "table" / "model.pt"))
    if not path.is_file():
        raise FileNotFoundError(f"this install ships no table segmenter ({path})")
    return path


def _robot_channels(channels: Sequence[int] | None, field: CellField | None) -> list[int]:
    """The self filter's channels of ``field``, checked: a non-empty list of integers in
    range (None: the arms')."""
    if field is None:
        return []
    if channels is None:
        return list(range(field.arms))
    out = [operator.index(c) for c in channels]
    if not out or not all(0 <= c < field.channels for c in out):
        raise ValueError(
            f"robot_channels must be a non-empty list in [0, {field.channels}), got {out}"
        )
    return out


#: ``self_filter``'s default: the margin the model was saved with.
FROM_MODEL = "model"


class Segmenter:
    """A trained segmenter (its BatchNorms folded for speed,
    :func:`~mldenv.sensing.pointnet.fold_batchnorm`) with what it reads of each point and
    its self filter: the environment's per-frame labeller, and the evaluation's.

    Args:
        model_path: a ``model.pt`` written by :func:`save_segmenter`.
        threads: torch's CPU threads (process-wide) from now on; None leaves them.
        field: the cell's bodies (:class:`CellField`), needed by a model that reads them or
            a self filter.
        self_filter: the self filter's margin, metres; None: no filter; ``"model"``: the
            one the model was saved with.
        robot_channels: which of ``field``'s distances are to the robot's bodies (what
            the self filter measures); None: the arms'. The cell's arms and stands are
            :data:`mldenv.world.cellfield.ROBOT_CHANNELS`, what the environments, the
            evaluation and the shipped figures use.
    """

    def __init__(
        self,
        model_path: str | os.PathLike[str],
        threads: int | None = None,
        field: CellField | None = None,
        self_filter: float | str | None = FROM_MODEL,
        robot_channels: Sequence[int] | None = None,
    ) -> None:
        if threads is not None:
            if threads < 1:
                raise ValueError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(threads)
        saved = load_segmenter(model_path)
        self.inputs = saved.inputs
        if isinstance(self_filter, str):
            if self_filter != FROM_MODEL:
                raise ValueError(
                    f"self_filter must be a margin, None or 'model', got {self_filter!r}"
                )
            self_filter = saved.self_filter
        check_self_filter(self_filter)
        self.self_filter: float | None = self_filter
        if field is None and (self.inputs != "xyz" or self_filter is not None):
            raise ValueError(
                f"{model_path} needs the distances to the cell's bodies (inputs "
                f"{self.inputs!r}, self filter {self_filter}): give field, the cell's CellField"
            )
        self.channels = 0 if field is None else input_channels(self.inputs, field)
        if 3 + self.channels != saved.model.in_features:
            raise ValueError(
                f"field gives {self.channels} distances for inputs {self.inputs!r}; "
                f"{model_path} was trained on {saved.model.in_features - 3}"
            )
        self.field = field
        self.robot_channels = _robot_channels(robot_channels, field)
        self.model = fold_batchnorm(saved.model)

    @property
    def reads_arms(self) -> bool:
        """Whether :meth:`labels` needs the arms' joint angles."""
        return self.inputs != "xyz" or self.self_filter is not None

    def labels(
        self,
        points: npt.NDArray[np.floating[Any]],
        joints: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.int64]:
        """Each point's class (:data:`mldenv.sensing.labels.CLASSES`).

        Args:
            points: (N, 3) floating-point, metres, world frame; or (B, N, 3).
            joints: (A, D) the arms' joint angles at the capture, rad (or (B, A, D));
                needed when :attr:`reads_arms`.

        Returns:
            (N,) int64 labels (or (B, N)).
        """
        if not isinstance(points, np.ndarray) or points.ndim not in (2, 3) or points.shape[-1] != 3:
            shape = points.shape if isinstance(points, np.ndarray) else type(points).__name__
            raise ValueError(f"points must have shape (N, 3) or (B, N, 3), got {shape}")
        distances = None
        if self.reads_arms:
            if joints is None or self.field is None:
                raise ValueError(
                    f"joints must be given: this segmenter needs the arms' joint angles "
                    f"(inputs {self.inputs!r}, self filter {self.self_filter})"
                )
            distances = self.field.distances(joints, points)
        labels = self.model.predict(point_features(points, distances, self.channels))
        if self.self_filter is not None and distances is not None:
            apply_self_filter(labels, distances[..., self.robot_channels], self.self_filter)
        return labels
