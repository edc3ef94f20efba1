"""The geometry suite: the Rust kernels against the peers people would otherwise use
(scikit-learn's and the ``dbscan`` package's DBSCAN, open3d, SciPy's KD-tree, NumPy), on
the same synthetic cell clouds; each row's ratio is the peer's median over mldenv's
(> 1: mldenv is faster)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.bench.clouds import cell_cloud
from mldenv.bench.timing import fmt_time, median_time, optional

__all__ = ["Row", "format_table", "run_geometry"]

# The `dbscan` package reads its thread count when it loads: give it the cores rayon uses.
os.environ.setdefault("PARLAY_NUM_THREADS", str(os.cpu_count() or 1))


@dataclass
class Row:
    case: str
    contender: str
    median_s: float
    ratio: float | None = None
    note: str = ""


@dataclass
class Contender:
    """One thing to time in one case: ``run`` is called repeatedly, ``note`` says how its
    result compares with mldenv's."""

    case: str
    name: str
    run: Callable[[], Any]
    note: str = ""
    # The `dbscan` package's worker threads keep spinning after it returns (about a third
    # of a core, measured while the process slept), which would slow everything timed
    # after it: such contenders are timed last, after every other case.
    spins_after: bool = False
    # Computes `note` by running the contender once, just before it is timed: run while
    # the cases were built, the `dbscan` package's spinning threads slowed the first
    # contenders timed (mldenv at 20k points and eps 0.05: 15.1 ms against 11.9 ms).
    check: Callable[[], str] | None = None


def _dbscan_cases(cloud: npt.NDArray[np.float64], eps: float) -> list[Contender]:
    from sklearn.cluster import DBSCAN

    case = f"dbscan n={len(cloud)} eps={eps}"
    ours = geometry.dbscan(cloud, eps, 5)
    ref = DBSCAN(eps=eps, min_samples=5).fit_predict(cloud)
    out = [
        Contender(case, "mldenv", lambda: geometry.dbscan(cloud, eps, 5)),
        Contender(
            case,
            "scikit-learn DBSCAN",
            lambda: DBSCAN(eps=eps, min_samples=5).fit_predict(cloud),
            "labels identical" if np.array_equal(ours, ref) else "LABELS DIFFER",
        ),
        Contender(
            case,
            "scikit-learn DBSCAN n_jobs=-1",
            lambda: DBSCAN(eps=eps, min_samples=5, n_jobs=-1).fit_predict(cloud),
        ),
    ]
    o3d = optional("open3d")
    if o3d is not None:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
        theirs = np.asarray(pcd.cluster_dbscan(eps, 5))
        same = "identical" if np.array_equal(theirs < 0, ours < 0) else "differs"
        out.append(
            Contender(
                case,
                "open3d cluster_dbscan",
                lambda: pcd.cluster_dbscan(eps, 5),
                f"noise set {same}",
            )
        )
    pkg = optional("dbscan")
    if pkg is not None:

        def wang() -> Any:
            return pkg.DBSCAN(cloud, eps=eps, min_samples=5)

        def wang_noise() -> str:
            theirs, _ = wang()
            return "noise set " + (
                "identical" if np.array_equal(theirs < 0, ours < 0) else "differs"
            )

        threads = os.environ["PARLAY_NUM_THREADS"]
        name = f"dbscan (Wang et al.) {threads} threads"
        out.append(Contender(case, name, wang, spins_after=True, check=wang_noise))
    return out


def _nearest_cases(cloud: npt.NDArray[np.float64]) -> list[Contender]:
    from scipy.spatial import cKDTree

    case = f"nearest 4 joints n={len(cloud)}"
    queries = np.array([[-1.0, 0.0, 0.95], [-0.55, 0.1, 1.35], [-0.05, 0.0, 1.1], [0.0, 0.0, 1.0]])

    def matrix_trick() -> npt.NDArray[np.intp]:
        d2 = (cloud**2).sum(1)[:, None] - 2.0 * cloud @ queries.T + (queries**2).sum(1)
        nearest: npt.NDArray[np.intp] = np.argmin(d2, axis=0)
        return nearest

    tree = cKDTree(cloud)
    ours = geometry.nearest_points(cloud, queries)
    same = "indices identical" if np.array_equal(ours[2], tree.query(queries)[1]) else "DIFFER"
    return [
        Contender(case, "mldenv", lambda: geometry.nearest_points(cloud, queries)),
        Contender(
            case,
            "NumPy matrix trick",
            matrix_trick,
            "same indices" if np.array_equal(matrix_trick(), ours[2]) else "other indices",
        ),
        Contender(case, "SciPy cKDTree build + query", lambda: cKDTree(cloud).query(queries), same),
        Contender(case, "SciPy cKDTree query only", lambda: tree.query(queries)),
    ]


def _transform_cases(cloud: npt.NDArray[np.float64]) -> list[Contender]:
    case = f"transform n={len(cloud)}"
    m = geometry.pose_to_matrix([1.0, -0.5, 0.3], [0.1, 0.2, 0.3, 0.9])
    r, t = m[:3, :3], m[:3, 3]
    same = np.allclose(geometry.transform_points(m, cloud), cloud @ r.T + t, atol=1e-12)
    return [
        Contender(case, "mldenv", lambda: geometry.transform_points(m, cloud)),
        Contender(
            case, "NumPy points @ R.T + t", lambda: cloud @ r.T + t, "agrees" if same else "DIFFERS"
        ),
    ]


def run_geometry(
    sizes: list[int], eps_values: list[float], repeat: int, budget: float
) -> list[Row]:
    """All geometry cases; each row's ratio is its median over mldenv's in the same case."""
    contenders: list[Contender] = []
    for n in sizes:
        cloud = cell_cloud(n, seed=n)
        for eps in eps_values:
            contenders += _dbscan_cases(cloud, eps)
        contenders += _nearest_cases(cloud)
        contenders += _transform_cases(cloud)
    # Fast calls get more runs, so every median rests on enough samples.
    order = [c for c in contenders if not c.spins_after] + [c for c in contenders if c.spins_after]
    timed = {}
    for c in order:
        if c.check is not None:
            c.note = c.check()
        runs = repeat if c.case.startswith("dbscan") else repeat * 20
        timed[id(c)] = median_time(c.run, runs, budget)
    rows = [Row(c.case, c.name, timed[id(c)], note=c.note) for c in contenders]
    for r in rows:
        if r.contender == "mldenv" and r.case.startswith("nearest"):
            n = int(r.case.rsplit("=", 1)[1])
            r.note = f"{r.median_s / n * 1e9:.2f} ns per cloud point"
    ours = {r.case: r.median_s for r in rows if r.contender == "mldenv"}
    for r in rows:
        r.ratio = r.median_s / ours[r.case]
    return rows


def format_table(rows: list[Row]) -> str:
    lines = [
        "| case | contender | median | peer / mldenv | note |",
        "|---|---|---:|---:|---|",
    ]
    for r in rows:
        ratio = "1 (reference)" if r.contender == "mldenv" else f"{r.ratio:.1f}x"
        lines.append(f"| {r.case} | {r.contender} | {fmt_time(r.median_s)} | {ratio} | {r.note} |")
    return "\n".join(lines)
