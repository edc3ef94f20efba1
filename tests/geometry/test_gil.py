"""dbscan releases the GIL: other Python threads run while it works, and concurrent calls
give the single-threaded results."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from sklearn.cluster import DBSCAN

from mldenv.geometry import dbscan


@pytest.fixture(scope="module")
def large_cloud() -> np.ndarray:
    return np.random.default_rng(12345).uniform(0.0, 1.0, size=(300_000, 3))


def test_main_thread_runs_while_dbscan_works(large_cloud: np.ndarray) -> None:
    # The main thread spins a pure-Python loop, stamping the loop counter with the time on
    # every turn; the worker records when dbscan started and returned. Holding the GIL,
    # dbscan would stop the loop for its whole run: one gap in the stamps as long as the
    # call. Released, the loop keeps stamping throughout the call.
    started = threading.Event()
    done = threading.Event()
    window: dict[str, float] = {}
    result: dict[str, np.ndarray] = {}

    def work() -> None:
        started.wait()
        window["start"] = time.perf_counter()
        result["labels"] = dbscan(large_cloud, 0.05, 10)
        window["end"] = time.perf_counter()
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    stamps: list[float] = []
    counter = 0
    started.set()
    while not done.is_set():
        counter += 1
        stamps.append(time.perf_counter())
    worker.join()

    t = np.array(stamps)
    start, end = window["start"], window["end"]
    during = t[(t > start) & (t < end)]
    # The counter advanced a lot during the call ...
    assert counter == len(stamps)
    assert len(during) > 1000, len(during)
    # ... and kept advancing all through it: no stretch without a turn of the loop covers
    # more than half the call.
    edges = np.concatenate([[start], during, [end]])
    longest_gap = float(np.diff(edges).max())
    assert longest_gap < 0.5 * (end - start), (longest_gap, end - start)
    np.testing.assert_array_equal(result["labels"], dbscan(large_cloud, 0.05, 10))


def clouds() -> list[np.ndarray]:
    out = []
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        centers = rng.uniform(-1, 1, size=(6, 3))
        pts = centers[rng.integers(0, 6, size=15_000)] + rng.normal(0, 0.05, size=(15_000, 3))
        out.append(np.concatenate([pts, rng.uniform(-1.5, 1.5, size=(2_000, 3))]))
    return out


def test_two_threads_each_calling_dbscan() -> None:
    a, b = clouds()
    want_a = DBSCAN(eps=0.03, min_samples=6).fit_predict(a)
    want_b = DBSCAN(eps=0.03, min_samples=6).fit_predict(b)
    np.testing.assert_array_equal(dbscan(a, 0.03, 6), want_a)
    np.testing.assert_array_equal(dbscan(b, 0.03, 6), want_b)
    barrier = threading.Barrier(2)

    def run(points: np.ndarray) -> list[np.ndarray]:
        barrier.wait()
        return [dbscan(points, 0.03, 6) for _ in range(3)]

    with ThreadPoolExecutor(max_workers=2) as pool:
        fa, fb = pool.submit(run, a), pool.submit(run, b)
        got_a, got_b = fa.result(timeout=120), fb.result(timeout=120)
    for labels in got_a:
        np.testing.assert_array_equal(labels, want_a)
    for labels in got_b:
        np.testing.assert_array_equal(labels, want_b)


def test_two_threads_on_the_same_array(large_cloud: np.ndarray) -> None:
    # Both calls borrow the same (read-only) buffer at once.
    points = large_cloud[:100_000]
    want = dbscan(points, 0.04, 8)
    barrier = threading.Barrier(2)

    def run() -> np.ndarray:
        barrier.wait()
        return dbscan(points, 0.04, 8)

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(run) for _ in range(2)]
        results = [f.result(timeout=120) for f in futures]
    for labels in results:
        np.testing.assert_array_equal(labels, want)
    sub = points[:8_000]
    np.testing.assert_array_equal(
        dbscan(sub, 0.04, 8), DBSCAN(eps=0.04, min_samples=8).fit_predict(sub)
    )
