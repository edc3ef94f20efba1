"""Connecting to Ray, or starting the embedded one, and running the experiment's runs as
Ray tasks.

:class:`RayExecutor` is a :class:`concurrent.futures.Executor`: each ``submit`` is one Ray
task that reserves ``cpus_per_run`` CPUs, in a worker process of its own (``max_calls=1``:
no state of one run, such as PyBullet's connection or torch's generators, reaches the
next), and returns a :class:`~concurrent.futures.Future`. So
:func:`mldenv.learning.experiment.reproduce` runs the same ``_run`` on Ray as in its local
process pool, and the results land in the same directories.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from contextlib import AbstractContextManager, contextmanager
from types import ModuleType
from typing import Any, TypeVar

__all__ = ["LOOPBACK_ENV", "RayExecutor", "import_ray", "ray_session"]

T = TypeVar("T")

#: With this ``0``, Ray runs as one machine: its node address is the loopback one, and so
#: every server it starts (GCS, raylet, workers) listens on the loopback interface only.
#: The embedded Ray sets it while it starts.
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def import_ray() -> ModuleType:
    """The ``ray`` module, or an ``ImportError`` saying how to install the extra."""
    try:
        return importlib.import_module("ray")
    except ImportError as e:
        raise ImportError(
            'Ray is not installed: pip install "mldenv[ray]" (Ray Core, Tune and RLlib)'
        ) from e


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Connects to the Ray cluster at ``address`` (``host:port`` or ``auto``), or with
    ``address=None`` starts a local Ray of ``num_cpus`` CPUs (default: this machine's)
    listening on the loopback interface only, without its dashboard and usage reporting;
    yields the ``ray`` module and on exit stops what it started. A Ray the caller started
    is used as it is and left running.
    """
    if address is not None and num_cpus is not None:
        raise ValueError("num_cpus is for the embedded Ray: a cluster has its own")
    if num_cpus is not None and num_cpus < 1:
        raise ValueError(f"num_cpus must be >= 1, got {num_cpus}")
    if address is not None and not address:
        raise ValueError("address must name a Ray cluster (host:port or 'auto')")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray = import_ray()
    started = not ray.is_initialized()
    if started and address is None:
        with _one_machine():
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    elif started:
        ray.init(address=address, log_to_driver=False)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


@contextmanager
def _one_machine() -> Iterator[None]:
    """Ray in one-machine mode while the block runs: :data:`LOOPBACK_ENV` for the
    processes Ray starts, and the value Ray read from it when it was imported (a caller may
    have imported Ray before this package set it), both restored after."""
    from ray._private import ray_constants

    before_env, before = os.environ.get(LOOPBACK_ENV), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[LOOPBACK_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        if before_env is None:
            del os.environ[LOOPBACK_ENV]
        else:
            os.environ[LOOPBACK_ENV] = before_env


class RayExecutor(Executor):
    """Runs each submitted call as a Ray task of ``cpus_per_run`` CPUs on the cluster at
    ``address`` (``None``: an embedded local Ray of ``num_cpus`` CPUs, by default as many
    as this machine has), started on construction and stopped by :meth:`shutdown`.
    """

    def __init__(
        self, address: str | None = None, cpus_per_run: float = 1.0, num_cpus: int | None = None
    ) -> None:
        if not cpus_per_run > 0:
            raise ValueError(f"cpus_per_run must be > 0, got {cpus_per_run}")
        self.cpus_per_run = cpus_per_run
        self.address = address
        self._session: AbstractContextManager[ModuleType] | None = ray_session(address, num_cpus)
        self._ray = self._session.__enter__()
        self._tasks: dict[Callable[..., Any], Any] = {}
        self._pending: list[Any] = []

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        if self._session is None:
            raise RuntimeError("cannot submit to a RayExecutor after shutdown()")
        task = self._tasks.get(fn)
        if task is None:
            task = self._ray.remote(num_cpus=self.cpus_per_run, max_calls=1)(fn)
            self._tasks[fn] = task
        ref = task.remote(*args, **kwargs)
        self._pending.append(ref)
        future: Future[T] = ref.future()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """As :meth:`Executor.shutdown`: ``cancel_futures`` cancels the tasks not done,
        ``wait`` waits for the others; then stops the Ray this executor started."""
        if self._session is None:
            return
        pending = self._pending
        if pending:
            if cancel_futures:
                for ref in pending:
                    self._ray.cancel(ref)
            elif wait:
                self._ray.wait(pending, num_returns=len(pending))
        self._pending = []
        session, self._session = self._session, None
        session.__exit__(None, None, None)

    def __str__(self) -> str:
        where = (
            f"the Ray cluster at {self.address}"
            if self.address is not None
            else f"a local Ray of {_cpus(self._ray.cluster_resources().get('CPU', 0))}"
        )
        return f"each run a Ray task of {_cpus(self.cpus_per_run)} on {where}"


def _cpus(n: float) -> str:
    return f"{n:g} CPU" + ("" if n == 1 else "s")
