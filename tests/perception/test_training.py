"""Training the segmenter: tiny runs that learn, save and evaluate, determinism across a
resume, the log, precise BatchNorm, bad configurations, and the CLI."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mldenv.cli.perception import add_perception_parsers
from mldenv.perception.evaluation import evaluate, plot_accuracy
from mldenv.perception.training import (
    LOG_FIELDS,
    SegTrainConfig,
    read_log,
    recalibrate_batchnorm,
    train,
)
from mldenv.sensing.labels import CLASSES, NUM_CLASSES
from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm
from mldenv.sensing.segmenter import Segmenter, load_segmenter
from tests.nets import SMALL


def _config(**kw: Any) -> SegTrainConfig:
    base: dict[str, Any] = {"epochs": 3, "lr": 1e-2, "val_fraction": 0.25, "model": SMALL}
    return SegTrainConfig(**{**base, **kw})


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


def test_bad_configurations_name_the_option() -> None:
    with pytest.raises(ValueError, match="epochs"):
        SegTrainConfig(epochs=0)
    with pytest.raises(ValueError, match="model"):
        SegTrainConfig(model={"widths": (1,)})
    with pytest.raises(ValueError, match="batch_size"):
        SegTrainConfig(batch_size=1, input_transform=True)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return dict(load_segmenter(path).state_dict())


def _rows_without_time(path: Path) -> list[dict[str, float]]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in read_log(path)]


def test_tiny_training_learns_and_saves(
    dataset: Path, tmp_path: Path, clouds: Callable[[int, int, int], Any]
) -> None:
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
    points = clouds(1, 40, 5)[0][0]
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
    add_perception_parsers(parser.add_subparsers(dest="command", required=True))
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
