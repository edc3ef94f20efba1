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
import math
import os
from collections.abc import Callable, Iterator
from concurrent import futures
from concurrent.futures import Executor, Future
from contextlib import AbstractContextManager, contextmanager
from types import ModuleType
from typing import Any, TypeVar

__all__ = [
    "LOOPBACK_ENV",
    "RayExecutor",
    "check_cpus",
    "check_reservation",
    "import_ray",
    "ray_session",
]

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
    listening on the loopback interface only, without its dashboard and usage reporting,
    whatever ``RAY_ADDRESS`` or a running ``ray start`` say; yields the ``ray`` module and
    on exit stops what it started. A Ray the caller started is used as it is and left
    running.
    """
    if address is not None and num_cpus is not None:
        raise ValueError("num_cpus is for the embedded Ray: a cluster has its own")
    if num_cpus is not None and num_cpus < 1:
        raise ValueError(f"num_cpus must be >= 1, got {num_cpus}")
    if address is not None and not address:
        raise ValueError("address must name a Ray cluster (host:port or 'auto')")
    ray = import_ray()
    started = not ray.is_initialized()
    if started and address is None:
        with _one_machine():
            ray.init(
                address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=False
            )
    elif started:
        ray.init(address=address, log_to_driver=False)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


#: What the embedded Ray's processes read from the environment when they start.
ONE_MACHINE_ENV = {LOOPBACK_ENV: "0", "RAY_USAGE_STATS_ENABLED": "0"}


@contextmanager
def _one_machine() -> Iterator[None]:
    """Ray in one-machine mode while the block runs: :data:`ONE_MACHINE_ENV` for the
    processes Ray starts, and the value Ray read from :data:`LOOPBACK_ENV` when it was
    imported (a caller may have imported Ray before this package set it), all restored
    after."""
    from ray._private import ray_constants

    before_env = {k: os.environ.get(k) for k in ONE_MACHINE_ENV}
    before = ray_constants.ENABLE_RAY_CLUSTER
    os.environ.update(ONE_MACHINE_ENV)
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        for key, value in before_env.items():
            if value is None:
                del os.environ[key]
            else:
                os.environ[key] = value


def check_cpus(cpus: float, name: str) -> None:
    """``ValueError`` naming ``name`` unless ``cpus`` is a positive finite number; checked
    before Ray starts."""
    if not 0 < cpus < math.inf:
        raise ValueError(f"{name} must be a positive number, got {cpus}")


def check_reservation(ray: ModuleType, address: str | None, cpus: float, name: str) -> float:
    """The CPUs of the Ray ``ray`` is connected to; ``ValueError`` naming ``name`` if a
    local Ray (``address`` None) has fewer than one task reserves (``cpus``): the task
    would wait for ever. On a cluster it waits for the autoscaler to add a node."""
    have = float(ray.cluster_resources().get("CPU", 0))
    if address is None and have < cpus:
        raise ValueError(f"{name} ({cpus:g}) is more than the local Ray's {have:g} CPUs")
    return have


class RayExecutor(Executor):
    """Runs each submitted call as a Ray task of ``cpus_per_run`` CPUs on the cluster at
    ``address`` (``None``: an embedded local Ray of ``num_cpus`` CPUs, by default as many
    as this machine has), started on construction and stopped by :meth:`shutdown`.

    Raises ``ValueError`` if ``cpus_per_run`` is not a positive finite number, or if the
    embedded Ray has fewer CPUs than one run reserves (its task would wait for ever). On a
    cluster, a reservation no node holds waits for the autoscaler to add one.
    """

    def __init__(
        self, address: str | None = None, cpus_per_run: float = 1.0, num_cpus: int | None = None
    ) -> None:
        check_cpus(cpus_per_run, "cpus_per_run")
        self.cpus_per_run = cpus_per_run
        running = import_ray().is_initialized()
        self._session: AbstractContextManager[ModuleType] | None = ray_session(address, num_cpus)
        self._ray = self._session.__enter__()
        self._refs: list[Any] = []
        self._futures: list[Future[Any]] = []
        try:
            cpus = check_reservation(self._ray, address, cpus_per_run, "cpus_per_run")
        except ValueError:
            self.shutdown()
            raise
        if running:
            self._where = f"the Ray this process runs, of {_cpus(cpus)}"
        elif address is None:
            self._where = f"a local Ray of {_cpus(cpus)}"
        else:
            self._where = f"the Ray cluster at {address}"
        self._tasks: dict[Callable[..., Any], Any] = {}

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        if self._session is None:
            raise RuntimeError("cannot submit to a RayExecutor after shutdown()")
        task = self._tasks.get(fn)
        if task is None:
            task = self._ray.remote(num_cpus=self.cpus_per_run, max_calls=1)(fn)
            self._tasks[fn] = task
        ref = task.remote(*args, **kwargs)
        future: Future[T] = ref.future()
        self._refs.append(ref)
        self._futures.append(future)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stops the Ray this executor started once every submitted task is done;
        ``cancel_futures`` first cancels those not done, ending the worker processes of
        those running (each has its own; a run ended so resumes from its checkpoint when
        started again). Stopping Ray would lose the tasks, so this waits for them whatever
        ``wait`` says."""
        if self._session is None:
            return
        if cancel_futures:
            for ref, future in zip(self._refs, self._futures, strict=True):
                if not future.done():
                    self._ray.cancel(ref, force=True)
        futures.wait(self._futures)
        started, self._session = self._session, None
        started.__exit__(None, None, None)

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        # A failed run or an interrupt ends the command now, not after the other runs.
        self.shutdown(cancel_futures=exc_type is not None)

    def __str__(self) -> str:
        return f"each run a Ray task of {_cpus(self.cpus_per_run)} on {self._where}"


def _cpus(n: float) -> str:
    return f"{n:g} CPU" + ("" if n == 1 else "s")
