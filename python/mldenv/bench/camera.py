"""The camera suite: frame times of TinyRenderer against the Rust ray caster at three
image sizes, and a ``camera_labels`` env step against a privileged one with each
backend."""

from __future__ import annotations

from typing import Any

import numpy as np

from mldenv.bench.timing import ENV_ROUNDS, EnvRunner, alternate, alternating_medians, fmt_time

__all__ = ["run_camera"]


def run_camera(frames: int, steps: int) -> str:
    """Frame times of TinyRenderer against the Rust ray caster (pose reads included) at
    three image sizes, and a ``camera_labels`` env step against a privileged one, with
    each backend, in one process."""
    import gymnasium as gym

    from mldenv.sensing.camera import Camera, CameraConfig
    from mldenv.sensing.raycam import GEOMETRIES, RayCamera
    from mldenv.sensing.tinyrenderer import DepthCamera
    from mldenv.world.config import WorkspaceConfig
    from mldenv.world.workspace import Workspace

    w = Workspace(WorkspaceConfig())
    rng = np.random.default_rng(0)
    w.reset(rng)
    for arm in w.cell.robots.values():
        arm.reset(rng.uniform(arm.lower, arm.upper))
    w.people[0].place((-0.6, -1.4), 0.5)
    lines = [
        "| image | TinyRenderer | Rust, collision shapes | vs TinyRenderer | Rust, visual shapes "
        "| vs TinyRenderer |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    try:
        for width, height in ((160, 120), (320, 240), (640, 480)):
            cfg = CameraConfig(width=width, height=height)
            cams: list[Camera] = [DepthCamera(w.sim, cfg)]
            cams += [RayCamera(w.sim, cfg, g) for g in GEOMETRIES]
            tiny, *ray = alternating_medians([c.capture for c in cams], frames)
            lines.append(
                f"| {width} x {height} | {fmt_time(tiny)} | {fmt_time(ray[0])} | "
                f"{tiny / ray[0]:.1f}x | {fmt_time(ray[1])} | {tiny / ray[1]:.1f}x |"
            )
    finally:
        w.close()
    lines += ["", "| env step (160 x 120) | steps/s | time vs privileged |", "|---|---:|---:|"]
    cases: dict[str, dict[str, Any]] = {
        "privileged": {},
        "camera_labels, rust": {"obstacle_source": "camera_labels", "camera_backend": "rust"},
        "camera_labels, pybullet": {
            "obstacle_source": "camera_labels",
            "camera_backend": "pybullet",
        },
    }
    envs: dict[str, Any] = {}
    runners: dict[str, EnvRunner] = {}
    try:
        for name, kwargs in cases.items():
            envs[name] = gym.make("mldenv/SharedWorkspace-v0", **kwargs)
            runners[name] = EnvRunner(envs[name], envs[name].unwrapped.world.sim)
            runners[name].warm_up()
        alternate(runners, steps, ENV_ROUNDS)
    finally:
        for env in envs.values():
            env.close()
    rates = {name: r.rate for name, r in runners.items()}
    for name, rate in rates.items():
        lines.append(f"| {name} | {rate:.0f} | {rates['privileged'] / rate:.2f}x |")
    return "\n".join(lines)
