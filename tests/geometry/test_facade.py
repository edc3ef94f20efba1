"""The geometry package's face: every name the single-module facade exported is still
``mldenv.geometry.NAME``, each defined once in the module of its kernel family, and no
module of the package grows past the length a reader can hold."""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path

import pytest

from mldenv import geometry

#: Every public name of mldenv.geometry when it was one module (0.14.0); none may go.
NAMES = """
CONTACT_KINDS DEFAULT_LINK_SAMPLES DEFAULT_REWARD_WEIGHTS STOP_GAP ArmModel CellField
KinematicCells ObstacleFeatures PinholeCamera PrimitiveKind RayScene RewardCase
SeparationMonitor Solid Verdicts axis_frame body_distances dbscan deproject
invert_transform matrix_to_pose nearest_points nearest_points_per_cluster
obstacle_features obstacle_features_batch piecewise_reward piecewise_reward_batch
piecewise_reward_case point_capsule_distance point_segment_distance pose_to_matrix
poses_to_matrices render_depth sample_link sample_links transform_points world_to_base
""".split()
MODULES = sorted(
    p.stem for p in Path(geometry.__file__).parent.glob("*.py") if not p.stem.startswith("_")
)


@pytest.mark.parametrize("name", NAMES)
def test_every_name_of_the_old_facade_is_importable(name: str) -> None:
    namespace: dict[str, object] = {}
    exec(f"from mldenv.geometry import {name}", namespace)
    assert namespace[name] is getattr(geometry, name)
    assert name in geometry.__all__


def test_the_facade_exports_exactly_what_its_modules_export() -> None:
    exported: dict[str, str] = {}
    for stem in MODULES:
        module = importlib.import_module(f"mldenv.geometry.{stem}")
        for name in module.__all__:
            assert name not in exported, f"{name} in both {exported.get(name)} and {stem}"
            exported[name] = stem
            assert getattr(geometry, name) is getattr(module, name)
    assert sorted(exported) == sorted(geometry.__all__)
    assert set(NAMES) <= set(exported)


@pytest.mark.parametrize("stem", MODULES)
def test_each_module_is_at_most_500_lines(stem: str) -> None:
    module = importlib.import_module(f"mldenv.geometry.{stem}")
    lines = len(inspect.getsource(module).splitlines())
    assert lines <= 500, f"mldenv.geometry.{stem} has {lines} lines"
