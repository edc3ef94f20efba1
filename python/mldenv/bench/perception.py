"""The perception suite: env steps per second per obstacle source, with the share of a
step in each stage (physics, render, de-projection and crop, PointNet, DBSCAN, features),
and PointNet's inference time."""

from __future__ import annotations

from typing import Any

import numpy as np

from mldenv import geometry
from mldenv.bench.timing import EnvRunner, median_time, time_calls

__all__ = ["run_perception"]


def run_perception(
    steps: int, sources: list[str], points: int, camera_backend: str = "rust"
) -> str:
    """Env steps per second per obstacle source, with the share of a step in each stage
    (physics, render, de-projection and crop, PointNet, DBSCAN, features), and PointNet's
    inference time on a cloud of ``points``."""
    import gymnasium as gym

    stages = ("physics", "render", "de-projection", "PointNet", "DBSCAN", "features")
    lines = [
        "| source | steps/s | " + " | ".join(stages) + " | rest |",
        "|---|---:|" + "---:|" * (len(stages) + 1),
    ]
    saved = {n: getattr(geometry, n) for n in ("dbscan", "obstacle_features")}
    for source in sources:
        env: Any = gym.make(
            "mldenv/SharedWorkspace-v0", obstacle_source=source, camera_backend=camera_backend
        )
        world = env.unwrapped.world
        spent = {name: [0.0] for name in stages}
        runner = EnvRunner(env, world.sim)
        if world.sensor is not None:
            time_calls(world.sensor.camera, "capture", spent["render"])
            time_calls(world.sensor, "cloud", spent["de-projection"])
        if getattr(world.obstacles, "segmenter", None) is not None:
            time_calls(world.obstacles, "segmenter", spent["PointNet"])
        time_calls(geometry, "dbscan", spent["DBSCAN"])
        time_calls(geometry, "obstacle_features", spent["features"])
        try:
            runner.warm_up()
            for v in spent.values():
                v[0] = 0.0
            runner.run(steps)
        finally:
            for n, fn in saved.items():
                setattr(geometry, n, fn)
            env.close()
        wall = runner.wall
        spent["physics"] = runner.physics
        # The cloud's time includes nothing of the render; PointNet and DBSCAN run inside
        # the obstacle source, after the cloud.
        shares = [spent[n][0] / wall for n in stages]
        cells = " | ".join(f"{x:.0%}" for x in shares)
        lines.append(f"| {source} | {steps / wall:.0f} | {cells} | {1 - sum(shares):.0%} |")
    table = "\n".join(lines)
    try:
        from mldenv.sensing.segmenter import Segmenter, shipped_segmenter

        seg = Segmenter(shipped_segmenter())
    except FileNotFoundError:
        return table
    cloud = np.random.default_rng(0).uniform(-1.5, 1.5, (points, 3))
    t = median_time(lambda: seg.labels(cloud), 20, 10.0)
    return f"{table}\n\nPointNet inference, {points} points: {t * 1e3:.1f} ms (median of 20)"
