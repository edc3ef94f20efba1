"""The env suite: env steps per second, simulated seconds per wall second and the share
of a step in PyBullet's stepping, for both mldenv envs and panda-gym's
``PandaReachJoints-v3``, in alternating blocks in the same process."""

from __future__ import annotations

from typing import Any

from mldenv.bench.timing import ENV_ROUNDS, EnvRunner, alternate, optional
from mldenv.sim.simulation import quiet_native_output

__all__ = ["run_env"]


def run_env(steps: int) -> str:
    """Env steps per second, simulated seconds per wall second and the physics share, for
    both mldenv envs and panda-gym's PandaReachJoints-v3, in alternating blocks in the same
    process."""
    import gymnasium as gym

    from mldenv.envs.parallel import parallel_env

    names = {
        "single": "mldenv/SharedWorkspace-v0 (privileged, person, idle mate)",
        "parallel": "mldenv.parallel_env (both arms)",
        "panda": "panda-gym PandaReachJoints-v3",
    }
    envs: dict[str, Any] = {}
    runners: dict[str, EnvRunner] = {}
    periods: dict[str, float] = {}
    try:
        envs["single"] = gym.make("mldenv/SharedWorkspace-v0")
        runners["single"] = EnvRunner(envs["single"], envs["single"].unwrapped.world.sim)
        periods["single"] = envs["single"].unwrapped.world.config.control_period
        envs["parallel"] = parallel_env()
        runners["parallel"] = EnvRunner(envs["parallel"], envs["parallel"].world.sim, True)
        periods["parallel"] = envs["parallel"].world.config.control_period
        if optional("panda_gym") is not None:
            # panda-gym connects its own PyBullet client, which prints its arguments.
            with quiet_native_output():
                envs["panda"] = gym.make("PandaReachJoints-v3")
            runners["panda"] = EnvRunner(envs["panda"], envs["panda"].unwrapped.sim)
            periods["panda"] = envs["panda"].unwrapped.sim.dt
        for runner in runners.values():
            runner.warm_up()
        alternate(runners, steps, ENV_ROUNDS)
    finally:
        for env in envs.values():
            env.close()
    ref = runners["panda"].rate * periods["panda"] if "panda" in runners else None
    lines = [
        "| env | steps/s | simulated s per wall s | vs panda-gym | share in stepSimulation |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, r in runners.items():
        simulated = r.rate * periods[key]
        ratio = f"{simulated / ref:.2f}x" if ref else "n/a"
        lines.append(
            f"| {names[key]} | {r.rate:.0f} | {simulated:.1f} | {ratio} | {r.physics_share:.0%} |"
        )
    return "\n".join(lines)
