"""The annotated point-cloud dataset format (written by
:mod:`~mldenv.perception.generation`, read by the segmenter's training and evaluation).

A dataset is a directory with ``manifest.json`` and compressed shards
``shard_00000.npz``, ... Each shard holds ``points`` (S, N, 3) float32 world coordinates,
``labels`` (S, N) uint8 class indices (:data:`mldenv.sensing.labels.CLASSES`) and, from
format 2 on, ``joints`` (S, A, D) float32: the joint angles of the cell's A arms when the
cloud was captured (what a segmenter that knows the arms needs). Every cloud of a dataset
has the same N. The manifest names the shards in order with their sample counts and
SHA-256 digests, so a reader sees exactly the shards that were completely written.

Format 1 datasets (no joint angles) still load, with ``joints`` None: a segmenter of
points alone trains and evaluates on them, one that knows the arms refuses them by name.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from mldenv.records import write_text_atomic
from mldenv.sensing.labels import CLASSES, NUM_CLASSES

__all__ = [
    "MANIFEST",
    "Dataset",
    "read_dataset",
    "read_manifest",
    "shard_name",
    "write_manifest",
    "write_shard",
]

MANIFEST = "manifest.json"
FORMAT_VERSION = 2
#: The versions :func:`read_manifest` reads (1: written before shards carried joints).
READABLE_VERSIONS = (1, 2)


class Dataset(NamedTuple):
    """A dataset's clouds, in shard order."""

    points: npt.NDArray[np.float32]
    """(M, N, 3) world coordinates, metres."""
    labels: npt.NDArray[np.uint8]
    """(M, N) class indices."""
    joints: npt.NDArray[np.float32] | None
    """(M, A, D) the arms' joint angles per cloud, rad; None for a dataset without them
    (format 1, or shards written without)."""


def shard_name(index: int) -> str:
    return f"shard_{index:05d}.npz"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_shard(
    directory: str | os.PathLike[str],
    index: int,
    points: npt.ArrayLike,
    labels: npt.ArrayLike,
    joints: npt.ArrayLike | None = None,
) -> dict[str, Any]:
    """Writes one shard atomically (a temporary file renamed into place, so an interrupted
    run never leaves a partial shard under its final name) and returns its manifest entry.
    ``joints``: (S, A, D) the arms' joint angles per cloud, or None."""
    p = np.ascontiguousarray(points, dtype=np.float32)
    lab = np.asarray(labels)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"points must have shape (S, N, 3), got {p.shape}")
    if lab.shape != p.shape[:2]:
        raise ValueError(f"labels must have shape {p.shape[:2]}, got {lab.shape}")
    if not np.isfinite(p).all():
        raise ValueError("points must be finite")
    if lab.size and (lab.min() < 0 or lab.max() >= NUM_CLASSES):
        raise ValueError(f"labels must lie in [0, {NUM_CLASSES}), got {lab.min()}..{lab.max()}")
    q = None
    if joints is not None:
        q = np.ascontiguousarray(joints, dtype=np.float32)
        if q.ndim != 3 or q.shape[0] != p.shape[0]:
            raise ValueError(f"joints must have shape ({p.shape[0]}, A, D), got {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError("joints must be finite")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / shard_name(index)
    tmp = directory / (final.name + ".tmp")
    with open(tmp, "wb") as f:
        if q is None:
            np.savez_compressed(f, points=p, labels=lab.astype(np.uint8))
        else:
            np.savez_compressed(f, points=p, labels=lab.astype(np.uint8), joints=q)
    os.replace(tmp, final)
    return {"file": final.name, "samples": int(p.shape[0]), "sha256": _digest(final)}


def write_manifest(
    directory: str | os.PathLike[str], shards: Sequence[dict[str, Any]], **meta: Any
) -> None:
    """Writes the manifest (atomically) listing ``shards`` in order, with ``meta``."""
    directory = Path(directory)
    body = {"version": FORMAT_VERSION, "classes": list(CLASSES), **meta, "shards": list(shards)}
    write_text_atomic(directory / MANIFEST, json.dumps(body, indent=1) + "\n")


def read_manifest(directory: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"no dataset at {directory}: {MANIFEST} is missing")
    manifest: dict[str, Any] = json.loads(path.read_text())
    if manifest.get("version") not in READABLE_VERSIONS:
        raise ValueError(f"{path}: unknown dataset version {manifest.get('version')!r}")
    if tuple(manifest.get("classes", ())) != CLASSES:
        raise ValueError(f"{path}: classes {manifest.get('classes')} are not {CLASSES}")
    return manifest


def read_dataset(directory: str | os.PathLike[str], verify: bool = True) -> Dataset:
    """All clouds of a dataset, in shard order. ``verify`` checks each shard's digest
    against the manifest. A dataset whose shards carry joint angles in some shards only is
    refused (it was assembled from different writers)."""
    directory = Path(directory)
    manifest = read_manifest(directory)
    points, labels = [], []
    joints: list[npt.NDArray[np.float32]] = []
    for entry in manifest["shards"]:
        path = directory / entry["file"]
        if verify and _digest(path) != entry["sha256"]:
            raise ValueError(f"{path}: contents do not match the manifest's digest")
        with np.load(path) as shard:
            points.append(shard["points"])
            labels.append(shard["labels"])
            if "joints" in shard.files:
                q = shard["joints"]
                if joints and q.shape[1:] != joints[0].shape[1:]:
                    raise ValueError(
                        f"{path}: joints of shape {q.shape[1:]} per cloud, the first "
                        f"shard's {joints[0].shape[1:]}"
                    )
                joints.append(q)
    if not points:
        raise ValueError(f"{directory}: the dataset has no shards")
    if joints and len(joints) != len(points):
        raise ValueError(
            f"{directory}: {len(joints)} of {len(points)} shards carry joint angles "
            "(all or none must)"
        )
    return Dataset(
        np.concatenate(points), np.concatenate(labels), np.concatenate(joints) if joints else None
    )
