"""Training the point-cloud segmenter (:class:`~mldenv.sensing.pointnet.PointNetSeg`) on
annotated datasets (:mod:`mldenv.perception.dataset`).

A run directory holds:

- ``checkpoint.pt``: model, optimiser, learning-rate schedule, finished epochs, random
  states and config, rewritten atomically after every epoch, so ``resume`` goes on from
  the last finished epoch;
- ``log.csv``: one row per finished epoch (losses, accuracies, IoUs, seconds), cut back to
  the checkpoint on resume so no epoch is lost or repeated;
- ``tensorboard/``: the same scalars per epoch (the events after the checkpoint are
  purged on resume);
- ``model.pt``: the final weights and the network's constructor arguments
  (:func:`~mldenv.sensing.segmenter.save_segmenter`), which
  :func:`~mldenv.sensing.segmenter.load_segmenter` and
  :class:`~mldenv.sensing.segmenter.Segmenter` read.

What the network reads of each point (``inputs``: the coordinates, or also their
distances to the arms at each cloud's joint angles and to the fixed bodies) is computed
once per cloud before the first epoch (:func:`~mldenv.sensing.segmenter.point_features`);
the self filter the model is saved with is applied by its users
(:class:`~mldenv.sensing.segmenter.Segmenter`), not in the per-epoch validation, which
scores the network alone.

A seeded run is deterministic on the CPU for a fixed ``torch_threads``; an interrupted and
resumed run ends with the same weights as one that ran through.
"""

from __future__ import annotations

import csv
import inspect
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from mldenv.geometry import CellField
from mldenv.perception.dataset import Dataset, read_dataset
from mldenv.perception.generation import default_cell_field
from mldenv.perception.metrics import accuracy, class_iou, mean_iou, model_confusion
from mldenv.records import Options
from mldenv.sensing.labels import HUMAN, NUM_CLASSES
from mldenv.sensing.pointnet import PointNetSeg
from mldenv.sensing.segmenter import (
    check_inputs,
    check_self_filter,
    input_channels,
    load_checkpoint,
    point_features,
    save_atomic,
    save_segmenter,
)

__all__ = [
    "LOG_FIELDS",
    "SegTrainConfig",
    "checkpoint_config",
    "read_log",
    "recalibrate_batchnorm",
    "train",
]

CHECKPOINT = "checkpoint.pt"
MODEL = "model.pt"
LOG = "log.csv"
TENSORBOARD = "tensorboard"
LOG_FIELDS = (
    "epoch",
    "train_loss",
    "train_accuracy",
    "val_accuracy",
    "val_miou",
    "human_iou",
    "seconds",
)
#: PointNetSeg arguments that have their own config fields.
_OWN_MODEL_FIELDS = (
    "num_classes",
    "in_features",
    "input_transform",
    "feature_transform",
    "dropout",
)
#: Config fields a resumed run may change: neither alters what is computed (more threads
#: may change the low bits of float sums, not the training).
_RESUMABLE_CHANGES = ("epochs", "torch_threads")


def _model_parameters() -> set[str]:
    return set(inspect.signature(PointNetSeg).parameters)


@dataclass
class SegTrainConfig(Options):
    """Options of a segmentation training run (the paper's values where it gives them)."""

    KIND = "perception options"

    epochs: int = 50
    batch_size: int = 8
    """Clouds per optimiser step (the paper's 8). A last batch of one cloud joins the one
    before it, so BatchNorm always sees more than one cloud."""
    lr: float = 1e-3
    """Adam's learning rate (PointNet's 0.001)."""
    weight_decay: float = 0.0
    lr_step: int = 20
    """Epochs between learning-rate decays (PointNet halves it on a fixed schedule)."""
    lr_gamma: float = 0.5
    seed: int = 0
    num_points: int | None = None
    """Points drawn (without replacement) from each cloud per epoch; None: all of them."""
    input_transform: bool = False
    feature_transform: bool = False
    reg_weight: float = 1e-3
    """Weight of the feature transform's orthogonality loss (the paper's 0.001)."""
    dropout: float = 0.0
    val_fraction: float = 0.1
    """Clouds of the dataset held out for validation, when no ``val_dataset`` is given."""
    val_dataset: str | None = None
    """A separate validation dataset; the training dataset is then used whole."""
    torch_threads: int = 1
    inputs: str = "cell"
    """What the network reads of each point (:data:`~mldenv.sensing.segmenter.INPUTS`):
    ``"cell"`` (the coordinates and the distances to the arms and the fixed bodies),
    ``"arms"`` (to the arms only; both need datasets with joint angles) or ``"xyz"`` (the
    coordinates alone, the paper's PointNet)."""
    self_filter: float | None = 0.02
    """The self filter the model is saved with: points labelled human within this many
    metres of an arm's or a stand's surface are robot (None: no filter). Needs the arms'
    joint angles where the model runs."""
    model: dict[str, Any] = field(default_factory=dict)
    """Further :class:`~mldenv.pointnet.PointNetSeg` arguments (layer widths)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "lr_step", "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        for name in ("weight_decay", "reg_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.lr_gamma <= 1:
            raise ValueError(f"lr_gamma must lie in (0, 1], got {self.lr_gamma}")
        if self.num_points is not None and self.num_points < 1:
            raise ValueError(f"num_points must be >= 1 or None, got {self.num_points}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"val_fraction must lie in [0, 1), got {self.val_fraction}")
        if self.batch_size < 2 and (self.input_transform or self.feature_transform):
            raise ValueError(
                "batch_size must be >= 2 with input_transform or feature_transform "
                f"(the T-Nets' BatchNorm needs two clouds), got {self.batch_size}"
            )
        check_inputs(self.inputs)
        check_self_filter(self.self_filter)
        known = _model_parameters() - set(_OWN_MODEL_FIELDS)
        bad = sorted(set(self.model) - known)
        if bad:
            raise ValueError(f"model holds unknown PointNetSeg arguments {bad}; known: {known}")
        # Lists, as TOML and a saved config give them back: so a resume compares equal.
        self.model = {k: list(v) if isinstance(v, tuple) else v for k, v in self.model.items()}
        if self.val_dataset is not None:
            self.val_dataset = str(self.val_dataset)

    def model_kwargs(self, field: CellField) -> dict[str, Any]:
        """The network's arguments for the cell of ``field``."""
        return {
            **self.model,
            "num_classes": NUM_CLASSES,
            "in_features": 3 + input_channels(self.inputs, field),
            "input_transform": self.input_transform,
            "feature_transform": self.feature_transform,
            "dropout": self.dropout,
        }


def _split(
    m: int, fraction: float, rng: np.random.Generator
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Training and validation cloud indices: ``fraction`` of ``m`` (at least one when
    positive, never all) held out at random."""
    held = 0 if fraction == 0 else min(max(1, round(fraction * m)), m - 1)
    order = rng.permutation(m)
    return np.sort(order[held:]), np.sort(order[:held])


def _batches(order: npt.NDArray[np.intp], size: int) -> list[npt.NDArray[np.intp]]:
    chunks = [order[i : i + size] for i in range(0, len(order), size)]
    if len(chunks) > 1 and len(chunks[-1]) == 1:
        chunks[-2:] = [np.concatenate(chunks[-2:])]
    return chunks


def _sample_points(
    points: npt.NDArray[np.float32],
    labels: npt.NDArray[np.uint8],
    num_points: int | None,
    rng: np.random.Generator,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """``num_points`` points of each cloud, drawn without replacement."""
    if num_points is None:
        return points, labels
    pick = rng.random(labels.shape).argsort(axis=1)[:, :num_points]
    return (
        np.take_along_axis(points, pick[..., None], axis=1),
        np.take_along_axis(labels, pick, axis=1),
    )


def read_log(path: str | os.PathLike[str]) -> list[dict[str, float]]:
    """``log.csv``'s rows, numbers parsed (NaN where a run had no validation set); the
    epoch stays an integer, so a log rewritten on resume reads as it was written."""
    with open(path, newline="") as f:
        return [
            {k: int(float(v)) if k == "epoch" else float(v) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def _write_log(path: Path, rows: Sequence[dict[str, float]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, LOG_FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def _append_log(path: Path, row: dict[str, float]) -> None:
    new = not path.is_file()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, LOG_FIELDS)
        if new:
            writer.writeheader()
        writer.writerow(row)


#: What a checkpoint written before a config field existed was trained with.
_BEFORE_THE_FIELD = {"inputs": "xyz", "self_filter": None}


def _saved_config(state: dict[str, Any]) -> dict[str, Any]:
    return {**_BEFORE_THE_FIELD, **state["config"]}


def checkpoint_config(run_dir: str | os.PathLike[str]) -> SegTrainConfig:
    """The config a run directory's checkpoint was trained with."""
    return SegTrainConfig.from_dict(_saved_config(load_checkpoint(Path(run_dir) / CHECKPOINT)))


def train(
    dataset_dir: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    config: SegTrainConfig,
    resume: bool = False,
    progress: bool = True,
) -> Path:
    """Trains a segmenter on a dataset and writes ``model.pt`` (see the module docstring).

    Args:
        dataset_dir: the training dataset (and validation, unless ``config.val_dataset``).
        run_dir: where the checkpoint, logs and model go.
        config: the run's options; on resume only ``epochs`` and ``torch_threads`` may
            differ from the checkpoint's.
        resume: go on from ``run_dir``'s checkpoint to ``config.epochs``.
        progress: show a progress bar over the epochs.

    Returns:
        The path of ``model.pt``.
    """
    run_dir = Path(run_dir)
    ckpt_path = run_dir / CHECKPOINT
    state: dict[str, Any] | None = None
    if resume:
        if not ckpt_path.is_file():
            raise FileNotFoundError(f"run_dir {run_dir} has no {CHECKPOINT} to resume from")
        state = load_checkpoint(ckpt_path)
        saved = _saved_config(state)
        changed = sorted(
            k
            for k, v in config.to_dict().items()
            if k not in _RESUMABLE_CHANGES and saved.get(k) != v
        )
        if changed:
            raise ValueError(f"config differs from the checkpoint's in {changed}")
    elif ckpt_path.exists():
        raise FileExistsError(f"run_dir {run_dir} holds a run already: resume it or use another")

    dataset = read_dataset(dataset_dir)
    points, labels = _features(config, dataset, dataset_dir), dataset.labels
    if config.num_points is not None and config.num_points > points.shape[1]:
        raise ValueError(
            f"num_points must be at most the dataset's {points.shape[1]} points per cloud, "
            f"got {config.num_points}"
        )
    split_seed, train_seed = np.random.SeedSequence(config.seed).spawn(2)
    if config.val_dataset is not None:
        val = read_dataset(config.val_dataset)
        val_points, val_labels = _features(config, val, config.val_dataset), val.labels
        train_points, train_labels = points, labels
    else:
        tr, va = _split(len(points), config.val_fraction, np.random.default_rng(split_seed))
        train_points, train_labels = points[tr], labels[tr]
        val_points, val_labels = points[va], labels[va]
    if (config.input_transform or config.feature_transform) and len(train_points) < 2:
        raise ValueError("dataset_dir must hold at least two training clouds for the T-Nets")

    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        torch.manual_seed(config.seed)
        rng = np.random.default_rng(train_seed)
        model = PointNetSeg(**config.model_kwargs(default_cell_field()))
        optimizer = torch.optim.Adam(
            model.parameters(), lr=config.lr, weight_decay=config.weight_decay
        )
        scheduler = torch.optim.lr_scheduler.StepLR(optimizer, config.lr_step, config.lr_gamma)
        start = 0
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            scheduler.load_state_dict(state["scheduler"])
            torch.set_rng_state(state["torch_rng"])
            rng.bit_generator.state = state["numpy_rng"]
            start = int(state["epoch"])
            log_path = run_dir / LOG
            _write_log(log_path, read_log(log_path)[:start] if log_path.is_file() else [])
        run_dir.mkdir(parents=True, exist_ok=True)
        _run_epochs(
            model,
            optimizer,
            scheduler,
            rng,
            config,
            (train_points, train_labels),
            (val_points, val_labels),
            run_dir,
            start,
            progress,
        )
        model_path = run_dir / MODEL
        save_segmenter(model, model_path, config.inputs, config.self_filter)
    finally:
        torch.set_num_threads(threads)
    return model_path


def _features(
    config: SegTrainConfig, dataset: Dataset, where: str | os.PathLike[str]
) -> npt.NDArray[np.float32]:
    """(M, N, C) what the network reads of every cloud of ``dataset``."""
    if config.inputs == "xyz":
        return point_features(dataset.points, None, 0)
    if dataset.joints is None:
        raise ValueError(
            f"{where} carries no joint angles (a format-1 dataset): a segmenter that reads "
            "the cell's bodies needs them; write it again with `mldenv dataset`"
        )
    field = default_cell_field()
    distances = field.distances(dataset.joints, dataset.points)
    return point_features(dataset.points, distances, input_channels(config.inputs, field))


def _run_epochs(
    model: PointNetSeg,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    rng: np.random.Generator,
    config: SegTrainConfig,
    train_data: tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]],
    val_data: tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]],
    run_dir: Path,
    start: int,
    progress: bool,
) -> None:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    writer = SummaryWriter(str(run_dir / TENSORBOARD), purge_step=start + 1 if start else None)
    bar = tqdm(
        total=config.epochs, initial=start, unit="epoch", desc="perception", disable=not progress
    )
    try:
        for epoch in range(start + 1, config.epochs + 1):
            t0 = time.perf_counter()
            loss, acc = _train_epoch(model, optimizer, rng, config, *train_data)
            scheduler.step()
            recalibrate_batchnorm(model, train_data[0][::BN_STRIDE], config.batch_size)
            cm = model_confusion(model, *val_data, config.batch_size)
            iou = class_iou(cm)
            row = {
                "epoch": epoch,
                "train_loss": loss,
                "train_accuracy": acc,
                "val_accuracy": accuracy(cm),
                "val_miou": mean_iou(cm),
                "human_iou": float(iou[HUMAN]),
                "seconds": time.perf_counter() - t0,
            }
            # The log row goes first: a crash before the checkpoint only leaves a row that
            # resume cuts off again.
            _append_log(run_dir / LOG, row)
            for name in LOG_FIELDS[1:-1]:
                writer.add_scalar(name, row[name], epoch)
            writer.flush()
            save_atomic(
                {
                    "epoch": epoch,
                    "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "scheduler": scheduler.state_dict(),
                    "torch_rng": torch.get_rng_state(),
                    "numpy_rng": rng.bit_generator.state,
                    "config": config.to_dict(),
                },
                run_dir / CHECKPOINT,
            )
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.3f}", acc=f"{acc:.3f}", val=f"{row['val_accuracy']:.3f}")
    finally:
        bar.close()
        writer.close()


#: Every this many-th training cloud re-estimates the BatchNorm statistics after an epoch.
BN_STRIDE = 4


def recalibrate_batchnorm(
    model: PointNetSeg, points: npt.NDArray[np.float32], batch_size: int
) -> None:
    """Precise BatchNorm (Wu and Johnson 2021): replaces every BatchNorm's running mean and
    variance by their average over ``points`` in batches of ``batch_size``, under the
    current weights, instead of the exponential average that lagged behind training.

    Why: with batches of 8 clouds the running statistics are too noisy for eval mode. In
    a first 50-epoch run, held-out scene accuracy in eval mode swung between 0.39 and 0.87
    from epoch to epoch while the same weights scored 0.93 to 0.96 with batch statistics;
    recalibrated statistics gave 0.96.
    """
    norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        # None: a cumulative average over the batches that follow.
        m.momentum = None
    was_training = model.training
    model.train()
    try:
        with torch.no_grad():
            for batch in _batches(np.arange(len(points)), batch_size):
                model(torch.from_numpy(np.ascontiguousarray(points[batch])))
    finally:
        for m, momentum in zip(norms, momenta, strict=True):
            m.momentum = momentum
        model.train(was_training)


def _train_epoch(
    model: PointNetSeg,
    optimizer: torch.optim.Optimizer,
    rng: np.random.Generator,
    config: SegTrainConfig,
    points: npt.NDArray[np.float32],
    labels: npt.NDArray[np.uint8],
) -> tuple[float, float]:
    """One pass over the training clouds in random order: the mean loss and the accuracy
    over the points seen (as the network labelled them while training)."""
    model.train()
    loss_sum, correct, seen = 0.0, 0, 0
    for idx in _batches(rng.permutation(len(points)), config.batch_size):
        p, lab = _sample_points(points[idx], labels[idx], config.num_points, rng)
        x = torch.from_numpy(np.ascontiguousarray(p))
        y = torch.from_numpy(lab.astype(np.int64))
        logits = model(x)
        loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), y.reshape(-1))
        if config.feature_transform:
            loss = loss + config.reg_weight * model.regularization_loss()
        optimizer.zero_grad(set_to_none=True)
        torch.autograd.backward(loss)  # Tensor.backward has no annotations
        optimizer.step()
        n = y.numel()
        loss_sum += float(loss.detach()) * n
        correct += int((logits.detach().argmax(dim=-1) == y).sum())
        seen += n
    return loss_sum / seen, correct / seen
