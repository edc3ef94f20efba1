"""The perception suite: env steps per second per obstacle source, with the share of a
step in each stage (physics, render, de-projection and crop, PointNet, DBSCAN, features),
and the shipped segmenter's inference time against the paper's PointNet in the same run."""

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
        inference = _inference(points)
    except FileNotFoundError:
        return table
    return f"{table}\n\n{inference}"


def _inference(points: int) -> str:
    """The shipped segmenter's time per cloud (its inputs computed, the self filter run)
    against the paper's PointNet of the same layers on coordinates alone (the network of
    the checkpoint shipped before: its cost does not depend on its weights)."""
    import torch

    from mldenv.perception.generation import default_cell_field
    from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm
    from mldenv.sensing.segmenter import Segmenter, shipped_segmenter
    from mldenv.world.cellfield import ROBOT_CHANNELS

    shipped = Segmenter(
        shipped_segmenter(), field=default_cell_field(), robot_channels=ROBOT_CHANNELS
    )
    torch.manual_seed(0)
    paper = fold_batchnorm(PointNetSeg())
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-1.5, 1.5, (points, 3))
    joints = rng.uniform(-3.0, 3.0, (2, 6))
    timed = [
        (
            "PointNet on x, y, z (the paper's; the checkpoint shipped before)",
            lambda: paper.predict(cloud),
        ),
        (
            f"shipped: inputs {shipped.inputs!r}, self filter {shipped.self_filter} m",
            lambda: shipped.labels(cloud, joints),
        ),
    ]
    times = [median_time(fn, 20, 10.0) for _, fn in timed]
    lines = [
        f"Segmenter inference, {points} points (median of 20 calls):",
        "",
        "| segmenter | ms | against the paper's |",
        "|---|---:|---:|",
    ]
    lines += [
        f"| {name} | {t * 1e3:.1f} | {t / times[0]:.2f} |"
        for (name, _), t in zip(timed, times, strict=True)
    ]
    return "\n".join(lines)
