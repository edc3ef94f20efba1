"""The shared workspace's options: everything about the world that the environments, the
trainer and the evaluation expose as keyword arguments, checked once, here."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from mldenv import geometry
from mldenv.sensing.camera import CameraConfig, check_camera_backend
from mldenv.sensing.faults import SensorFaults
from mldenv.sensing.pointcloud import CloudConfig, SensorNoise
from mldenv.sensing.scanner import ScannerConfig
from mldenv.sim.cell import SHARED_ACCESS, CellLayout
from mldenv.sim.people import DEFAULT_LANES, Lane
from mldenv.world.obstacles import check_dbscan_parameters
from mldenv.world.rewards import REWARDS, WaitTerms
from mldenv.world.scenarios import scenario_names, scenario_people
from mldenv.world.separation import SsmConfig, check_shield

__all__ = ["DYNAMICS", "FLAT_SLOTS", "LAYOUTS", "OBSTACLE_SOURCES", "WorkspaceConfig"]

#: The original's flat observation: 7 obstacle slots of 4 points.
FLAT_SLOTS = 7
OBSTACLE_SOURCES = ("privileged", "camera_labels", "pointnet")
#: How the cell steps: PyBullet's physics, or the exact kinematics in Rust.
DYNAMICS = ("physics", "kinematic")
#: Where the boxes stand, by name: ``paper`` (each arm's box on its own side, out of its
#: mate's reach) or ``shared`` (both within reach of both arms).
LAYOUTS = {"paper": CellLayout(), "shared": SHARED_ACCESS}


@dataclass(frozen=True)
class WorkspaceConfig:
    """Everything about the world that the environments expose as keyword arguments."""

    dynamics: str = "physics"
    """``"physics"`` (PyBullet steps the cell at ``physics_hz``) or ``"kinematic"`` (the
    commanded velocities integrated exactly in Rust, contacts found by conservative
    advancement, a protective stop before an arm's own motion touches anything;
    :mod:`mldenv.world.kinematic`)."""
    human: bool = True
    people: int = 1
    """People walking in the cell when ``human`` is on, each on a walk of their own."""
    scenario: str | Sequence[str] = "default"
    """What the people do (:mod:`~mldenv.world.scenarios`): ``default``, ``in_the_way``,
    ``crossing``, ``lingering`` or ``two_people``; several names: a mix, one drawn per
    walk. ``two_people`` brings a second person (``people`` is raised to 2)."""
    fixed_path: bool = False
    """The original's walk instead of drawn ones: one straight lane at 0.9 m/s, the same
    every episode (:data:`~mldenv.sim.people.ORIGINAL_WALK`)."""
    obstacle_source: str = "privileged"
    """``"privileged"``, ``"camera_labels"`` or ``"pointnet"`` (:mod:`mldenv.world.obstacles`)."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The overhead depth camera the camera sources see the cell with."""
    camera_backend: str = "rust"
    """``"rust"`` (ray casting of the physics' shapes) or ``"pybullet"`` (TinyRenderer)."""
    cloud_points: int | None = None
    """Points the camera sources keep per frame (None: every valid pixel)."""
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    sensor_faults: SensorFaults | str = field(default_factory=SensorFaults)
    """The camera's faults (camera sources): a :class:`~mldenv.sensing.faults.SensorFaults`
    or a name of :data:`~mldenv.sensing.faults.FAULTS` (``lost``, ``late``, ``frozen``,
    ``camera_fails``)."""
    scanner: ScannerConfig | bool | None = None
    """Floor-level laser scanners fused in the monitor (camera sources, ``shield="ssm"``):
    True for :class:`~mldenv.sensing.scanner.ScannerConfig`'s defaults, or one."""
    dbscan_eps: float = 0.2
    dbscan_min_samples: int = 5
    segmenter: str | None = None
    """The PointNet (a ``model.pt``) of the ``pointnet`` source; None: the shipped one."""
    max_obstacles: int = 8
    reward: str = "wait"
    """What a step is worth (:mod:`~mldenv.world.rewards`): ``"wait"`` (the default: no
    goal bonus with a person inside a sphere, moving near a person and contacts cost) or
    ``"paper"`` (Eq. 1 exactly)."""
    wait_terms: WaitTerms = field(default_factory=WaitTerms)
    """The ``"wait"`` reward's weights (:class:`~mldenv.world.rewards.WaitTerms`, or a
    mapping of its fields)."""
    weights: Sequence[float] = geometry.DEFAULT_REWARD_WEIGHTS
    safety_radius: float = 0.4
    l1: float = 5.0
    l2: float = 0.15
    goal_tolerance: float | None = None
    control_period: float = 0.3
    physics_hz: float = 240.0
    action_scale: float = 1.0
    speed_range: tuple[float, float] = (0.3, 1.5)
    lanes: Sequence[Lane] = field(default=DEFAULT_LANES)
    flat_observation: bool = False
    shield: str | None = None
    """None, or ``"ssm"``: speed and separation monitoring scales every command of both
    arms (:mod:`mldenv.world.separation`), whatever controller gave it."""
    ssm: SsmConfig = field(default_factory=SsmConfig)
    """The monitor's terms (:class:`~mldenv.world.separation.SsmConfig`)."""
    layout: str | CellLayout = "paper"
    """Where the cell's boxes stand: a name of :data:`LAYOUTS` or a
    :class:`~mldenv.sim.cell.CellLayout`."""
    held_items: bool = True
    """Each arm holds its item from the start (the place task); False for a shift, whose
    arms pick theirs from the heap."""
    joint_limits: Sequence[tuple[float, float]] | None = None
    """Six (lower, upper) joint position limits for both arms, within the URDF's (None:
    the URDF's). Training narrows the shoulder lift to [-pi, 0.5]
    (:data:`~mldenv.learning.config.TRAINING_JOINT_LIMITS`)."""

    def __post_init__(self) -> None:
        # Frozen, so hashable and safe to share: sequences given by callers become tuples.
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        if self.joint_limits is not None:
            limits = tuple((float(lo), float(hi)) for lo, hi in self.joint_limits)
            if len(limits) != 6:
                raise ValueError(f"joint_limits must hold 6 (lower, upper) pairs, got {limits}")
            object.__setattr__(self, "joint_limits", limits)
        object.__setattr__(self, "lanes", tuple(self.lanes))
        if isinstance(self.layout, str):
            if self.layout not in LAYOUTS:
                raise ValueError(f"layout must be one of {tuple(LAYOUTS)}, got {self.layout!r}")
            object.__setattr__(self, "layout", LAYOUTS[self.layout])
        if not isinstance(self.layout, CellLayout):
            raise ValueError(
                f"layout must be a name or a CellLayout, got {type(self.layout).__name__}"
            )
        names = scenario_names(self.scenario)
        object.__setattr__(self, "scenario", names[0] if len(names) == 1 else names)
        if self.fixed_path and names != ("default",):
            raise ValueError(
                f"fixed_path is the original's one walk: it takes scenario='default', got "
                f"{self.scenario!r}"
            )
        if self.human and 1 <= self.people < scenario_people(names):
            object.__setattr__(self, "people", scenario_people(names))
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {self.dynamics!r}")
        if self.obstacle_source not in OBSTACLE_SOURCES:
            raise ValueError(
                f"obstacle_source must be one of {OBSTACLE_SOURCES}, got {self.obstacle_source!r}"
            )
        if not isinstance(self.camera, CameraConfig):
            raise ValueError(f"camera must be a CameraConfig, got {type(self.camera).__name__}")
        check_camera_backend(self.camera_backend)
        if not isinstance(self.sensor_noise, SensorNoise):
            raise ValueError(
                f"sensor_noise must be a SensorNoise, got {type(self.sensor_noise).__name__}"
            )
        self._check_sensors()
        # Fails here, not at the first frame.
        CloudConfig(num_points=self.cloud_points)
        check_dbscan_parameters(self.dbscan_eps, self.dbscan_min_samples)
        check_shield(self.shield)
        if not isinstance(self.ssm, SsmConfig):
            raise ValueError(f"ssm must be an SsmConfig, got {type(self.ssm).__name__}")
        if (
            self.shield
            and not self.ssm.measured_speed
            and self.speed_range[1] > self.ssm.person_speed
        ):
            raise ValueError(
                f"speed_range goes up to {self.speed_range[1]} m/s, faster than the shield's "
                f"ssm.person_speed {self.ssm.person_speed} m/s: raise it (or measure speeds)"
            )
        if self.shield and self.ssm.measured_speed and self.obstacle_source != "privileged":
            raise ValueError(
                "ssm.measured_speed needs obstacle_source='privileged': the camera sources "
                "do not know who is who between frames"
            )
        if self.people < 1:
            raise ValueError(f"people must be >= 1 (use human=False for none), got {self.people}")
        if self.max_obstacles < 1:
            raise ValueError(f"max_obstacles must be >= 1, got {self.max_obstacles}")
        if not 0 < self.action_scale <= 1:
            raise ValueError(f"action_scale must be in (0, 1], got {self.action_scale}")
        if self.substeps < 1:
            raise ValueError("control_period * physics_hz must be at least one physics step")
        if len(self.weights) != 4:
            raise ValueError(f"weights must hold 4 values, got {self.weights}")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {self.reward!r}")
        if isinstance(self.wait_terms, Mapping):
            # As TOML and JSON give it.
            terms = {f.name for f in fields(WaitTerms)}
            unknown = sorted(set(self.wait_terms) - terms)
            if unknown:
                raise ValueError(f"wait_terms has no {unknown}; its terms: {sorted(terms)}")
            object.__setattr__(self, "wait_terms", WaitTerms(**self.wait_terms))
        if not isinstance(self.wait_terms, WaitTerms):
            raise ValueError(
                f"wait_terms must be a WaitTerms, got {type(self.wait_terms).__name__}"
            )
        # The kernel validates the reward parameters; fail here rather than at a step.
        geometry.piecewise_reward(
            1.0, [np.inf] * 4, self.weights, self.safety_radius, self.l1, self.l2
        )

    @property
    def cell_layout(self) -> CellLayout:
        """:attr:`layout` as the cell takes it."""
        layout = self.layout
        return layout if isinstance(layout, CellLayout) else LAYOUTS[layout]

    def _check_sensors(self) -> None:
        """The camera's faults and the scanners: normalised, and only where they act."""
        if isinstance(self.sensor_faults, str):
            object.__setattr__(self, "sensor_faults", SensorFaults.named(self.sensor_faults))
        if not isinstance(self.sensor_faults, SensorFaults):
            raise ValueError(
                f"sensor_faults must be a SensorFaults or a name, got "
                f"{type(self.sensor_faults).__name__}"
            )
        if self.scanner is True:
            object.__setattr__(self, "scanner", ScannerConfig())
        elif self.scanner is False:
            object.__setattr__(self, "scanner", None)
        if self.scanner is not None and not isinstance(self.scanner, ScannerConfig):
            raise ValueError(
                f"scanner must be None, a bool or a ScannerConfig, got "
                f"{type(self.scanner).__name__}"
            )
        camera = self.obstacle_source != "privileged"
        if self.faults.active and not camera:
            raise ValueError(
                "sensor_faults are the camera's: they need obstacle_source 'camera_labels' or "
                "'pointnet' (the privileged source reads the bodies)"
            )
        if self.scanner is not None and not (camera and self.shield):
            raise ValueError(
                "scanner feeds the monitor beside the camera: it needs shield='ssm' and "
                "obstacle_source 'camera_labels' or 'pointnet'"
            )

    @property
    def faults(self) -> SensorFaults:
        """:attr:`sensor_faults`, as the object a name stands for."""
        assert isinstance(self.sensor_faults, SensorFaults)
        return self.sensor_faults

    @property
    def scanners(self) -> ScannerConfig | None:
        """:attr:`scanner`, as its config (None: no scanners)."""
        assert self.scanner is None or isinstance(self.scanner, ScannerConfig)
        return self.scanner

    @property
    def substeps(self) -> int:
        return round(self.control_period * self.physics_hz)

    @property
    def k_max(self) -> int:
        return FLAT_SLOTS if self.flat_observation else self.max_obstacles

    @property
    def tolerance(self) -> float:
        return self.l2 if self.goal_tolerance is None else self.goal_tolerance
