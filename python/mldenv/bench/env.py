"""The env suite: env steps per second of mldenv's envs in both modes and of panda-gym's
``PandaReachJoints-v3``, with simulated seconds per wall second and the share of a step in
PyBullet's stepping; then N copies of the kinematic env batched in one vector env against
N separate ones; then the cost of a reset in each scenario against the default one; then
the speed and separation monitor's cost: the kinematic env with and without it in the
scenario that keeps it busiest (``in_the_way``), and the time spent in the monitor (its
people, its Rust verdicts, the scaling) as a share of the shielded step (the two runs'
steps differ: the shield changes where the arms go, and with it the cell's own work).
Each table's contenders run in alternating blocks in the same process."""

from __future__ import annotations

import time
from typing import Any

from mldenv.bench.timing import ENV_ROUNDS, EnvRunner, alternate, optional, timed
from mldenv.sim.simulation import quiet_native_output

__all__ = ["run_env"]

ENV_ID = "mldenv/SharedWorkspace-v0"


def run_env(steps: int, copies: int = 8) -> str:
    """The two tables of the module docstring, ``steps`` env steps per contender (the
    batched table: ``steps`` steps of each of the ``copies`` copies)."""
    tables = [_single(steps), _batched(steps, copies), _resets(steps // 4), _shield(steps)]
    return "\n\n".join(tables)


def _single(steps: int) -> str:
    import gymnasium as gym

    from mldenv.envs.parallel import parallel_env

    names = {
        "physics": f"{ENV_ID} physics (privileged, person, idle mate)",
        "kinematic": f"{ENV_ID} kinematic (privileged, person, idle mate)",
        "parallel": "mldenv.parallel_env physics (both arms)",
        "parallel_kinematic": "mldenv.parallel_env kinematic (both arms)",
        "panda": "panda-gym PandaReachJoints-v3",
    }
    envs: dict[str, Any] = {}
    runners: dict[str, EnvRunner] = {}
    periods: dict[str, float] = {}
    try:
        for key, dynamics in (("physics", "physics"), ("kinematic", "kinematic")):
            envs[key] = gym.make(ENV_ID, dynamics=dynamics)
            runners[key] = EnvRunner(envs[key], envs[key].unwrapped.world.sim)
            periods[key] = envs[key].unwrapped.world.config.control_period
        for key, dynamics in (("parallel", "physics"), ("parallel_kinematic", "kinematic")):
            envs[key] = parallel_env(dynamics=dynamics)
            runners[key] = EnvRunner(envs[key], envs[key].world.sim, parallel=True)
            periods[key] = envs[key].world.config.control_period
        if optional("panda_gym") is not None:
            # panda-gym connects its own PyBullet client, which prints its arguments.
            with quiet_native_output():
                envs["panda"] = gym.make("PandaReachJoints-v3")
            runners["panda"] = EnvRunner(envs["panda"], envs["panda"].unwrapped.sim)
            periods["panda"] = envs["panda"].unwrapped.sim.dt
        _race(runners, steps)
    finally:
        for env in envs.values():
            env.close()
    physics = runners["physics"].rate
    panda = runners["panda"].rate if "panda" in runners else None
    lines = [
        "| env | steps/s | vs physics | vs panda-gym | simulated s per wall s "
        "| share in stepSimulation |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for key, r in runners.items():
        vs_panda = f"{r.rate / panda:.2f}x" if panda else "n/a"
        lines.append(
            f"| {names[key]} | {r.rate:.0f} | {r.rate / physics:.2f}x | {vs_panda} | "
            f"{r.rate * periods[key]:.1f} | {r.physics_share:.0%} |"
        )
    return "\n".join(lines)


def _race(runners: dict[str, EnvRunner], steps: int) -> None:
    """Warms every runner up, then times them in alternating blocks."""
    for runner in runners.values():
        runner.warm_up()
    alternate(runners, steps, ENV_ROUNDS)


def _batched(steps: int, copies: int) -> str:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from mldenv.envs.vector import SharedWorkspaceVectorEnv

    names = {
        "separate": f"{copies} x {ENV_ID} kinematic in Gymnasium's SyncVectorEnv",
        "batched": f"SharedWorkspaceVectorEnv({copies}), one Rust step",
    }
    envs: dict[str, Any] = {
        "separate": SyncVectorEnv(
            [lambda: gym.make(ENV_ID, dynamics="kinematic")] * copies,
            autoreset_mode=AutoresetMode.SAME_STEP,
        ),
    }
    try:
        envs["batched"] = SharedWorkspaceVectorEnv(copies)
        runners = {k: EnvRunner(env, None, vector=True) for k, env in envs.items()}
        _race(runners, steps)
    finally:
        for env in envs.values():
            env.close()
    separate = runners["separate"].rate
    lines = [
        f"| {copies} copies, idle mates | env steps/s (all copies) | vs separate envs |",
        "|---|---:|---:|",
    ]
    for key, r in runners.items():
        lines.append(f"| {names[key]} | {r.rate:.0f} | {r.rate / separate:.2f}x |")
    return "\n".join(lines)


def _shield(steps: int) -> str:
    """Env steps per second of the kinematic env (one arm, and both arms in the parallel
    env) with and without ``shield="ssm"``, a person in the way."""
    import gymnasium as gym

    from mldenv.envs.parallel import parallel_env

    envs: dict[str, Any] = {}
    runners: dict[str, EnvRunner] = {}
    spent: dict[str, list[float]] = {}
    try:
        for shield in (None, "ssm"):
            key = f"{ENV_ID} kinematic" + (", ssm" if shield else "")
            envs[key] = gym.make(ENV_ID, dynamics="kinematic", scenario="in_the_way", shield=shield)
            runners[key] = EnvRunner(envs[key], None)
            key = "mldenv.parallel_env kinematic (both arms)" + (", ssm" if shield else "")
            envs[key] = parallel_env(dynamics="kinematic", scenario="in_the_way", shield=shield)
            runners[key] = EnvRunner(envs[key], None, parallel=True)
        for key, runner in runners.items():
            runner.warm_up()
            if key.endswith(", ssm"):
                world = getattr(envs[key], "world", None) or envs[key].unwrapped.world
                spent[key] = timed(world, "_shielded")
        alternate(runners, steps, ENV_ROUNDS)
    finally:
        for env in envs.values():
            env.close()
    lines = [
        "| env (in_the_way) | steps/s | us per step | in the monitor, us per step "
        "| monitor's share of the step |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, r in runners.items():
        if key in spent:
            inside = spent[key][0] / r.steps
            cells = f"{inside * 1e6:.0f} | {inside * r.rate:.1%}"
        else:
            cells = "- | -"
        lines.append(f"| {key} | {r.rate:.0f} | {1e6 / r.rate:.0f} | {cells} |")
    return "\n".join(lines)


def _resets(resets: int, rounds: int = 5) -> str:
    """Microseconds per reset of a kinematic cell in each scenario (its walks drawn, the
    arms placed), the best of ``rounds`` alternating blocks of ``resets`` resets."""
    import numpy as np

    from mldenv.world.config import WorkspaceConfig
    from mldenv.world.scenarios import SCENARIOS
    from mldenv.world.workspace import Workspace

    worlds = {s: Workspace(WorkspaceConfig(dynamics="kinematic", scenario=s)) for s in SCENARIOS}
    best = dict.fromkeys(SCENARIOS, float("inf"))
    try:
        rngs = {s: np.random.default_rng(0) for s in SCENARIOS}
        for w, rng in zip(worlds.values(), rngs.values(), strict=True):
            w.reset(rng)  # the scenario's pools are worked out here, once per cell
        for _ in range(rounds):
            for s, w in worlds.items():
                t0 = time.perf_counter()
                for _ in range(max(resets, 1)):
                    w.reset(rngs[s])
                best[s] = min(best[s], (time.perf_counter() - t0) / max(resets, 1))
    finally:
        for w in worlds.values():
            w.close()
    base = best["default"]
    lines = [
        "| scenario (kinematic cell) | us per reset | vs default | extra per reset, us |",
        "|---|---:|---:|---:|",
    ]
    for s, t in best.items():
        lines.append(f"| {s} | {t * 1e6:.0f} | {t / base:.2f}x | {(t - base) * 1e6:+.0f} |")
    return "\n".join(lines)
