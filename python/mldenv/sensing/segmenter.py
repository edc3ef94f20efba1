"""A trained segmenter as the ``pointnet`` obstacle source uses it: the saved model's
format (``model.pt``: the network's constructor arguments and weights), loading it, the
per-frame :class:`Segmenter` with its BatchNorms folded for speed, and the PointNet that
ships inside the package. Training it lives in :mod:`mldenv.perception.training`."""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm

__all__ = [
    "MODEL_FORMAT",
    "Segmenter",
    "load_segmenter",
    "save_segmenter",
    "shipped_segmenter",
]

#: The version of ``model.pt``'s layout.
MODEL_FORMAT = 1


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


def save_segmenter(model: PointNetSeg, path: str | os.PathLike[str]) -> None:
    """Writes ``model`` as a ``model.pt`` that :func:`load_segmenter` reads."""
    save_atomic(
        {"format": MODEL_FORMAT, "kwargs": model.kwargs, "state_dict": model.state_dict()},
        Path(path),
    )


def load_segmenter(path: str | os.PathLike[str]) -> PointNetSeg:
    """The network saved in ``model.pt`` by :func:`save_segmenter`, in eval mode."""
    data = load_checkpoint(path)
    if data.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: not a segmenter model (format {data.get('format')!r})")
    model = PointNetSeg(**data["kwargs"])
    model.load_state_dict(data["state_dict"])
    return model.eval()


def shipped_segmenter() -> Path:
    """The shipped PointNet of the ``pointnet`` obstacle source (``TRAINED.md`` beside it
    gives the command that reproduces it)."""
    path = Path(str(files("mldenv") / "assets" / "perception" / "pointnet.pt"))
    if not path.is_file():
        raise FileNotFoundError(f"this install ships no PointNet ({path})")
    return path


class Segmenter:
    """A trained segmenter for one cloud at a time (the environment's per-frame use), its
    BatchNorms folded for speed (:func:`~mldenv.sensing.pointnet.fold_batchnorm`).

    Args:
        model_path: a ``model.pt`` written by :func:`save_segmenter`.
        threads: torch's CPU threads (process-wide) from now on; None leaves them.
    """

    def __init__(self, model_path: str | os.PathLike[str], threads: int | None = None) -> None:
        if threads is not None:
            if threads < 1:
                raise ValueError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(threads)
        self.model = fold_batchnorm(load_segmenter(model_path))

    def labels(self, points: npt.NDArray[np.floating[Any]]) -> npt.NDArray[np.int64]:
        """Each point's class (:data:`mldenv.sensing.labels.CLASSES`).

        Args:
            points: (N, 3) floating-point, metres, world frame.

        Returns:
            (N,) int64 labels.
        """
        if not isinstance(points, np.ndarray) or points.ndim != 2:
            shape = points.shape if isinstance(points, np.ndarray) else type(points).__name__
            raise ValueError(f"points must have shape (N, 3), got {shape}")
        return self.model.predict(points)
