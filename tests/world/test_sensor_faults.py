"""The monitor when its camera fails it: the watchdog stops the arms at the first check
past its bound and holds them until a frame comes (both dynamics); with the floor
scanners the arms go on alone, touching no one; the scanners see who the camera does not
yet; a late camera's first frame shows who is there at the start; under every named
fault, with the scanners, no controller touches a person while it moves."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.sensing.faults import FAULTS, SensorFaults
from mldenv.sim.cell import AGENTS
from mldenv.world.controllers import fixed_controller
from mldenv.world.separation import SsmConfig

CAMERA = {"obstacle_source": "camera_labels", "shield": "ssm"}


def _episodes(
    episodes: int, scenario: str = "in_the_way", seed: int = 700, **world: Any
) -> list[list[dict[str, dict[str, Any]]]]:
    """Each seeded episode of both arms scripted: its steps' infos, and each step's
    period start and joint angles after it (``t``, ``q``)."""
    env = SharedWorkspaceParallelEnv(scenario=scenario, **CAMERA, **world)
    out = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            control = {a: fixed_controller("scripted", env.world, i) for a in AGENTS}
            steps = []
            while env.agents:
                t = env.world.t
                obs, _, terms, _, infos = env.step({a: control[a](a, obs[a]) for a in env.agents})
                for a, info in infos.items():
                    info["t"], info["q"] = t, env.world.joint_positions(a)
                    info["success"] = terms[a]
                steps.append(infos)
            out.append(steps)
    finally:
        env.close()
    return out


@pytest.mark.parametrize(("dynamics", "first_stop"), [("kinematic", 0.6), ("physics", 0.3)])
def test_the_watchdog_stops_the_arms_at_the_first_check_past_its_bound(
    dynamics: str, first_stop: float
) -> None:
    # The only frame is taken at 0 s; the bound, 0.5 s, passes at 0.5 s: the kinematic
    # mode checks at each period's start (0.6 s is the first past it), the physics mode
    # every 50 ms (its period from 0.3 s checks at 0.55 s).
    (steps,) = _episodes(
        1,
        scenario="default",
        dynamics=dynamics,
        sensor_faults=SensorFaults(fails_at=0.3),
        ssm=SsmConfig(watchdog=0.5),
    )
    stopped = [s for s in steps if s["robot_1"]["watchdog_stop"]]
    assert stopped and stopped[0]["robot_1"]["t"] == pytest.approx(first_stop)
    assert not any(s["robot_1"]["watchdog_stop"] for s in steps if s["robot_1"]["t"] < first_stop)
    # From the first full period past the bound on, the arms stand still (in the physics
    # mode, held by their motors against gravity, within a few milliradians).
    tolerance = 1e-9 if dynamics == "kinematic" else 0.02
    held = [s for s in steps if s["robot_1"]["t"] > first_stop + 0.1]
    assert len(held) > 3
    for a in AGENTS:
        q = np.array([s[a]["q"] for s in held])
        assert np.abs(q - q[0]).max() < tolerance
        assert all(s[a]["watchdog_stop"] for s in held)


def test_with_the_scanners_the_arms_go_on_when_the_camera_fails() -> None:
    fails = SensorFaults(fails_at=0.3)
    with_scanner = _episodes(8, dynamics="kinematic", sensor_faults=fails, scanner=True)
    moving = sum(s[a]["person_contacts_moving"] for e in with_scanner for s in e for a in s)
    assert moving == 0
    assert not any(s[a]["watchdog_stop"] for e in with_scanner for s in e for a in s)
    assert any(s[a]["scanner_returns"] > 0 for e in with_scanner for s in e for a in s)
    reached = sum(s[a]["success"] for e in with_scanner for s in e for a in s)
    blind = _episodes(8, dynamics="kinematic", sensor_faults=fails)
    assert sum(s[a]["success"] for e in blind for s in e for a in s) == 0
    assert reached >= 8


def test_the_scanners_see_a_person_the_camera_does_not_see_yet() -> None:
    # The operator comes to the table from beyond the overhead camera's view: for a while
    # they are near an arm with no point of them in the frame, and only the floor scanners
    # tell the monitor (a camera alone lets an arm run at them: docs/safety.md, Limits).
    episodes = _episodes(4, scenario="operator", dynamics="kinematic", scanner=True)
    infos = [s[a] for e in episodes for s in e for a in s]
    unseen = [
        i
        for i in infos
        if np.isinf(i["person_distances"]).all() and i["true_person_distance"] < 1.5
    ]
    assert unseen
    assert all(i["scanner_returns"] > 0 for i in unseen)
    assert sum(i["person_contacts_moving"] for i in infos) == 0


def test_a_late_frame_at_the_episodes_start_shows_who_is_already_there() -> None:
    # `in_the_way` begins with the person at the table. The first frame, taken 0.1 to
    # 0.15 s before the episode's start, shows them where it begins, as a fresh frame
    # does: a late camera must not start on an empty cell and let the arms run at them.
    envs = [SharedWorkspaceParallelEnv(scenario="in_the_way", dynamics="kinematic", **CAMERA)]
    envs.append(
        SharedWorkspaceParallelEnv(
            scenario="in_the_way", dynamics="kinematic", sensor_faults="late", **CAMERA
        )
    )
    try:
        seen, moving = [], 0
        for i in range(6):
            per_env = []
            for env in envs:
                obs, infos = env.reset(seed=700 + i)
                per_env.append([np.isfinite(infos[a]["person_distances"]).any() for a in AGENTS])
            seen.append(per_env)
            control = {a: fixed_controller("scripted", envs[1].world, i) for a in AGENTS}
            _, _, _, _, infos = envs[1].step({a: control[a](a, obs[a]) for a in AGENTS})
            moving += sum(infos[a]["person_contacts_moving"] for a in AGENTS)
    finally:
        for env in envs:
            env.close()
    assert all(fresh == late for fresh, late in seen)
    assert any(any(fresh) for fresh, _ in seen)
    assert moving == 0


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_no_arm_touches_a_person_while_it_moves_under_a_fault(fault: str) -> None:
    episodes = _episodes(6, dynamics="kinematic", sensor_faults=fault, scanner=True)
    infos = [s[a] for e in episodes for s in e for a in s]
    assert sum(i["person_contacts_moving"] for i in infos) == 0
    missed = sum(i["camera_frame"] != "ok" for i in infos)
    assert missed > 0 if fault != "late" else missed == 0
    if fault == "late":
        ages = [i["camera_frame_age"] for i in infos]
        assert min(ages) >= 0.1 - 1e-9 and max(ages) <= 0.15 + 1e-9
