"""The segmenter's commands: ``dataset`` (annotated clouds), ``perception train``,
``perception eval``, ``perception compare`` (segmenters against each other on the same
datasets) and ``perception agreement`` (the ``pointnet`` source against ``camera_labels``
in the stress scenarios)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mldenv.cli.common import config_file, overrides
from mldenv.records import json_ready

__all__ = ["add_perception_parsers"]

#: ``--self-filter``'s word for no filter.
NO_FILTER = "none"


def _margin(text: str) -> float | str:
    """``--self-filter``'s value: a margin in metres, or ``none``."""
    if text == NO_FILTER:
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected metres or {NO_FILTER!r}, got {text!r}"
        ) from None


def _self_filter(value: float | str | None) -> float | str | None:
    """An option's self filter as the library takes it (``none``: None)."""
    return None if value == NO_FILTER else value


def _add_run_filter(p: argparse.ArgumentParser) -> None:
    """``--self-filter`` of the commands that run a segmenter (read by :func:`_run_filter`)."""
    p.add_argument(
        "--self-filter",
        dest="self_filter",
        type=_margin,
        metavar="METRES",
        help="run this self filter instead of the model's own ('none': no filter)",
    )


def _run_filter(args: argparse.Namespace) -> float | str | None:
    """The self filter a command runs: the model's own unless ``--self-filter`` says."""
    return "model" if args.self_filter is None else _self_filter(args.self_filter)


def cmd_dataset(args: argparse.Namespace) -> int:
    from mldenv.perception.generation import DatasetConfig, generate

    d = config_file(args.config, "dataset")
    d.update(
        overrides(
            args,
            [
                "scenes",
                "composites",
                "num_points",
                "shard_size",
                "seed",
                "close_fraction",
                "arm_poses",
                "camera_backend",
                "pixel_jitter",
            ],
        )
    )
    if args.image_size is not None:
        d["camera"] = {
            **d.get("camera", {}),
            "width": args.image_size[0],
            "height": args.image_size[1],
        }
    if args.depth_sigma is not None:
        d["noise"] = {**d.get("noise", {}), "depth_sigma": args.depth_sigma}
    try:
        config = DatasetConfig(**d)
    except (TypeError, ValueError) as e:
        raise SystemExit(f"bad dataset configuration: {e}") from None
    manifest = generate(args.output, config, progress=not args.quiet)
    total = sum(e["samples"] for e in manifest["shards"])
    shards = len(manifest["shards"])
    print(f"{args.output}: {total} clouds of {config.num_points} points in {shards} shards")
    return 0


def cmd_table_dataset(args: argparse.Namespace) -> int:
    from mldenv.perception.tablegen import TableDatasetConfig, generate_table

    given = overrides(args, ["shifts", "frames", "every", "num_points", "seed"])
    try:
        config = TableDatasetConfig.from_dict(given)
        manifest = generate_table(args.output, config, progress=not args.quiet)
    except ValueError as e:
        raise SystemExit(f"mldenv perception table-dataset: {e}") from None
    clouds = sum(s["samples"] for s in manifest["shards"])
    print(f"wrote {clouds} clouds of the camera over the table to {args.output}")
    return 0


def cmd_perception_train(args: argparse.Namespace) -> int:
    from mldenv.perception.training import SegTrainConfig, checkpoint_config, train

    names = [
        "epochs",
        "batch_size",
        "lr",
        "seed",
        "num_points",
        "input_transform",
        "feature_transform",
        "val_dataset",
        "val_fraction",
        "inputs",
    ]
    given = overrides(args, names)
    if args.self_filter is not None:
        given["self_filter"] = _self_filter(args.self_filter)
    if args.threads is not None:
        given["torch_threads"] = args.threads
    try:
        if args.resume:
            d = checkpoint_config(args.run_dir).to_dict()
        else:
            d = config_file(args.config, "perception")
        d.update(given)
        config = SegTrainConfig.from_dict(d)
        out = train(
            args.dataset, args.run_dir, config, resume=args.resume, progress=sys.stderr.isatty()
        )
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        raise SystemExit(str(e)) from e
    print(f"trained the segmenter: {out}")
    return 0


def cmd_perception_eval(args: argparse.Namespace) -> int:
    import torch

    from mldenv.perception.evaluation import evaluate, plot_accuracy
    from mldenv.perception.training import LOG

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    try:
        result = evaluate(args.model, args.dataset, args.batch_size, _run_filter(args))
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(str(e)) from e
    print(f"accuracy {result['accuracy']:.4f}  mIoU {result['miou']:.4f}")
    for name, v in result["iou"].items():
        print(f"  {name:<6} IoU {v:.4f}")
    print(
        f"  robot points labelled human {100 * result['robot_as_human']:.3f}%, "
        f"human points labelled robot {100 * result['human_as_robot']:.3f}%"
    )
    if args.output is not None:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(json_ready(result), indent=1) + "\n")
        log = Path(args.log) if args.log is not None else Path(args.model).with_name(LOG)
        if log.is_file():
            plot_accuracy(log, out / "accuracy.png")
        elif args.log is not None:
            raise SystemExit(f"--log {args.log} does not exist")
        print(f"wrote {out}")
    return 0


def _named(text: str) -> tuple[str, str]:
    """``NAME=VALUE`` of ``--model`` and ``--dataset``."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=PATH, got {text!r}")
    return name, value


def cmd_perception_compare(args: argparse.Namespace) -> int:
    from mldenv.perception.evaluation import compare, comparison_table

    models: list[tuple[str, str, float | str | None]] = []
    for name, spec in args.model:
        # A trailing @METRES or @none is the filter; any other @ belongs to the path.
        path, at, margin = spec.rpartition("@")
        try:
            models.append(
                (name, path, _self_filter(_margin(margin))) if at else (name, spec, "model")
            )
        except argparse.ArgumentTypeError:
            models.append((name, spec, "model"))
    try:
        results = compare(models, args.dataset, args.batch_size)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(str(e)) from e
    table = comparison_table(results)
    print(table)
    if args.output is not None:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / "comparison.md").write_text(table + "\n")
        (out / "comparison.json").write_text(json.dumps(json_ready(results), indent=1) + "\n")
        print(f"wrote {out}")
    return 0


def cmd_perception_agreement(args: argparse.Namespace) -> int:
    from mldenv.perception.agreement import STRESS, source_agreement

    try:
        result = source_agreement(
            args.model,
            args.scenarios or STRESS,
            args.episodes,
            tolerance=args.tolerance,
            camera_backend=args.camera_backend,
            self_filter=_run_filter(args),
            dynamics=args.dynamics,
        )
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(str(e)) from e
    print("| scenario | steps | agree | with a person in view | worst, m | missed | phantom |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in [*result["scenarios"].items(), ("all", result["all"])]:
        print(
            f"| {name} | {r['steps']} | {100 * r['agree']:.1f}% | "
            f"{100 * r['agree_in_view']:.1f}% of {r['steps_in_view']} | {r['worst']:.3f} | "
            f"{r['missed']} | {r['phantom']} |"
        )
    if args.output is not None:
        out = Path(args.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(json_ready(result), indent=1) + "\n")
        print(f"wrote {out}")
    return 0


def add_perception_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Registers ``dataset`` and ``perception train / eval / compare / agreement`` under
    ``sub``."""
    p = sub.add_parser(
        "dataset", help="annotated point clouds for PointNet (scenes and the paper's composites)"
    )
    p.add_argument("--config", help="TOML file of DatasetConfig options (or a [dataset] table)")
    p.add_argument("--output", default="data/train", help="dataset directory (resumed if present)")
    p.add_argument("--scenes", type=int, help="whole-cell clouds (240)")
    p.add_argument(
        "--composites", type=int, help="clouds of objects captured alone, combined (240)"
    )
    p.add_argument("--num-points", dest="num_points", type=int, help="points per cloud (2048)")
    p.add_argument("--shard-size", dest="shard_size", type=int, help="clouds per shard (40)")
    p.add_argument("--seed", type=int, help="held-out data: a seed never used in training (0)")
    p.add_argument(
        "--close-fraction",
        dest="close_fraction",
        type=float,
        help="share of people placed right next to an arm (0.5)",
    )
    p.add_argument(
        "--arm-poses",
        dest="arm_poses",
        choices=["uniform", "task", "mixed"],
        help="the scenes' arm configurations: any, the episodes' kind, or both (mixed)",
    )
    p.add_argument(
        "--camera-backend",
        dest="camera_backend",
        choices=["rust", "pybullet"],
        help="the renderer: Rust ray casting of the physics' shapes (rust) or TinyRenderer",
    )
    p.add_argument("--image-size", dest="image_size", type=int, nargs=2, metavar=("W", "H"))
    p.add_argument("--depth-sigma", dest="depth_sigma", type=float, help="depth noise at 1 m (0)")
    p.add_argument(
        "--pixel-jitter",
        dest="pixel_jitter",
        action="store_true",
        default=None,
        help="sample each capture's pixels at a random point of the pixel (rust backend)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)

    parser = sub.add_parser("perception", help="the point-cloud segmenter (PointNet)")
    psub = parser.add_subparsers(dest="perception_command", required=True)

    p = psub.add_parser(
        "table-dataset",
        help="annotated clouds of the camera over the table during scripted shifts (what "
        "the pointnet source's item segmenter learns from)",
    )
    p.add_argument("--output", default="data/table", help="dataset directory (resumed if present)")
    p.add_argument("--shifts", type=int, help="shifts run (40)")
    p.add_argument("--frames", type=int, help="clouds taken per shift (10)")
    p.add_argument("--every", type=int, help="control periods between two clouds (12)")
    p.add_argument("--num-points", dest="num_points", type=int, help="points per cloud (1024)")
    p.add_argument("--seed", type=int, help="held-out data: a seed never used in training (0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_table_dataset)

    p = psub.add_parser("train", help="train the segmenter on an annotated dataset")
    p.add_argument("--dataset", required=True, help="the training dataset's directory")
    p.add_argument("--run-dir", default="runs/perception", help="where logs and models go")
    p.add_argument("--config", help="TOML file of options (top level or [perception])")
    p.add_argument("--resume", action="store_true", help="go on from --run-dir's checkpoint")
    p.add_argument("--epochs", type=int, help="total epochs (50)")
    p.add_argument("--batch-size", dest="batch_size", type=int, help="clouds per step (8)")
    p.add_argument("--lr", type=float, help="Adam's learning rate (0.001)")
    p.add_argument("--seed", type=int)
    p.add_argument(
        "--num-points", dest="num_points", type=int, help="points per cloud per epoch (all)"
    )
    p.add_argument(
        "--input-transform",
        dest="input_transform",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the 3 x 3 input T-Net (default: no)",
    )
    p.add_argument(
        "--feature-transform",
        dest="feature_transform",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the 64 x 64 feature T-Net with its regulariser (default: no)",
    )
    p.add_argument("--val-dataset", dest="val_dataset", help="a separate validation dataset")
    p.add_argument(
        "--val-fraction",
        dest="val_fraction",
        type=float,
        help="clouds held out for validation without --val-dataset (0.1)",
    )
    p.add_argument(
        "--inputs",
        choices=["cell", "arms", "xyz"],
        help="what the network reads per point: coordinates and distances to the arms and "
        "the fixed bodies (cell, the default), to the arms only (arms), or coordinates "
        "alone (xyz, the paper's)",
    )
    p.add_argument(
        "--self-filter",
        dest="self_filter",
        type=_margin,
        metavar="METRES",
        help="the self filter saved with the model: points labelled human this close to an arm "
        "or a stand are robot "
        "(0.02; 'none': no filter)",
    )
    p.add_argument("--threads", type=int, help="torch CPU threads (1)")
    p.set_defaults(func=cmd_perception_train)

    p = psub.add_parser("eval", help="accuracy and IoUs of a trained segmenter on a dataset")
    p.add_argument("--model", required=True, help="a model.pt from perception train")
    p.add_argument("--dataset", required=True, help="the dataset to evaluate on")
    p.add_argument("--output", help="write metrics.json (and accuracy.png) here")
    p.add_argument("--log", help="the run's log.csv for accuracy.png (default: beside --model)")
    p.add_argument("--batch-size", dest="batch_size", type=int, default=8)
    p.add_argument("--threads", type=int, help="torch CPU threads (as set)")
    _add_run_filter(p)
    p.set_defaults(func=cmd_perception_eval)

    p = psub.add_parser(
        "compare", help="several segmenters on several datasets, one table (same run, same host)"
    )
    p.add_argument(
        "--model",
        type=_named,
        action="append",
        required=True,
        metavar="NAME=PATH[@METRES]",
        help="a segmenter; @METRES (or @none) runs that self filter instead of its own",
    )
    p.add_argument("--dataset", type=_named, action="append", required=True, metavar="NAME=DIR")
    p.add_argument("--output", help="write comparison.md and comparison.json here")
    p.add_argument("--batch-size", dest="batch_size", type=int, default=8)
    p.set_defaults(func=cmd_perception_compare)

    p = psub.add_parser(
        "agreement",
        help="per-joint person distances of the pointnet source against camera_labels, per step",
    )
    p.add_argument("--model", help="the segmenter's model.pt (default: the shipped one)")
    p.add_argument(
        "--scenarios",
        nargs="+",
        help="scenarios (default: the stress scenarios in_the_way crossing lingering two_people)",
    )
    p.add_argument("--episodes", type=int, default=20, help="episodes per scenario (20)")
    p.add_argument("--tolerance", type=float, default=0.03, help="metres (0.03)")
    p.add_argument(
        "--camera-backend", dest="camera_backend", choices=["rust", "pybullet"], default="rust"
    )
    p.add_argument("--dynamics", choices=["kinematic", "physics"], default="kinematic")
    _add_run_filter(p)
    p.add_argument("--output", help="write the result as JSON to this file")
    p.set_defaults(func=cmd_perception_agreement)
