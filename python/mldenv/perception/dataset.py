"""The annotated point-cloud dataset format (written by
:mod:`~mldenv.perception.generation`, read by the segmenter's training and evaluation).

A dataset is a directory with ``manifest.json`` and compressed shards
``shard_00000.npz``, ... Each shard holds ``points`` (S, N, 3) float32 world coordinates
and ``labels`` (S, N) uint8 class indices (:data:`mldenv.sensing.labels.CLASSES`); every
cloud of a dataset has the same N. The manifest names the shards in order with their
sample counts and SHA-256 digests, so a reader sees exactly the shards that were
completely written.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.records import write_text_atomic
from mldenv.sensing.labels import CLASSES, NUM_CLASSES

__all__ = [
    "MANIFEST",
    "read_dataset",
    "read_manifest",
    "shard_name",
    "write_manifest",
    "write_shard",
]

MANIFEST = "manifest.json"
FORMAT_VERSION = 1


def shard_name(index: int) -> str:
    return f"shard_{index:05d}.npz"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_shard(
    directory: str | os.PathLike[str],
    index: int,
    points: npt.ArrayLike,
    labels: npt.ArrayLike,
) -> dict[str, Any]:
    """Writes one shard atomically (a temporary file renamed into place, so an interrupted
    run never leaves a partial shard under its final name) and returns its manifest entry."""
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
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / shard_name(index)
    tmp = directory / (final.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, points=p, labels=lab.astype(np.uint8))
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
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(f"{path}: unknown dataset version {manifest.get('version')!r}")
    if tuple(manifest.get("classes", ())) != CLASSES:
        raise ValueError(f"{path}: classes {manifest.get('classes')} are not {CLASSES}")
    return manifest


def read_dataset(
    directory: str | os.PathLike[str], verify: bool = True
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """All clouds of a dataset: points (M, N, 3) float32 and labels (M, N) uint8, in shard
    order. ``verify`` checks each shard's digest against the manifest."""
    directory = Path(directory)
    manifest = read_manifest(directory)
    points, labels = [], []
    for entry in manifest["shards"]:
        path = directory / entry["file"]
        if verify and _digest(path) != entry["sha256"]:
            raise ValueError(f"{path}: contents do not match the manifest's digest")
        with np.load(path) as shard:
            points.append(shard["points"])
            labels.append(shard["labels"])
    if not points:
        raise ValueError(f"{directory}: the dataset has no shards")
    return np.concatenate(points), np.concatenate(labels)
