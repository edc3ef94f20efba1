"""The camera's faults: the seeded fault process against the figures worked by hand (the
share of periods a loss starts in, its length in periods, frozen frames, the failure for
good), a late frame showing the person where the walk had them then, and bad options
named."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv.sensing.faults import FAULTS, FRAME_STATES, FaultProcess, SensorFaults
from mldenv.sim.people import body_distances
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace

PERIOD = 0.3


def states(faults: SensorFaults, n: int, seed: int = 0) -> list[tuple[str, float]]:
    process = FaultProcess(faults, PERIOD)
    process.reset(seed)
    return [process.next(k * PERIOD) for k in range(n)]


def runs(seq: list[str], state: str) -> list[int]:
    """The lengths of the runs of ``state`` in ``seq``."""
    out, n = [], 0
    for s in [*seq, ""]:
        if s == state:
            n += 1
        elif n:
            out.append(n)
            n = 0
    return out


def test_losses_start_as_often_and_last_as_long_as_drawn() -> None:
    # Rare losses, so that one seldom starts in the period right after another (the two
    # would make one run).
    seq = [s for s, _ in states(SensorFaults(lost=0.02, burst=1.0), 200_000)]
    lengths = runs(seq, "lost")
    # A loss starts in one period in fifty of those not lost already.
    assert len(lengths) / (seq.count("ok") + len(lengths)) == pytest.approx(0.02, rel=0.07)
    # Its length L ~ U(0, 1) s covers ceil(max(0.3, L) / 0.3) periods: 1, 2, 3 with
    # probability 0.3 each, 4 with 0.1.
    counts = np.bincount(lengths, minlength=5)[1:] / len(lengths)
    np.testing.assert_allclose(counts[:4], [0.3, 0.3, 0.3, 0.1], atol=0.025)
    assert counts[4:].sum() < 0.03
    assert seq[0] == "ok"


def test_frozen_frames_and_a_failure_for_good() -> None:
    seq = [s for s, _ in states(SensorFaults(frozen=0.2), 20_000)]
    assert seq.count("frozen") / len(seq) == pytest.approx(0.2, rel=0.05)
    failing = states(SensorFaults(fails_at=1.5), 20)
    assert [s for s, _ in failing] == ["ok"] * 5 + ["failed"] * 15
    assert set(FRAME_STATES) == {"ok", "lost", "frozen", "failed"}


def test_latency_and_jitter_are_each_frames_delay() -> None:
    delays = np.array([d for s, d in states(SensorFaults(latency=0.1, jitter=0.05), 5000)])
    assert delays.min() >= 0.1 and delays.max() <= 0.15
    assert delays.mean() == pytest.approx(0.125, abs=0.002)
    assert states(FAULTS["late"], 50, seed=3) == states(FAULTS["late"], 50, seed=3)
    assert states(FAULTS["lost"], 50, seed=3) != states(FAULTS["lost"], 50, seed=4)


def test_a_late_frame_shows_the_person_where_they_were() -> None:
    late = 0.2
    w = Workspace(
        WorkspaceConfig(
            dynamics="kinematic",
            obstacle_source="camera_labels",
            scenario="crossing",
            sensor_faults=SensorFaults(latency=late),
        )
    )
    try:
        w.reset(np.random.default_rng(5))
        checked = 0
        for _ in range(30):
            w.advance({})
            cloud, _ = w.person_cloud()
            walk, start = w.walks[0], w.starts[0]
            (x, y), heading, present = walk.position(w.t - late - start)
            (x1, y1), _, _ = walk.position(w.t - start)
            if not present or len(cloud) < 20 or np.hypot(x1 - x, y1 - y) < 0.1:
                continue
            then = np.eye(4)
            then[:2, :2] = [[np.cos(heading), -np.sin(heading)], [np.sin(heading), np.cos(heading)]]
            then[:2, 3] = (x, y)
            now = w.dynamics.people_poses()[0]
            # The frame's human points lie on the body as it stood `late` ago, not now.
            assert np.abs(body_distances([then], cloud)).max() < 0.02
            assert np.abs(body_distances([now], cloud)).max() > 0.05
            assert w.sensor_status().frame_age == pytest.approx(late)
            checked += 1
        assert checked >= 3
    finally:
        w.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"lost": 1.0}, "sensor_faults.lost must be in"),
        ({"frozen": -0.1}, "sensor_faults.frozen"),
        ({"latency": float("nan")}, "sensor_faults.latency"),
        ({"burst": -1.0}, "sensor_faults.burst"),
        ({"jitter": True}, "sensor_faults.jitter"),
        ({"fails_at": -2.0}, "sensor_faults.fails_at"),
    ],
)
def test_bad_faults_are_named(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SensorFaults(**options)


def test_faults_and_scanners_only_where_they_act() -> None:
    with pytest.raises(ValueError, match="sensor faults must be one of"):
        WorkspaceConfig(obstacle_source="camera_labels", sensor_faults="smoke")
    with pytest.raises(ValueError, match="sensor_faults are the camera's"):
        WorkspaceConfig(sensor_faults="lost")
    with pytest.raises(ValueError, match="scanner feeds the monitor"):
        WorkspaceConfig(obstacle_source="camera_labels", scanner=True)
    with pytest.raises(ValueError, match="scanner feeds the monitor"):
        WorkspaceConfig(shield="ssm", scanner=True)
    cfg = WorkspaceConfig(obstacle_source="pointnet", shield="ssm", sensor_faults="late")
    assert cfg.faults == FAULTS["late"] and cfg.scanners is None
