"""Evaluating a trained segmenter on a dataset (per-point accuracy, per-class IoU, how
often arm and person points are taken for each other, the confusion matrix), labelled as
the ``pointnet`` obstacle source labels frames, and the accuracy-per-epoch plot of its
training run (the paper's Fig. 5); several segmenters on several datasets in one run."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from mldenv.perception.dataset import read_dataset
from mldenv.perception.generation import default_cell_field
from mldenv.perception.metrics import (
    accuracy,
    class_iou,
    confusion_matrix,
    mean_iou,
    mistaken_share,
)
from mldenv.perception.training import read_log
from mldenv.sensing.labels import CLASSES, HUMAN, NUM_CLASSES, ROBOT
from mldenv.sensing.segmenter import FROM_MODEL, Segmenter
from mldenv.world.cellfield import ROBOT_CHANNELS

__all__ = ["compare", "comparison_table", "evaluate", "plot_accuracy"]


def evaluate(
    model_path: str | os.PathLike[str],
    dataset_dir: str | os.PathLike[str],
    batch_size: int = 8,
    self_filter: float | str | None = FROM_MODEL,
) -> dict[str, Any]:
    """A trained segmenter's metrics on a dataset, its points labelled as
    :class:`~mldenv.sensing.segmenter.Segmenter` labels them.

    Args:
        model_path: the ``model.pt``.
        dataset_dir: the dataset (with joint angles, for a segmenter that reads the arms).
        batch_size: clouds per forward pass.
        self_filter: as :class:`~mldenv.sensing.segmenter.Segmenter`'s (the model's own
            by default; a margin runs one with a model saved without).

    Returns:
        ``accuracy``, ``iou`` (per class name; NaN for a class absent from both truth and
        prediction), ``miou``, ``robot_as_human`` (the share of robot points labelled
        human), ``human_as_robot`` (of human points labelled robot), ``self_filter``,
        ``inputs``, ``clouds``, ``points`` and the ``confusion`` matrix (rows: true class,
        columns: predicted).
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    data = read_dataset(dataset_dir)
    segmenter = Segmenter(
        model_path,
        field=default_cell_field(),
        self_filter=self_filter,
        robot_channels=ROBOT_CHANNELS,
    )
    if segmenter.reads_arms and data.joints is None:
        raise ValueError(
            f"{dataset_dir} carries no joint angles (a format-1 dataset): {model_path} needs "
            f"them (inputs {segmenter.inputs!r}, self filter {segmenter.self_filter}); write "
            "the dataset again with `mldenv dataset`"
        )
    cm = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    for i in range(0, len(data.points), batch_size):
        joints = None if data.joints is None else data.joints[i : i + batch_size]
        pred = segmenter.labels(data.points[i : i + batch_size], joints)
        cm += confusion_matrix(pred, data.labels[i : i + batch_size], NUM_CLASSES)
    iou = class_iou(cm)
    return {
        "accuracy": accuracy(cm),
        "iou": {name: float(v) for name, v in zip(CLASSES, iou, strict=True)},
        "miou": mean_iou(cm),
        "robot_as_human": mistaken_share(cm, ROBOT, HUMAN),
        "human_as_robot": mistaken_share(cm, HUMAN, ROBOT),
        "inputs": segmenter.inputs,
        "self_filter": segmenter.self_filter,
        "clouds": int(data.labels.shape[0]),
        "points": int(data.labels.size),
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


def compare(
    models: Sequence[tuple[str, str | os.PathLike[str], float | str | None]],
    datasets: Sequence[tuple[str, str | os.PathLike[str]]],
    batch_size: int = 8,
) -> dict[str, dict[str, dict[str, Any]]]:
    """:func:`evaluate` of every model on every dataset, in one run: ``models`` are
    (name, ``model.pt``, self filter) and ``datasets`` (name, directory). Returns the
    metrics by model name, then dataset name."""
    names = [n for n, *_ in models] + [n for n, _ in datasets]
    if not models or not datasets:
        raise ValueError("models and datasets must each name at least one")
    if len({n for n, *_ in models}) < len(models) or len({n for n, _ in datasets}) < len(datasets):
        raise ValueError(f"names must differ within models and within datasets, got {names}")
    return {
        name: {d: evaluate(path, where, batch_size, self_filter) for d, where in datasets}
        for name, path, self_filter in models
    }


def comparison_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """:func:`compare`'s results as a Markdown table: a row per model and dataset."""
    lines = [
        "| segmenter | dataset | accuracy | human IoU | robot IoU | robot as human | "
        "human as robot |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, per in results.items():
        for dataset, r in per.items():
            lines.append(
                f"| {name} | {dataset} | {r['accuracy']:.4f} | {r['iou']['human']:.4f} | "
                f"{r['iou']['robot']:.4f} | {100 * r['robot_as_human']:.3f}% | "
                f"{100 * r['human_as_robot']:.3f}% |"
            )
    return "\n".join(lines)
