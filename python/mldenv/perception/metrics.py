"""Segmentation metrics from a confusion matrix: per-point accuracy, per-class IoU and
their mean, as the paper reports them, and a segmenter's confusion matrix on clouds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.sensing.labels import NUM_CLASSES
from mldenv.sensing.pointnet import PointNetSeg

__all__ = [
    "accuracy",
    "class_iou",
    "confusion_matrix",
    "mean_iou",
    "mistaken_share",
    "model_confusion",
    "predict_clouds",
]


def confusion_matrix(
    pred: npt.ArrayLike, true: npt.ArrayLike, num_classes: int
) -> npt.NDArray[np.int64]:
    """Counts of points per (true class, predicted class): row ``i`` column ``j`` counts
    points of class ``i`` labelled ``j`` (scikit-learn's convention).

    Args:
        pred, true: integer labels in [0, num_classes), of one shape.
        num_classes: the matrix's size.
    """
    if num_classes < 1:
        raise ValueError(f"num_classes must be >= 1, got {num_classes}")
    p, t = np.asarray(pred), np.asarray(true)
    if p.shape != t.shape:
        raise ValueError(f"pred must have the shape of true {t.shape}, got {p.shape}")
    for name, a in (("pred", p), ("true", t)):
        if not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name} must hold integer labels, got dtype {a.dtype}")
        if a.size and (a.min() < 0 or a.max() >= num_classes):
            raise ValueError(f"{name} must lie in [0, {num_classes}), got {a.min()}..{a.max()}")
    flat = t.ravel().astype(np.int64) * num_classes + p.ravel().astype(np.int64)
    counts = np.bincount(flat, minlength=num_classes * num_classes)
    return counts.reshape(num_classes, num_classes).astype(np.int64)


def _check_confusion(cm: npt.NDArray[np.integer[Any]]) -> None:
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1]:
        raise ValueError(f"cm must be a square matrix, got shape {cm.shape}")


def accuracy(cm: npt.NDArray[np.integer[Any]]) -> float:
    """The fraction of points labelled correctly (NaN for no points)."""
    _check_confusion(cm)
    total = int(cm.sum())
    return float(np.trace(cm)) / total if total else math.nan


def class_iou(cm: npt.NDArray[np.integer[Any]]) -> npt.NDArray[np.float64]:
    """Per-class intersection over union ``TP / (TP + FP + FN)``; NaN for a class that is
    neither in the truth nor in the prediction (it has no IoU, rather than 0 or 1)."""
    _check_confusion(cm)
    tp = np.diag(cm).astype(np.float64)
    union = cm.sum(axis=0) + cm.sum(axis=1) - tp
    out = np.full(cm.shape[0], np.nan)
    np.divide(tp, union, out=out, where=union > 0)
    return out


def mistaken_share(cm: npt.NDArray[np.integer[Any]], true: int, pred: int) -> float:
    """The share of class ``true``'s points labelled ``pred`` (NaN when the class has no
    points)."""
    _check_confusion(cm)
    total = int(cm[true].sum())
    return float(cm[true, pred]) / total if total else math.nan


def mean_iou(cm: npt.NDArray[np.integer[Any]]) -> float:
    """The mean of :func:`class_iou` over the classes that have one (NaN if none has)."""
    iou = class_iou(cm)
    present = iou[~np.isnan(iou)]
    return float(present.mean()) if present.size else math.nan


def predict_clouds(
    model: PointNetSeg, points: npt.NDArray[np.float32], batch_size: int
) -> npt.NDArray[np.int64]:
    """Every point's label from ``model``, ``batch_size`` clouds at a time: (M, N) from
    (M, N, C) clouds."""
    return np.concatenate(
        [model.predict(points[i : i + batch_size]) for i in range(0, len(points), batch_size)]
    )


def model_confusion(
    model: PointNetSeg,
    points: npt.NDArray[np.float32],
    labels: npt.NDArray[np.uint8],
    batch_size: int,
) -> npt.NDArray[np.int64]:
    """The confusion matrix of ``model``'s labels of ``points`` (M, N, C) against
    ``labels`` (M, N)."""
    if not len(points):
        return np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    return confusion_matrix(predict_clouds(model, points, batch_size), labels, NUM_CLASSES)
