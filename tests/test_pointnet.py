"""PointNet segmentation: the network's invariants, the split head layer against the
paper's concatenated one, the transforms and their regulariser, input validation, the
metrics against scikit-learn, and tiny training runs (learning, determinism across a
resume, the log, the CLI)."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import accuracy_score, jaccard_score
from sklearn.metrics import confusion_matrix as sk_confusion_matrix

from mldenv.dataset import write_manifest, write_shard
from mldenv.labels import CLASSES, NUM_CLASSES
from mldenv.pointnet import PointNetSeg, fold_batchnorm, orthogonality_loss
from mldenv.segmentation import (
    LOG_FIELDS,
    Segmenter,
    SegTrainConfig,
    accuracy,
    add_perception_parser,
    class_iou,
    confusion_matrix,
    evaluate,
    load_segmenter,
    mean_iou,
    plot_accuracy,
    read_log,
    recalibrate_batchnorm,
    train,
)

#: Narrow layers: the same architecture at a fraction of the cost.
SMALL: dict[str, Any] = {
    "local_widths": (8, 8),
    "global_widths": (8, 16, 32),
    "head_widths": (32, 16, 8),
    "tnet_point_widths": (8, 16),
    "tnet_fc_widths": (16, 8),
}


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _clouds(m: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Clouds in the cell's extent whose label is the strip of x a point lies in."""
    rng = np.random.default_rng(seed)
    low, high = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 2.0])
    points = rng.uniform(low, high, size=(m, n, 3)).astype(np.float32)
    labels = np.digitize(points[..., 0], [-1.8, -0.6, 0.6, 1.8]).astype(np.uint8)
    return points, labels


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """16 clouds of 256 points in two shards."""
    directory = tmp_path_factory.mktemp("dataset")
    points, labels = _clouds(16, 256, seed=1)
    entries = [
        write_shard(directory, i, points[8 * i : 8 * i + 8], labels[8 * i : 8 * i + 8])
        for i in range(2)
    ]
    write_manifest(directory, entries, source="test")
    return directory


def _config(**kw: Any) -> SegTrainConfig:
    base: dict[str, Any] = {"epochs": 3, "lr": 1e-2, "val_fraction": 0.25, "model": SMALL}
    return SegTrainConfig(**{**base, **kw})


def _warm_up(model: PointNetSeg, x: torch.Tensor) -> None:
    """A few training-mode passes, so BatchNorm's running statistics are not the identity."""
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(x)
    model.eval()


# --- the network ---------------------------------------------------------------------


@pytest.mark.parametrize("transforms", [(False, False), (True, True)])
def test_shapes(transforms: tuple[bool, bool]) -> None:
    torch.manual_seed(0)
    it, ft = transforms
    model = PointNetSeg(input_transform=it, feature_transform=ft)
    logits = model(torch.randn(2, 64, 3))
    assert logits.shape == (2, 64, NUM_CLASSES)
    assert PointNetSeg(3, **SMALL)(torch.randn(2, 10, 3)).shape == (2, 10, 3)


def test_permuting_points_permutes_logits() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, **SMALL)
    x = torch.randn(2, 100, 3)
    _warm_up(model, x)
    perm = torch.randperm(100)
    with torch.inference_mode():
        torch.testing.assert_close(model(x[:, perm]), model(x)[:, perm], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("feature_transform", [False, True])
def test_split_head_layer_equals_the_concatenated_layer(feature_transform: bool) -> None:
    torch.manual_seed(0)
    model = PointNetSeg(feature_transform=feature_transform)
    x = torch.randn(2, 128, 3)
    _warm_up(model, x)
    weight = torch.cat([model.head_local.weight, model.head_global.weight], dim=1)
    assert weight.shape == (512, 64 + 1024)
    with torch.inference_mode():
        local, glob = model.features(x)
        joined = torch.cat([local, glob[:, None].expand(-1, local.shape[1], -1)], dim=2)
        reference = model.head_rest(F.linear(joined.reshape(-1, 1088), weight))
        torch.testing.assert_close(model(x), reference.reshape(2, 128, -1), atol=1e-5, rtol=0)


def test_folded_batchnorm_gives_the_same_logits() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, **SMALL)
    x = torch.randn(2, 100, 3)
    _warm_up(model, x)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in folded.modules())
    assert model.head_local.bias is None, "the original is left alone"
    with torch.inference_mode():
        torch.testing.assert_close(folded(x), model(x), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="model"):
        fold_batchnorm(folded)


def test_recalibrated_batchnorm_holds_the_average_batch_statistics() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(**SMALL)
    clouds = np.random.default_rng(0).normal(size=(6, 50, 3)).astype(np.float32)
    bn = model.head_rest[0]
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    hook = bn.register_forward_hook(
        lambda _m, inp, _out: seen.append((inp[0].mean(0), inp[0].var(0, unbiased=True)))
    )
    model.eval()
    recalibrate_batchnorm(model, clouds, batch_size=2)
    hook.remove()
    assert len(seen) == 3 and not model.training and bn.momentum == 0.1
    mean = torch.stack([m for m, _ in seen]).mean(0)
    var = torch.stack([v for _, v in seen]).mean(0)
    torch.testing.assert_close(bn.running_mean, mean, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(bn.running_var, var, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("it", [False, True])
@pytest.mark.parametrize("ft", [False, True])
def test_transforms_train_forward_and_backward(it: bool, ft: bool) -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=it, feature_transform=ft, **SMALL)
    logits = model(torch.randn(3, 50, 3))
    loss = F.cross_entropy(logits.reshape(-1, NUM_CLASSES), torch.randint(0, 5, (150,)))
    loss = loss + 1e-3 * model.regularization_loss()
    loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())
    assert (model.input_tnet is not None) == it
    assert (model.feature_tnet is not None) == ft


def test_gradients_reach_every_parameter() -> None:
    """The T-Nets' output layers start at zero, which blocks the gradient to the layers
    before them until the first step moves them; after it every parameter learns."""
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, dropout=0.3, **SMALL)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    x, y = torch.randn(4, 60, 3), torch.randint(0, 5, (240,))
    for _ in range(2):
        opt.zero_grad()
        loss = F.cross_entropy(model(x).reshape(-1, NUM_CLASSES), y)
        (loss + model.regularization_loss()).backward()
        opt.step()
    dead = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum()]
    assert dead == []


def test_orthogonality_loss() -> None:
    torch.manual_seed(0)
    q, _ = torch.linalg.qr(torch.randn(4, 16, 16))
    assert orthogonality_loss(q).item() < 1e-5
    assert orthogonality_loss(2 * torch.eye(3)[None]).item() == pytest.approx(27.0)
    with pytest.raises(ValueError, match="matrices"):
        orthogonality_loss(torch.zeros(2, 3, 4))
    model = PointNetSeg(feature_transform=True, **SMALL)
    with pytest.raises(RuntimeError, match="forward"):
        model.regularization_loss()
    model(torch.randn(2, 20, 3))
    # A fresh T-Net is the identity transform.
    assert model.regularization_loss().item() == 0.0
    assert PointNetSeg(**SMALL).regularization_loss().item() == 0.0


def test_predict_labels_and_mode() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(**SMALL)
    points = np.random.default_rng(0).normal(size=(2, 30, 3))
    batch = model.predict(points)
    assert batch.shape == (2, 30) and batch.dtype == np.int64
    assert model.training, "predict restores the training mode"
    np.testing.assert_array_equal(model.predict(points[1]), batch[1])
    model.eval()
    with torch.no_grad():
        expected = model(torch.from_numpy(points.astype(np.float32))).argmax(2).numpy()
    np.testing.assert_array_equal(batch, expected)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 4)),
        np.zeros(3),
        np.zeros((0, 3)),
        np.zeros((10, 3), dtype=np.int64),
        np.array([[0.0, 0.0, np.nan]]),
        np.array([[np.inf, 0.0, 0.0]]),
        [[0.0, 0.0, 0.0]],
    ],
)
def test_bad_points_name_the_argument(bad: Any) -> None:
    model = PointNetSeg(**SMALL)
    with pytest.raises(ValueError, match="points"):
        model.predict(bad)


def test_bad_arguments_name_themselves() -> None:
    model = PointNetSeg(**SMALL)
    with pytest.raises(ValueError, match="points"):
        model(torch.zeros(10, 3))
    with pytest.raises(ValueError, match="head_widths"):
        PointNetSeg(head_widths=())
    with pytest.raises(ValueError, match="dropout"):
        PointNetSeg(dropout=1.0)
    with pytest.raises(ValueError, match="epochs"):
        SegTrainConfig(epochs=0)
    with pytest.raises(ValueError, match="model"):
        SegTrainConfig(model={"widths": (1,)})
    with pytest.raises(ValueError, match="batch_size"):
        SegTrainConfig(batch_size=1, input_transform=True)


# --- metrics -------------------------------------------------------------------------


@settings(max_examples=30)
@given(
    st.integers(2, 6).flatmap(
        lambda c: st.tuples(
            st.just(c),
            st.lists(st.tuples(st.integers(0, c - 1), st.integers(0, c - 1)), min_size=1),
        )
    )
)
def test_metrics_match_sklearn(case: tuple[int, list[tuple[int, int]]]) -> None:
    c, pairs = case
    true, pred = np.array(pairs).T
    labels = list(range(c))
    cm = confusion_matrix(pred, true, c)
    np.testing.assert_array_equal(cm, sk_confusion_matrix(true, pred, labels=labels))
    assert accuracy(cm) == pytest.approx(accuracy_score(true, pred))
    iou = class_iou(cm)
    present = np.isin(labels, np.concatenate([true, pred]))
    np.testing.assert_array_equal(np.isnan(iou), ~present)
    oracle = jaccard_score(true, pred, labels=labels, average=None, zero_division=0)
    np.testing.assert_allclose(iou[present], oracle[present])
    assert mean_iou(cm) == pytest.approx(oracle[present].mean())


def test_metrics_edge_cases_and_bad_input() -> None:
    empty = confusion_matrix(np.array([], dtype=int), np.array([], dtype=int), 3)
    assert empty.sum() == 0 and math.isnan(accuracy(empty)) and math.isnan(mean_iou(empty))
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.zeros(3, dtype=int), np.zeros(4, dtype=int), 3)
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.zeros(3), np.zeros(3, dtype=int), 3)
    with pytest.raises(ValueError, match="true"):
        confusion_matrix(np.zeros(3, dtype=int), np.array([0, 1, 3]), 3)
    with pytest.raises(ValueError, match="cm"):
        accuracy(np.zeros((2, 3), dtype=np.int64))


# --- training ------------------------------------------------------------------------


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return dict(load_segmenter(path).state_dict())


def _rows_without_time(path: Path) -> list[dict[str, float]]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in read_log(path)]


def test_tiny_training_learns_and_saves(dataset: Path, tmp_path: Path) -> None:
    model_path = train(dataset, tmp_path / "run", _config(epochs=4), progress=False)
    rows = read_log(tmp_path / "run" / "log.csv")
    assert [r["epoch"] for r in rows] == [1, 2, 3, 4]
    assert set(rows[0]) == set(LOG_FIELDS)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]
    assert rows[-1]["train_accuracy"] > 1 / NUM_CLASSES
    assert list((tmp_path / "run" / "tensorboard").iterdir())

    result = evaluate(model_path, dataset)
    assert set(result["iou"]) == set(CLASSES)
    assert result["clouds"] == 16 and result["points"] == 16 * 256
    assert 0.0 <= result["accuracy"] <= 1.0

    plot_accuracy(tmp_path / "run" / "log.csv", tmp_path / "accuracy.png")
    assert (tmp_path / "accuracy.png").read_bytes().startswith(b"\x89PNG")

    segmenter = Segmenter(model_path)
    points = _clouds(1, 40, seed=5)[0][0]
    labels = segmenter.labels(points)
    assert labels.shape == (40,) and labels.dtype == np.int64
    np.testing.assert_array_equal(
        labels, fold_batchnorm(load_segmenter(model_path)).predict(points)
    )
    with pytest.raises(ValueError, match="points"):
        segmenter.labels(points[None])


def test_resume_gives_the_uninterrupted_run(dataset: Path, tmp_path: Path) -> None:
    # Dropout, point sampling and both T-Nets: every random stream must survive a resume.
    kw: dict[str, Any] = {
        "num_points": 128,
        "dropout": 0.3,
        "input_transform": True,
        "feature_transform": True,
    }
    whole = train(dataset, tmp_path / "whole", _config(epochs=3, **kw), progress=False)

    run = tmp_path / "parts"
    train(dataset, run, _config(epochs=2, **kw), progress=False)
    # An epoch logged but never checkpointed (a crash in between) must not survive.
    with open(run / "log.csv", "a") as f:
        f.write("3,9,9,9,9,9,9\n")
    parts = train(dataset, run, _config(epochs=3, **kw), resume=True, progress=False)

    a, b = _weights(whole), _weights(parts)
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert _rows_without_time(run / "log.csv") == _rows_without_time(tmp_path / "whole/log.csv")
    assert [r["epoch"] for r in read_log(run / "log.csv")] == [1, 2, 3]
    # The rows kept on resume are written back as they were, epoch numbers as integers.
    lines = (run / "log.csv").read_text().splitlines()[1:]
    assert [line.split(",")[0] for line in lines] == ["1", "2", "3"]


def test_runs_refuse_what_they_cannot_do(dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with pytest.raises(FileNotFoundError, match="run_dir"):
        train(dataset, run, _config(epochs=1), resume=True, progress=False)
    train(dataset, run, _config(epochs=1), progress=False)
    with pytest.raises(FileExistsError, match="run_dir"):
        train(dataset, run, _config(epochs=1), progress=False)
    with pytest.raises(ValueError, match="lr"):
        train(dataset, run, _config(epochs=2, lr=0.5), resume=True, progress=False)
    with pytest.raises(ValueError, match="num_points"):
        train(dataset, tmp_path / "other", _config(num_points=1000), progress=False)


def test_cli_train_resume_and_eval(dataset: Path, tmp_path: Path) -> None:
    parser = argparse.ArgumentParser(prog="mldenv")
    add_perception_parser(parser.add_subparsers(dest="command", required=True))
    config = tmp_path / "perception.toml"
    config.write_text(
        "[perception]\nval_fraction = 0.25\n[perception.model]\n"
        + "".join(f"{k} = {list(v)}\n" for k, v in SMALL.items())
    )
    run = tmp_path / "run"

    def cli(*argv: str) -> int:
        args = parser.parse_args(["perception", *argv])
        code: int = args.func(args)
        return code

    common = ["--dataset", str(dataset), "--run-dir", str(run), "--threads", "1"]
    assert (
        cli(
            "train",
            *common,
            "--config",
            str(config),
            "--epochs",
            "1",
            "--batch-size",
            "4",
            "--lr",
            "0.01",
            "--seed",
            "3",
            "--num-points",
            "200",
            "--no-input-transform",
            "--feature-transform",
            "--val-dataset",
            str(dataset),
        )
        == 0
    )
    assert cli("train", *common, "--resume", "--epochs", "2") == 0
    assert [r["epoch"] for r in read_log(run / "log.csv")] == [1, 2]
    with pytest.raises(SystemExit, match="run_dir"):
        cli("train", *common, "--epochs", "2")

    out = tmp_path / "eval"
    assert (
        cli(
            "eval",
            "--model",
            str(run / "model.pt"),
            "--dataset",
            str(dataset),
            "--output",
            str(out),
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["iou"]) == set(CLASSES) and metrics["clouds"] == 16
    assert (out / "accuracy.png").is_file()
