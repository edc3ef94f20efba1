"""Benchmarks of mldenv against the peers people would otherwise use, in one process.

Run ``python -m mldenv.bench geometry``. Every case runs each contender on the same data,
reports the median of several runs, and the ratio of each peer's median to mldenv's
(> 1: mldenv is faster). Machines here are noisy: compare ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.scenes import cell_cloud

__all__ = ["main", "run_geometry"]

# The `dbscan` package reads its thread count when it loads: give it the cores rayon uses.
os.environ.setdefault("PARLAY_NUM_THREADS", str(os.cpu_count() or 1))


@dataclass
class Row:
    case: str
    contender: str
    median_s: float
    ratio: float | None = None
    note: str = ""


#: Pause before each contender: OpenMP and parlay worker threads of the previous one spin
#: for a while after returning and would steal the cores from the next.
SETTLE_S = 0.3


def _median_time(fn: Callable[[], Any], repeat: int, budget_s: float) -> float:
    """Median wall time of ``fn`` over ``repeat`` runs after one warm-up, fewer runs once
    ``budget_s`` is spent (slow peers at 100k points take seconds per run)."""
    time.sleep(SETTLE_S)
    fn()
    times = []
    start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget_s:
            break
    return statistics.median(times)


def _optional(name: str) -> Any | None:
    try:
        return __import__(name)
    except ImportError:
        return None


def _dbscan_cases(
    cloud: npt.NDArray[np.float64], eps: float, repeat: int, budget: float
) -> list[Row]:
    case = f"dbscan n={len(cloud)} eps={eps}"
    t_ours = _median_time(lambda: geometry.dbscan(cloud, eps, 5), repeat, budget)
    rows = [Row(case, "mldenv", t_ours)]
    ours = geometry.dbscan(cloud, eps, 5)

    from sklearn.cluster import DBSCAN

    ref = DBSCAN(eps=eps, min_samples=5).fit_predict(cloud)
    same = "labels identical" if np.array_equal(ours, ref) else "LABELS DIFFER"
    t = _median_time(lambda: DBSCAN(eps=eps, min_samples=5).fit_predict(cloud), repeat, budget)
    rows.append(Row(case, "scikit-learn DBSCAN", t, note=same))
    t = _median_time(
        lambda: DBSCAN(eps=eps, min_samples=5, n_jobs=-1).fit_predict(cloud), repeat, budget
    )
    rows.append(Row(case, "scikit-learn DBSCAN n_jobs=-1", t))

    pkg = _optional("dbscan")
    if pkg is not None:
        theirs, _ = pkg.DBSCAN(cloud, eps=eps, min_samples=5)
        ok = (theirs < 0) == (ours < 0)
        note = f"noise set {'identical' if ok.all() else 'differs'}"
        threads = os.environ["PARLAY_NUM_THREADS"]
        t = _median_time(lambda: pkg.DBSCAN(cloud, eps=eps, min_samples=5), repeat, budget)
        rows.append(Row(case, f"dbscan (Wang et al.) {threads} threads", t, note=note))
    o3d = _optional("open3d")
    if o3d is not None:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
        t = _median_time(lambda: pcd.cluster_dbscan(eps, 5), repeat, budget)
        rows.append(Row(case, "open3d cluster_dbscan", t))
    return rows


def _nearest_cases(cloud: npt.NDArray[np.float64], repeat: int, budget: float) -> list[Row]:
    from scipy.spatial import cKDTree

    case = f"nearest 4 joints n={len(cloud)}"
    queries = np.array([[-1.0, 0.0, 0.95], [-0.55, 0.1, 1.35], [-0.05, 0.0, 1.1], [0.0, 0.0, 1.0]])

    def matrix_trick() -> npt.NDArray[np.intp]:
        d2 = (cloud**2).sum(1)[:, None] - 2.0 * cloud @ queries.T + (queries**2).sum(1)
        nearest: npt.NDArray[np.intp] = np.argmin(d2, axis=0)
        return nearest

    def kdtree() -> Any:
        return cKDTree(cloud).query(queries)

    tree = cKDTree(cloud)
    ours = geometry.nearest_points(cloud, queries)
    note = "indices identical" if np.array_equal(ours[2], tree.query(queries)[1]) else "DIFFER"
    t_ours = _median_time(lambda: geometry.nearest_points(cloud, queries), repeat * 20, budget)
    return [
        Row(case, "mldenv", t_ours, note=f"{t_ours / len(cloud) * 1e9:.2f} ns per cloud point"),
        Row(case, "NumPy matrix trick", _median_time(matrix_trick, repeat * 5, budget)),
        Row(case, "SciPy cKDTree build + query", _median_time(kdtree, repeat, budget), note=note),
        Row(
            case,
            "SciPy cKDTree query only",
            _median_time(lambda: tree.query(queries), repeat * 20, budget),
        ),
    ]


def _transform_cases(cloud: npt.NDArray[np.float64], repeat: int, budget: float) -> list[Row]:
    case = f"transform n={len(cloud)}"
    m = geometry.pose_to_matrix([1.0, -0.5, 0.3], [0.1, 0.2, 0.3, 0.9])
    r, t = m[:3, :3], m[:3, 3]
    same = np.allclose(geometry.transform_points(m, cloud), cloud @ r.T + t, atol=1e-12)
    return [
        Row(
            case,
            "mldenv",
            _median_time(lambda: geometry.transform_points(m, cloud), repeat * 20, budget),
        ),
        Row(
            case,
            "NumPy points @ R.T + t",
            _median_time(lambda: cloud @ r.T + t, repeat * 20, budget),
            note="agrees" if same else "DIFFERS",
        ),
    ]


def run_geometry(
    sizes: list[int], eps_values: list[float], repeat: int, budget: float
) -> list[Row]:
    """All geometry cases; each row's ratio is its median over mldenv's in the same case."""
    rows: list[Row] = []
    for n in sizes:
        cloud = cell_cloud(n, seed=n)
        for eps in eps_values:
            rows += _dbscan_cases(cloud, eps, repeat, budget)
        rows += _nearest_cases(cloud, repeat, budget)
        rows += _transform_cases(cloud, repeat, budget)
    ours = {r.case: r.median_s for r in rows if r.contender == "mldenv"}
    for r in rows:
        r.ratio = r.median_s / ours[r.case]
    return rows


def _fmt_time(s: float) -> str:
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.2f} ms"
    return f"{s * 1e6:.1f} us"


def format_table(rows: list[Row]) -> str:
    lines = [
        "| case | contender | median | peer / mldenv | note |",
        "|---|---|---:|---:|---|",
    ]
    for r in rows:
        ratio = "1 (reference)" if r.contender == "mldenv" else f"{r.ratio:.1f}x"
        lines.append(f"| {r.case} | {r.contender} | {_fmt_time(r.median_s)} | {ratio} | {r.note} |")
    return "\n".join(lines)


def _machine() -> str:
    import numpy

    versions = [f"numpy {numpy.__version__}"]
    for name in ("sklearn", "scipy", "open3d"):
        mod = _optional(name)
        if mod is not None:
            versions.append(f"{name} {mod.__version__}")
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; " + ", ".join(versions)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mldenv.bench", description=__doc__)
    sub = parser.add_subparsers(dest="suite", required=True)
    geo = sub.add_parser("geometry", help="DBSCAN, nearest points and transforms vs peers")
    geo.add_argument("--sizes", type=int, nargs="+", default=[20_000, 100_000])
    geo.add_argument("--eps", type=float, nargs="+", default=[0.05, 0.2])
    geo.add_argument("--repeat", type=int, default=5, help="runs per contender (median)")
    geo.add_argument("--budget", type=float, default=20.0, help="seconds per contender, at most")
    geo.add_argument("--output", type=Path, help="also write the table to this Markdown file")
    args = parser.parse_args(argv)

    rows = run_geometry(args.sizes, args.eps, args.repeat, args.budget)
    table = format_table(rows)
    given = sys.argv[1:] if argv is None else argv
    command = "python -m mldenv.bench " + " ".join(given)
    print(table)
    if args.output is not None:
        args.output.write_text(
            f"# Geometry benchmark\n\nCommand: `{command.strip()}`\n\nMachine: {_machine()}\n\n"
            f"{table}\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
