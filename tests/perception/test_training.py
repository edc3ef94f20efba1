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
from mldenv.perception.dataset import write_manifest, write_shard
from mldenv.perception.evaluation import evaluate, plot_accuracy
from mldenv.perception.generation import default_cell_field
from mldenv.perception.training import (
    LOG_FIELDS,
    SegTrainConfig,
    read_log,
    recalibrate_batchnorm,
    train,
)
from mldenv.sensing.labels import CLASSES, NUM_CLASSES, ROBOT, TABLE
from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm
from mldenv.sensing.segmenter import Segmenter, load_segmenter, point_features
from tests.nets import SMALL
from tests.perception.conftest import random_joints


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
    return dict(load_segmenter(path).model.state_dict())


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

    # The per-frame segmenter labels as the trained network on the same inputs.
    saved = load_segmenter(model_path)
    assert saved.inputs == "cell" and saved.self_filter == 0.02
    segmenter = Segmenter(model_path, field=default_cell_field(), self_filter=None)
    points, joints = clouds(1, 40, 5)[0][0], random_joints(1, 5)[0]
    labels = segmenter.labels(points, joints)
    assert labels.shape == (40,) and labels.dtype == np.int64
    features = point_features(points, default_cell_field().distances(joints, points), 5)
    np.testing.assert_array_equal(labels, fold_batchnorm(saved.model).predict(features))
    with pytest.raises(ValueError, match="points"):
        segmenter.labels(points[:, :2], joints)
    with pytest.raises(ValueError, match="joints"):
        segmenter.labels(points)
    with pytest.raises(ValueError, match="give field"):
        Segmenter(model_path)


def test_the_arms_inputs_learn_what_coordinates_alone_cannot(tmp_path: Path) -> None:
    """The 30% of the points nearest an arm are robot, the rest table: where the arms
    stand changes from cloud to cloud, so only a network that reads the arms can tell."""
    rng = np.random.default_rng(4)
    joints = random_joints(24, seed=4)
    # Around the arms' bases and reach, so both classes are common.
    points = rng.uniform([-1.5, -1.8, 0.3], [1.5, 0.6, 1.8], (24, 512, 3)).astype(np.float32)
    d = default_cell_field().distances(joints, points)[..., :2].min(axis=2)
    near = d < np.quantile(d, 0.3)
    labels = np.where(near, ROBOT, TABLE).astype(np.uint8)
    data = tmp_path / "data"
    write_manifest(data, [write_shard(data, 0, points, labels, joints)])
    scores = {}
    for inputs in ("arms", "xyz"):
        config = _config(epochs=10, batch_size=4, inputs=inputs, self_filter=None)
        model = train(data, tmp_path / inputs, config, progress=False)
        scores[inputs] = evaluate(model, data)["iou"]["robot"]
    assert scores["arms"] > 0.85 and scores["arms"] > scores["xyz"] + 0.2, scores


def test_format_1_datasets_serve_coordinates_only(
    dataset: Path, old_dataset: Path, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="carries no joint angles"):
        train(old_dataset, tmp_path / "arms", _config(epochs=1), progress=False)
    xyz = _config(epochs=1, inputs="xyz", self_filter=None)
    model = train(old_dataset, tmp_path / "xyz", xyz, progress=False)
    assert evaluate(model, old_dataset)["inputs"] == "xyz"
    # A model that reads the arms is not evaluated on them either.
    arms = train(dataset, tmp_path / "with", _config(epochs=1), progress=False)
    with pytest.raises(ValueError, match="carries no joint angles"):
        evaluate(arms, old_dataset)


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
    assert metrics["inputs"] == "cell" and metrics["self_filter"] == 0.02

    # Several models on several datasets in one table: the same model with its own filter,
    # none, and another margin (an @ inside a path stays part of the path).
    model = str(run / "model.pt")
    odd = tmp_path / "a@b"
    odd.mkdir()
    (odd / "model.pt").write_bytes((run / "model.pt").read_bytes())
    compared = tmp_path / "compare"
    specs = [f"own={model}", f"none={model}@none", f"wide={model}@0.5", f"odd={odd}/model.pt"]
    argv = [a for s in specs for a in ("--model", s)]
    assert cli("compare", *argv, "--dataset", f"d={dataset}", "--output", str(compared)) == 0
    table = json.loads((compared / "comparison.json").read_text())
    assert table["own"]["d"] == {**metrics, "confusion": table["own"]["d"]["confusion"]}
    assert table["none"]["d"]["self_filter"] is None and table["wide"]["d"]["self_filter"] == 0.5
    assert table["odd"]["d"]["accuracy"] == metrics["accuracy"]
    assert (compared / "comparison.md").read_text().count("| d |") == 4
    with pytest.raises(SystemExit, match="names must differ"):
        cli(
            "compare", "--model", f"a={model}", "--model", f"a={model}", "--dataset", f"d={dataset}"
        )
    with pytest.raises(SystemExit):
        cli("compare", "--model", model, "--dataset", f"d={dataset}")
    assert (out / "accuracy.png").is_file()
