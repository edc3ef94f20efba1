"""What every benchmark suite shares: medians of repeated runs (alternating contenders, so
the machine's drift falls on all alike), timers wrapped around a call, random env steps in
alternating blocks with PyBullet's stepping timed, and the host every absolute time is
given with."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "ENV_ROUNDS",
    "SETTLE_S",
    "EnvRunner",
    "alternate",
    "alternating_medians",
    "fmt_time",
    "machine",
    "median_time",
    "optional",
    "time_calls",
    "timed_physics",
]

#: Pause before each contender: OpenMP and parlay worker threads of the previous one spin
#: for a while after returning and would steal the cores from the next.
SETTLE_S = 0.3
#: Alternating blocks of env steps when env speeds are compared (one episode each by default).
ENV_ROUNDS = 5


def median_time(fn: Callable[[], Any], repeat: int, budget_s: float) -> float:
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


def alternating_medians(fns: Sequence[Callable[[], Any]], repeat: int) -> list[float]:
    """Median wall time of each of ``fns`` over ``repeat`` rounds that call each once in
    turn (after one warm-up round), so that the machine's drift falls on all alike."""
    time.sleep(SETTLE_S)
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for fn, spent in zip(fns, times, strict=True):
            t0 = time.perf_counter()
            fn()
            spent.append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def optional(name: str) -> Any | None:
    try:
        return __import__(name)
    except ImportError:
        return None


def time_calls(obj: Any, name: str, spent: list[float]) -> None:
    """Wraps ``obj.name`` so the seconds spent in it add up in ``spent[0]``."""
    inner = getattr(obj, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    setattr(obj, name, timed)


def timed_physics(sim: Any) -> list[float]:
    """Wraps ``sim.step`` so the seconds spent in PyBullet's stepping add up in the list."""
    return timed(sim, "step")


def timed(obj: Any, name: str) -> list[float]:
    """Wraps the method ``name`` of ``obj`` so the seconds spent in it add up in the list."""
    spent = [0.0]
    inner = getattr(obj, name)

    def call(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = inner(*args, **kwargs)
        spent[0] += time.perf_counter() - t0
        return out

    setattr(obj, name, call)
    return spent


class EnvRunner:
    """Random steps on one env (seeded; resetting when its episodes end), with the wall
    seconds of the steps and the seconds spent in PyBullet's stepping adding up over every
    :meth:`run`, so blocks of several envs can alternate.

    ``parallel``: a PettingZoo ``ParallelEnv``; ``vector``: a Gymnasium ``VectorEnv``
    (autoresetting; a call steps every copy, and each copy's step counts). ``sim``: the
    PyBullet simulation whose stepping is timed (None: none is).
    """

    def __init__(self, env: Any, sim: Any, parallel: bool = False, vector: bool = False) -> None:
        self.env, self.parallel, self.vector = env, parallel, vector
        self.rng = np.random.default_rng(0)
        # Installed once: a wrapper per block would nest and slow every later block.
        self.physics = timed_physics(sim) if sim is not None else [0.0]
        self.wall = 0.0
        self.steps = 0
        env.reset(seed=0)
        self.physics[0] = 0.0

    def _action(self, space: Any) -> Any:
        return self.rng.uniform(space.low, space.high).astype(space.dtype)

    def run(self, steps: int) -> None:
        env = self.env
        t0 = time.perf_counter()
        for _ in range(steps):
            if self.parallel:
                if not env.agents:
                    env.reset()
                env.step({a: self._action(env.action_space(a)) for a in env.agents})
            elif self.vector:
                env.step(self._action(env.action_space))
            else:
                _, _, terminated, truncated, _ = env.step(self._action(env.action_space))
                if terminated or truncated:
                    env.reset()
        self.wall += time.perf_counter() - t0
        self.steps += steps * (self.env.num_envs if self.vector else 1)

    def warm_up(self, steps: int = 20) -> None:
        """Runs ``steps`` steps and forgets their times."""
        self.run(steps)
        self.wall, self.steps, self.physics[0] = 0.0, 0, 0.0

    @property
    def rate(self) -> float:
        """Env steps per wall second."""
        return self.steps / self.wall

    @property
    def physics_share(self) -> float:
        """Share of the wall time spent in PyBullet's stepping."""
        return self.physics[0] / self.wall


def alternate(runners: dict[str, EnvRunner], steps: int, rounds: int) -> None:
    """``steps`` steps of every runner in ``rounds`` alternating blocks: these machines
    drift by up to 2x within minutes, and alternating puts the drift on every env alike."""
    per = max(1, steps // rounds)
    for _ in range(rounds):
        for runner in runners.values():
            # rayon's workers spin a while after a render.
            time.sleep(SETTLE_S)
            runner.run(per)


def fmt_time(s: float) -> str:
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.2f} ms"
    return f"{s * 1e6:.1f} us"


def machine() -> str:
    """The host: processor, cores, Python and the numeric libraries' versions."""
    versions = [f"numpy {np.__version__}"]
    for name in ("sklearn", "scipy", "open3d"):
        mod = optional(name)
        if mod is not None:
            versions.append(f"{name} {mod.__version__}")
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; " + ", ".join(versions)
    )
