"""How closely the ``pointnet`` obstacle source follows ``camera_labels`` where it matters:
the per-joint person distances the arms perceive, step by step, in the stress scenarios.

Both sources read the same camera frame; they differ only in who labels its points (the
segmentation mask, or a segmenter). So each step captures one frame, labels it both
ways, finds the people in each labelling as the camera sources do (human points, DBSCAN;
:meth:`~mldenv.world.obstacles.CameraObstacles.clusters`) and measures, for each arm, the
distance from each of its four distance frames to the nearest person point. A step
*agrees* when every one of those 2 x 4 distances is within ``tolerance`` of the mask's
(or both see no one). Both arms follow the person-blind scripted controller: its motion
does not depend on what either source perceives, so both labellings see the same frames.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.sensing.segmenter import Segmenter, shipped_segmenter
from mldenv.sim.cell import AGENTS
from mldenv.world.cellfield import ROBOT_CHANNELS, cell_field
from mldenv.world.controllers import scripted_action
from mldenv.world.obstacles import CameraObstacles
from mldenv.world.workspace import Workspace

__all__ = ["STRESS", "agreement_summary", "joint_distances", "source_agreement"]

#: The scenarios with a person in the arms' way (the stress scenarios).
STRESS = ("in_the_way", "crossing", "lingering", "two_people")
#: Where the evaluation's episode seeds start (none a training run draws).
AGREEMENT_SEED = 20_000


def joint_distances(world: Workspace, people: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(A, 4) the distance from each arm's distance frames to the nearest of ``people``
    (M, 3) world points; infinite where there are none."""
    out = np.full((len(AGENTS), 4), np.inf)
    if len(people):
        for a, agent in enumerate(AGENTS):
            out[a] = geometry.nearest_points(people, world.distance_frames(agent))[1]
    return out


def _check(episodes: int, tolerance: float, scenarios: Sequence[str]) -> None:
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be finite and > 0, got {tolerance}")
    if not scenarios:
        raise ValueError("scenarios must name at least one scenario")


def source_agreement(
    model_path: str | os.PathLike[str] | None = None,
    scenarios: Sequence[str] = STRESS,
    episodes: int = 20,
    seed: int = AGREEMENT_SEED,
    tolerance: float = 0.03,
    camera_backend: str = "rust",
    self_filter: float | str | None = "model",
    **world: Any,
) -> dict[str, Any]:
    """Steps ``episodes`` seeded episodes of each scenario and compares the segmenter's
    per-joint person distances with the mask's (see the module docstring).

    Args:
        model_path: the segmenter's ``model.pt`` (None: the shipped one).
        scenarios: scenario names (:data:`mldenv.world.scenarios.SCENARIOS`).
        episodes: episodes per scenario, seeds ``seed, seed + 1, ...``.
        tolerance: metres.
        camera_backend: ``"rust"`` or ``"pybullet"``.
        self_filter: as :class:`~mldenv.sensing.segmenter.Segmenter`'s.
        world: further options of the cell (``dynamics``, ``speed_range``, ...).

    Returns:
        Per scenario and over all: ``steps``, ``agree`` (the share of steps that agree),
        ``agree_in_view`` (of the steps where the mask sees a person), ``steps_in_view``,
        ``worst`` (the largest difference of a finite pair, metres), ``missed`` and
        ``phantom`` (steps where only the mask, or only the segmenter, sees someone).
    """
    _check(episodes, tolerance, scenarios)
    pairs: dict[str, list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]] = {}
    for scenario in scenarios:
        env = SharedWorkspaceParallelEnv(
            obstacle_source="camera_labels",
            camera_backend=camera_backend,
            scenario=scenario,
            **world,
        )
        try:
            w = env.world
            source, sensor = w.obstacles, w.sensor
            if not isinstance(source, CameraObstacles) or sensor is None:
                raise TypeError("the camera_labels source must be a CameraObstacles")
            segmenter = Segmenter(
                shipped_segmenter() if model_path is None else model_path,
                field=cell_field(w.sim, w.cell),
                robot_channels=ROBOT_CHANNELS,
                self_filter=self_filter,
            )
            diffs = pairs[scenario] = []
            for i in range(episodes):
                env.reset(seed=seed + i)
                while env.agents:
                    cloud = sensor.capture()
                    joints = np.stack([w.joint_positions(a) for a in AGENTS])
                    mask = joint_distances(w, source.clusters(cloud.points, cloud.labels)[0])
                    labels = segmenter.labels(cloud.points, joints)
                    seen = joint_distances(w, source.clusters(cloud.points, labels)[0])
                    diffs.append((mask, seen))
                    env.step({a: scripted_action(w, a) for a in env.agents})
        finally:
            env.close()
    every = [p for ps in pairs.values() for p in ps]
    return {
        "tolerance": tolerance,
        "camera_backend": camera_backend,
        "scenarios": {s: agreement_summary(ps, tolerance) for s, ps in pairs.items()},
        "all": agreement_summary(every, tolerance),
    }


def agreement_summary(
    pairs: list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]], tolerance: float
) -> dict[str, Any]:
    """The agreement of (mask, segmenter) per-joint distances, (A, 4) each per step."""
    mask = np.array([m for m, _ in pairs])
    seen = np.array([s for _, s in pairs])
    finite = np.isfinite(mask) & np.isfinite(seen)
    # A pair where one side sees no one differs by infinity; where neither does, by 0.
    gap = np.zeros_like(mask)
    gap[finite] = np.abs(mask[finite] - seen[finite])
    gap[np.isinf(mask) != np.isinf(seen)] = np.inf
    agree = np.asarray((gap <= tolerance).all(axis=(1, 2)))
    mask_sees = np.asarray(np.isfinite(mask).any(axis=(1, 2)))
    seg_sees = np.asarray(np.isfinite(seen).any(axis=(1, 2)))
    return {
        "steps": len(pairs),
        "agree": float(agree.mean()),
        "steps_in_view": int(mask_sees.sum()),
        "agree_in_view": float(agree[mask_sees].mean()) if mask_sees.any() else float("nan"),
        "worst": float(gap[finite].max()) if finite.any() else 0.0,
        "missed": int((mask_sees & ~seg_sees).sum()),
        "phantom": int((~mask_sees & seg_sees).sum()),
    }
