"""The profile suite: where a kinematic env step's time goes, as a user steps it through
``gym.make`` with random actions: the native calls into ``mldenv._core`` (each by name),
NumPy's and the other built-ins, and the Python around them (the share a one-call Rust
step would take over). cProfile's own cost falls on the Python calls, so the Python share
is an upper bound; the step's time without the profiler is printed beside it."""

from __future__ import annotations

import cProfile
import pstats
import time
from typing import Any

__all__ = ["profile_shares", "run_profile"]

#: The module whose native calls are the Rust side.
NATIVE = "mldenv._core"


def _step_loop(env: Any, actions: list[Any]) -> None:
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()


def profile_shares(steps: int, seed: int = 0) -> dict[str, Any]:
    """Per env step, microseconds: ``plain`` (no profiler), then profiled: ``rust`` (per
    native function, by name), ``numpy`` and ``builtins`` (the other C calls), ``python``
    (the rest). The random actions are drawn before the loops."""
    # The env is registered by the package's import, which this module's own implies.
    import gymnasium as gym

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    env: Any = gym.make("mldenv/SharedWorkspace-v0", dynamics="kinematic")
    try:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        actions = [env.action_space.sample() for _ in range(steps)]
        _step_loop(env, actions[:200])
        t0 = time.perf_counter()
        _step_loop(env, actions)
        plain = (time.perf_counter() - t0) / steps
        profiler = cProfile.Profile()
        profiler.enable()
        _step_loop(env, actions)
        profiler.disable()
    finally:
        env.close()
    stats: dict[tuple[str, int, str], tuple[Any, ...]] = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    rust: dict[str, float] = {}
    numpy = other = 0.0
    for (file, _, name), v in stats.items():
        if file != "~":
            continue
        if NATIVE in name:
            rust[name] = rust.get(name, 0.0) + v[2]
        elif "numpy" in name:
            numpy += v[2]
        else:
            other += v[2]
    total = sum(v[2] for v in stats.values())
    python = total - sum(rust.values()) - numpy - other
    per = 1e6 / steps
    return {
        "plain": plain * 1e6,
        "rust": {k: t * per for k, t in sorted(rust.items(), key=lambda kv: -kv[1])},
        "numpy": numpy * per,
        "builtins": other * per,
        "python": python * per,
    }


def _native_name(name: str) -> str:
    """``<method 'advance' of 'mldenv._core.KinematicCells' objects>`` -> its short name."""
    if "method '" in name:
        method = name.split("'")[1]
        owner = name.split("'")[3].rsplit(".", 1)[-1]
        return f"{owner}.{method}"
    return name.rsplit(".", 1)[-1].rstrip(">")


def run_profile(steps: int) -> str:
    """The profile as a table: each share of the profiled step, the native calls by name."""
    p = profile_shares(steps)
    rust = sum(p["rust"].values())
    accounted = rust + p["numpy"] + p["builtins"] + p["python"]
    lines = [
        f"Kinematic env step through gym.make, {steps:,} random steps: {p['plain']:.0f} us "
        f"without the profiler, {accounted:.0f} us profiled.",
        "",
        "| part | us per step | share |",
        "|---|---:|---:|",
    ]
    parts = [
        ("Rust (mldenv._core), all calls", rust),
        ("NumPy's built-ins", p["numpy"]),
        ("other built-ins", p["builtins"]),
        ("Python", p["python"]),
    ]
    lines += [f"| {name} | {t:.0f} | {t / accounted:.0%} |" for name, t in parts]
    lines += ["", "| Rust call | us per step |", "|---|---:|"]
    lines += [f"| `{_native_name(k)}` | {t:.1f} |" for k, t in p["rust"].items() if t >= 0.5]
    return "\n".join(lines)
