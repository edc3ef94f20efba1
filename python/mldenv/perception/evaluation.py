"""Evaluating a trained segmenter on a dataset (per-point accuracy, per-class IoU, the
confusion matrix), labelled as the ``pointnet`` obstacle source labels frames, and the
accuracy-per-epoch plot of its training run (the paper's Fig. 5)."""

from __future__ import annotations

import os
from typing import Any

from mldenv.perception.dataset import read_dataset
from mldenv.perception.metrics import accuracy, class_iou, mean_iou, model_confusion
from mldenv.perception.training import read_log
from mldenv.sensing.labels import CLASSES
from mldenv.sensing.pointnet import fold_batchnorm
from mldenv.sensing.segmenter import load_segmenter

__all__ = ["evaluate", "plot_accuracy"]


def evaluate(
    model_path: str | os.PathLike[str], dataset_dir: str | os.PathLike[str], batch_size: int = 8
) -> dict[str, Any]:
    """A trained segmenter's metrics on a dataset, its points labelled as
    :class:`~mldenv.sensing.segmenter.Segmenter` labels them.

    Returns:
        ``accuracy``, ``iou`` (per class name; NaN for a class absent from both truth and
        prediction), ``miou``, ``clouds``, ``points`` and the ``confusion`` matrix (rows:
        true class, columns: predicted).
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    model = fold_batchnorm(load_segmenter(model_path))
    points, labels = read_dataset(dataset_dir)
    cm = model_confusion(model, points, labels, batch_size)
    iou = class_iou(cm)
    return {
        "accuracy": accuracy(cm),
        "iou": {name: float(v) for name, v in zip(CLASSES, iou, strict=True)},
        "miou": mean_iou(cm),
        "clouds": int(labels.shape[0]),
        "points": int(labels.size),
        "confusion": cm.tolist(),
    }


def plot_accuracy(log_csv: str | os.PathLike[str], png_path: str | os.PathLike[str]) -> None:
    """Training and validation accuracy per epoch of a run (as the paper's Fig. 5)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = read_log(log_csv)
    epochs = [r["epoch"] for r in rows]
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(epochs, [r["train_accuracy"] for r in rows], marker=".", label="training")
    ax.plot(epochs, [r["val_accuracy"] for r in rows], marker=".", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("per-point accuracy")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
