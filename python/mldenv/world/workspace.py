"""The shared workspace as both environments see it: the cell, the walking people and the
obstacle source, stepped with one velocity command per arm.

:class:`Workspace` is the world that steps (the cell's bodies in PyBullet, the people on
their walks, the physics and its contacts) and what each arm perceives of it after a step
(:class:`~mldenv.world.observation.ArmState`); the task (goal, reward, success, info) is
its :attr:`~Workspace.task` (:mod:`~mldenv.world.task`), so the one-arm Gymnasium env,
the two-arm PettingZoo env and the trainer's lock-step world are thin shells around the
same world.

Why this module is long: it is that one world, with each part a few lines over the same
per-cell records (walks, clocks, clouds, the last link frames): the episodes, the step in
either dynamics with the shield's checks, the truth and each arm's state; split apart,
they would hand those records back and forth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mldenv import geometry
from mldenv.sensing.backends import make_camera
from mldenv.sensing.camera import Camera
from mldenv.sensing.faults import FaultProcess
from mldenv.sensing.labels import BOX, HUMAN, ITEM, ROBOT, TABLE
from mldenv.sensing.pointcloud import BodyClasses, CloudConfig, PointCloudSensor
from mldenv.sensing.scanner import LaserScanner
from mldenv.sim.cell import AGENTS, Cell
from mldenv.sim.items import ItemBodies
from mldenv.sim.people import ORIGINAL_WALK, Person, Walk
from mldenv.sim.robot import long_links
from mldenv.sim.simulation import Simulation
from mldenv.world.cellfield import ROBOT_CHANNELS, cell_field
from mldenv.world.config import WorkspaceConfig
from mldenv.world.kinematic import KinematicDynamics, arm_model
from mldenv.world.observation import (
    POINT_BOUND,
    ArmState,
    Obs,
    SensorStatus,
    observation,
    observation_space,
)
from mldenv.world.obstacles import CameraObstacles, ObstacleSource, PrivilegedObstacles
from mldenv.world.physics import NO_CONTACTS, PhysicsDynamics
from mldenv.world.scenarios import PASSER, SHARED_POINT, DefaultWalks, MatePass, Scenarios
from mldenv.world.separation import Shield
from mldenv.world.task import PlaceTask, reaching_pose
from mldenv.world.truth import Truth, contact_speed, driven, frame_speeds, in_spheres

__all__ = ["DEFAULT_VIEW", "WALK_DELAY", "View", "Workspace"]

#: The default scenario's latest start of a walk, seconds into the episode.
WALK_DELAY = 3.0


class View(NamedTuple):
    """A camera for :meth:`Workspace.render`: the eye, the point looked at (m), the
    vertical field of view (degrees)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov: float


#: The whole cell from a corner.
DEFAULT_VIEW = View((2.6, -2.6, 2.4), (0.0, 0.0, 0.6), 60.0)

FloatArray = npt.NDArray[np.float64]


class Workspace:
    """The simulated cell with its person, stepped by joint-velocity commands.

    Args:
        config: the world's options.
        gui: open PyBullet's GUI.
        cells: independent copies of the cell, stepped together in one call
            (:meth:`advance_all`; the kinematic mode with the privileged source only): the
            episode methods take the copy's index, and the one-cell ones read cell 0.
        items: the kind of each item body to load beside the cell (a shift's pool,
            :mod:`mldenv.world.heap` keeps their places), parked until put in play; the
            camera sees them as items, people pass through them.
    """

    def __init__(
        self,
        config: WorkspaceConfig,
        gui: bool = False,
        cells: int = 1,
        items: Sequence[str] = (),
    ) -> None:
        if cells < 1:
            raise ValueError(f"cells must be >= 1, got {cells}")
        if cells > 1 and config.dynamics != "kinematic":
            raise ValueError(
                "cells > 1 needs dynamics='kinematic': the physics mode steps one cell per "
                "PyBullet simulation"
            )
        if cells > 1 and config.obstacle_source != "privileged":
            raise ValueError(
                "cells > 1 serves the privileged obstacle source only: a camera renders "
                "one cell's PyBullet bodies (use one cell per env for the camera sources)"
            )
        self.config = config
        self.cells = cells
        self.gui = gui
        self.sim = Simulation(gui=gui, physics_hz=config.physics_hz)
        self.cell = Cell(self.sim, config.cell_layout, config.held_items)
        if config.joint_limits is not None:
            lower, upper = np.array(config.joint_limits).T
            for robot in self.cell.robots.values():
                robot.restrict_limits(lower, upper)
        self.people = [Person(self.sim) for _ in range(config.people)]
        self.items = ItemBodies(self.sim, items) if items else None
        # A person moves kinematically: touching the floor, the table, stands or boxes
        # makes no force, and those contacts cost every physics step. Only the arms
        # collide with people.
        c = self.sim.client
        static = [self.cell.floor, self.cell.table, *self.cell.stands, *self.cell.boxes.values()]
        loose = self.items.bodies if self.items is not None else []
        for person in self.people:
            for body in [*static, *loose]:
                c.setCollisionFilterPair(person.body, body, -1, -1, 0)
        self.sensor: PointCloudSensor | None = None
        self._camera: Camera | None = None
        self.obstacles: ObstacleSource
        if config.obstacle_source == "privileged":
            self.obstacles = PrivilegedObstacles()
        else:
            cloud = CloudConfig(num_points=config.cloud_points, noise=config.sensor_noise)
            self.sensor = PointCloudSensor(self.camera, self.body_classes(), cloud)
            self.obstacles = CameraObstacles(
                self.sensor,
                config.dbscan_eps,
                config.dbscan_min_samples,
                self.segmenter_labels() if config.obstacle_source == "pointnet" else None,
            )
        # Per cell: the people's walks, when each began, the clock, the people's cloud.
        self._walks: list[list[Walk]] = [[] for _ in range(cells)]
        self._starts: list[list[float]] = [[] for _ in range(cells)]
        self._t = [0.0] * cells
        self._clouds: list[tuple[FloatArray, npt.NDArray[np.int64]] | None] = [None] * cells
        #: (cells, 2, J, 4, 4) both arms' link frames before the last step (or where they
        #: were reset): each arm's speeds over the step are measured from them.
        self.links_before: npt.NDArray[np.float64] | None = None
        self._distance_links = list(self.cell.robots[AGENTS[0]].distance_links)
        # Per cell: the passing mate's drive this episode (``mate_passing``), if any.
        self._passes: list[MatePass | None] = [None] * cells
        #: (cells, 2) whether each arm was commanded to move in the last step (at its
        #: person contacts, where the physics shield's checks changed the command within
        #: it) (:func:`~mldenv.world.truth.driven`): a person contact with an arm commanded
        #: still (pushed, in the physics mode, or held by its protective stop) is the
        #: person walking into a stopped arm.
        self.driven = np.zeros((cells, len(AGENTS)), dtype=bool)
        self.task = PlaceTask(self.sim, self.cell, config)
        # Where no person may stand: the table, the stands and the boxes, on the floor.
        footprints = np.array(
            [[*lo[:2], *hi[:2]] for lo, hi in (c.getAABB(b) for b in static[1:])],
            dtype=np.float64,
        )
        robots = self.cell.robots
        self.scenarios = Scenarios(
            (config.scenario,) if isinstance(config.scenario, str) else config.scenario,
            DefaultWalks(config.lanes, config.speed_range, WALK_DELAY),
            {a: robots[a].base_position for a in AGENTS},
            {a: self.task.goal(a) for a in AGENTS},
            footprints,
        )
        self.dynamics: PhysicsDynamics | KinematicDynamics
        if config.dynamics == "kinematic":
            self.dynamics = KinematicDynamics(
                self.sim, self.cell, self.people, config.control_period, config.substeps, cells
            )
        else:
            self.dynamics = PhysicsDynamics(
                self.sim, self.cell, self.people, config.substeps, loose
            )
        #: Speed and separation monitoring of both arms' commands (``shield="ssm"``).
        self.shield: Shield | None = None
        if config.shield == "ssm":
            arms = [arm_model(self.sim, robots[a]) for a in AGENTS]
            period, camera = config.control_period, self.sensor is not None
            self.shield = Shield(
                config.ssm, arms, period, config.dynamics, camera, cells, config.substeps
            )
        # The camera's faults, and per cell the frame in hand: its state this period, when
        # it was taken, whether the monitor has read it, its people's cloud.
        self.faults = FaultProcess(config.faults, config.control_period)
        self._frames = [_Frame() for _ in range(cells)]
        #: The floor scanners feeding the monitor (``scanner``), their reference contour
        #: read now, with nobody in the cell.
        self.scanner = LaserScanner(self.sim, config.scanners) if config.scanners else None
        self.observation_space = observation_space(config, self.cell.robots["robot_1"])
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)

    @property
    def camera(self) -> Camera:
        """The overhead depth camera, made on first use (after the cell and the people are
        loaded: the Rust camera reads the bodies once)."""
        if self._camera is None:
            self._camera = make_camera(self.sim, self.config.camera, self.config.camera_backend)
        return self._camera

    def segmenter_labels(self) -> Any:
        """The shipped (or the config's) segmenter as a function of a cloud's (N, 3) world
        points: their classes, with the arms' angles now."""
        # Imported here: torch is needed only by the PointNet source.
        from mldenv.sensing.segmenter import Segmenter, shipped_segmenter

        path = self.config.segmenter
        field = cell_field(self.sim, self.cell)
        segmenter = Segmenter(
            shipped_segmenter() if path is None else path,
            field=field,
            robot_channels=ROBOT_CHANNELS,
        )

        def labels(points: FloatArray) -> npt.NDArray[np.int64]:
            # The camera source serves one cell: its arms' angles at the capture.
            joints = np.stack([self.joint_positions(a) for a in AGENTS])
            return segmenter.labels(points, joints)

        return labels

    def body_classes(self, extra: Sequence[tuple[int, int]] = ()) -> BodyClasses:
        """The cell's bodies as the five classes: the stands count as robot, the held
        items (links of the arms) as item, the floor as nothing; ``extra`` adds
        (body, class) pairs of bodies loaded beside the cell."""
        cell = self.cell
        bodies = [(cell.table, TABLE), *extra]
        if self.items is not None:
            bodies += [(b, ITEM) for b in self.items.bodies]
        bodies += [(b, BOX) for b in cell.boxes.values()]
        bodies += [(s, ROBOT) for s in cell.stands]
        bodies += [(r.body, ROBOT) for r in cell.robots.values()]
        bodies += [(p.body, HUMAN) for p in self.people]
        links = [
            (r.body, r.item_link, ITEM) for r in cell.robots.values() if r.item_link is not None
        ]
        return BodyClasses(bodies, links)

    @property
    def walks(self) -> list[Walk]:
        """Cell 0's walks."""
        return self._walks[0]

    @property
    def starts(self) -> list[float]:
        """When cell 0's walks began, seconds since its reset."""
        return self._starts[0]

    @property
    def t(self) -> float:
        """Cell 0's clock, seconds since its reset."""
        return self._t[0]

    def reset(self, rng: np.random.Generator, cell: int = 0) -> None:
        """Seeded start poses, items in hand, new walks for the people (of ``cell``)."""
        self.dynamics.sync()
        self.cell.reset(rng)
        for arm in self.cell.robots.values():
            arm.command_velocities(np.zeros(6))
        self._t[cell] = 0.0
        self._clouds[cell] = None
        walks = (
            [self._draw_walk(rng, i, self._reset_tools) for i in range(len(self.people))]
            if self.config.human
            else []
        )
        self._walks[cell], self._starts[cell] = walks, [0.0] * len(walks)
        for i, person in enumerate(self.people):
            if i < len(walks):
                person.follow(walks[i], 0.0)
            else:
                person.place((0.0, 0.0), 0.0, present=False)
        for agent in AGENTS:
            self.task.reset_arm(agent, cell)
        self._passes[cell] = self._mate_pass(rng)
        self.dynamics.arms_reset(cell)
        self._at_rest(cell, AGENTS)
        self.dynamics.set_time(0.0, cell)
        self.dynamics.walks_changed(walks, self._starts[cell], cell)
        if self.sensor is not None:
            # Drawn last, so the privileged source's episodes are the same draws as ever
            # (and the camera's without faults).
            self.sensor.seed(int(rng.integers(2**63)))
            if self.config.faults.active:
                self.faults.reset(int(rng.integers(2**63)))
        self._frames[cell] = _Frame()
        if self.shield is not None:
            self.shield.reset(cell)

    def reset_arm(self, agent: str, rng: np.random.Generator, cell: int = 0) -> None:
        """A new start for one arm only (its pose drawn as at :meth:`reset`, its item back
        in hand) while the other arm and the people carry on: how each arm's episodes run
        on their own clock in a world that two learners share."""
        self.dynamics.sync()
        self.cell.reset_arm(agent, rng)
        self.cell.robots[agent].command_velocities(np.zeros(6))
        self._clouds[cell] = None
        self.task.reset_arm(agent, cell)
        if agent == PASSER:
            self._passes[cell] = self._mate_pass(rng)
        self.dynamics.arms_reset(cell, (agent,))
        self._at_rest(cell, (agent,))
        if self.shield is not None:
            self.shield.reset(cell, (AGENTS.index(agent),))

    def _mate_pass(self, rng: np.random.Generator) -> MatePass | None:
        """This episode's drive of the passing mate (``mate_passing``), from the pose
        PyBullet holds now (the reset's)."""
        start = self.scenarios.pass_start(rng)
        if start is None:
            return None
        arm = self.cell.robots[PASSER]
        shared = reaching_pose(self.sim, arm, SHARED_POINT)
        return MatePass(start, [shared, arm.joint_positions()])

    def _drive_mate(self, qdot: FloatArray, cell: int) -> None:
        """Puts the passing mate's command (if it passes in ``cell``) into ``qdot``, the
        (2, 6) joint velocities of the cell's arms."""
        drive = self._passes[cell]
        if drive is not None:
            arm = self.cell.robots[PASSER]
            q = self.joint_positions(PASSER, cell)
            scale = self.config.action_scale
            qdot[AGENTS.index(PASSER)] = drive.command(self._t[cell], q, arm.max_velocity, scale)

    def _at_rest(self, cell: int, agents: Sequence[str]) -> None:
        """``agents`` of ``cell`` start where they stand: their speed is measured from
        here."""
        now = self.dynamics.link_poses()
        if self.links_before is None:
            self.links_before = now
        for agent in agents:
            a = AGENTS.index(agent)
            self.links_before[cell, a] = now[cell, a]
            self.driven[cell, a] = False

    def renew_walks(self, rng: np.random.Generator, cell: int = 0) -> None:
        """Gives every person whose walk is over a new one starting now, so that people
        keep coming in a world whose arms reset on their own (see :meth:`reset_arm`)."""
        renewed = False
        walks, starts, t = self._walks[cell], self._starts[cell], self._t[cell]
        for i, walk in enumerate(walks):
            if t - starts[i] > walk.duration:
                walks[i] = self._draw_walk(rng, i, lambda: self._tools(cell))
                starts[i] = t
                renewed = True
        if renewed:
            self.dynamics.walks_changed(walks, starts, cell)

    def give_walk(self, slot: int, walk: Walk, cell: int = 0) -> None:
        """Sends person ``slot`` of ``cell`` on ``walk`` from now (a walk its world draws
        itself, as a shift's operator's)."""
        if not 0 <= slot < len(self._walks[cell]):
            walking = len(self._walks[cell])
            raise ValueError(f"slot must be one of the cell's {walking} walking people, got {slot}")
        self._walks[cell][slot] = walk
        self._starts[cell][slot] = self._t[cell]
        self.dynamics.walks_changed(self._walks[cell], self._starts[cell], cell)

    def _draw_walk(
        self, rng: np.random.Generator, slot: int, tools: Callable[[], dict[str, FloatArray]]
    ) -> Walk:
        if self.config.fixed_path:
            return ORIGINAL_WALK
        return self.scenarios.draw(rng, slot, tools)

    def _reset_tools(self) -> dict[str, FloatArray]:
        # Until the dynamics takes the new poses (at the end of reset), they are PyBullet's.
        return {a: self.cell.robots[a].distance_frame_positions()[3] for a in AGENTS}

    def _tools(self, cell: int) -> dict[str, FloatArray]:
        return {a: self.distance_frames(a, cell)[3] for a in AGENTS}

    def velocities(self, agent: str, action: npt.ArrayLike) -> FloatArray:
        """The joint velocities an action in [-1, 1]^6 commands (clipped there first);
        raises on a wrong shape or a non-finite value."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (6,):
            raise ValueError(f"action must have shape (6,), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        arm = self.cell.robots[agent]
        qdot: FloatArray = np.clip(a, -1.0, 1.0) * arm.max_velocity * self.config.action_scale
        return qdot

    def advance(self, qdots: dict[str, FloatArray]) -> dict[str, dict[str, int]]:
        """Holds the velocities for one control period of cell 0 (by the config's
        dynamics), the people moving on their walks; returns per arm its contacts, by what
        they touch."""
        self.links_before = self.dynamics.link_poses()
        both = np.array([qdots.get(a, np.zeros(6)) for a in AGENTS], dtype=np.float64)
        if self._passes[0] is not None:
            self._drive_mate(both, 0)
            qdots = dict(zip(AGENTS, both, strict=True))
        asked = both
        if self.shield is not None:
            both = self._shielded(both[None], [0])[0]
            qdots = {a: both[i] for i, a in enumerate(AGENTS) if a in qdots}
        self.driven[0] = driven(both)
        walks, starts = self._walks[0], self._starts[0]
        if isinstance(self.dynamics, PhysicsDynamics) and self.shield and self.shield.checks > 1:
            names = list(qdots)

            def regulate(t: float) -> dict[str, FloatArray]:
                again = self._shielded(asked[None], [0], t)[0]
                return {a: again[AGENTS.index(a)] for a in names}

            braking = round(self.shield.stopping_time * self.config.physics_hz) + 1
            collisions, self._t[0] = self.dynamics.advance(
                qdots, walks, starts, self._t[0], regulate, self.shield.every, braking
            )
            for a, agent in enumerate(AGENTS):
                if collisions[agent]["arm_person"]:
                    self.driven[0, a] = self.dynamics.driven_at_contact[agent]
        else:
            collisions, self._t[0] = self.dynamics.advance(qdots, walks, starts, self._t[0])
        self._clouds[0] = None
        if self.gui:
            # The kinematic mode moves PyBullet's bodies only when read: the GUI reads
            # nothing, so it is shown every period.
            self.dynamics.sync()
        return collisions

    def advance_all(self, qdot: FloatArray) -> npt.NDArray[np.int64]:
        """One control period of every cell at joint velocities ``qdot`` (cells, 2, 6),
        rad/s (the kinematic mode): the ticks each arm spent touching each kind of
        :data:`mldenv.geometry.CONTACT_KINDS`, (cells, 2, 4)."""
        if not isinstance(self.dynamics, KinematicDynamics):
            raise RuntimeError("advance_all needs dynamics='kinematic'")
        self.links_before = self.dynamics.link_poses()
        qdot = np.array(qdot, dtype=np.float64)
        for c in range(self.cells):
            self._drive_mate(qdot[c], c)
        if self.shield is not None:
            qdot = self._shielded(qdot, range(self.cells))
        self.driven = driven(qdot)
        contacts, _, _ = self.dynamics.advance_all(qdot)
        for c in range(self.cells):
            self._t[c] += self.config.control_period
            self._clouds[c] = None
        if self.gui:
            self.dynamics.sync()
        return contacts

    def _shielded(
        self, qdot: FloatArray, cells: Sequence[int], t: float | None = None
    ) -> FloatArray:
        """The commands (C, 2, 6) of ``cells`` as the shield lets them through at the
        period's start, or (``t``) at a later check in it."""
        assert self.shield is not None
        q = self.dynamics.all_angles(cells)
        people, blind = [], []
        for c in cells:
            now = self._t[c] if t is None else t
            if self.sensor is None:
                people.append(self.shield.bodies(c, self.dynamics.people_frames(c), now))
                blind.append(False)
                continue
            if t is None:
                seen = self.person_cloud(c)[0]
                frame = self._frames[c]
                if frame.unread:
                    self.shield.points(c, frame.stamp, seen, self.sensor.sees)
                    frame.unread = False
            rows, speeds = self.shield.aged(c, now)
            stale = self.shield.camera_age(c, now) > self.config.ssm.watchdog + 1e-9
            if self.scanner is not None:
                # The scanners' elements; past the watchdog's bound, theirs alone.
                scanner, cfg = self.scanner, self.scanner.config
                returns = self.scanner_returns(c)
                found = scanner.elements(returns)
                srows, sspeeds = self.shield.scanned(c, now, found, scanner.sees, cfg.response_time)
                rows = srows if stale else np.concatenate([rows, srows])
                speeds = sspeeds if stale else np.concatenate([speeds, sspeeds])
                self._frames[c].returns = returns
                stale = False
            self._frames[c].watchdog = stale
            people.append((rows, speeds))
            blind.append(stale)
        current = None
        if isinstance(self.dynamics, PhysicsDynamics):
            current = np.array([[self.cell.robots[a].joint_velocities() for a in AGENTS]])
        return self.shield.apply(q, qdot, people, cells, t is not None, current, blind)

    def scanner_returns(self, cell: int = 0) -> FloatArray:
        """A floor scan now: its returns (N, 3) that are someone, not the cell's contour
        and not an arm (within its solids' holding capsules and the scanner's
        tolerance)."""
        if self.scanner is None or self.shield is None:
            raise RuntimeError("scanner_returns needs the floor scanners (scanner=True)")
        points = self.scanner.returns()
        if not len(points):
            return points
        margin = self.scanner.config.tolerance
        q = self.dynamics.all_angles([cell])[0]
        keep = np.ones(len(points), dtype=bool)
        for a in range(len(AGENTS)):
            caps = self.shield.monitor.capsules(a, q[a])
            d = np.stack(
                [
                    geometry.point_capsule_distance(points, c[:3], c[3:6], c[6] + margin)
                    for c in caps
                ]
            )
            keep &= d.min(axis=0) > 0
        out: FloatArray = points[keep]
        return out

    @property
    def frames_before(self) -> FloatArray | None:
        """(cells, 2, 4, 3) both arms' distance frames before the last step (or where
        they were reset)."""
        if self.links_before is None:
            return None
        out: FloatArray = self.links_before[:, :, self._distance_links][..., :3, 3]
        return out

    def truth(self, agent: str, cell: int = 0, touched: bool = False) -> Truth:
        """``agent``'s true safety state now (:class:`~mldenv.world.truth.Truth`): from
        the bodies' geometry, whatever the observation source; ``touched``: the step had a
        person contact (the speed at the contact is worked out only then)."""
        a = AGENTS.index(agent)
        joints = self.distance_frames(agent, cell)
        people = self.dynamics.people_poses(cell)
        poses = np.asarray(people, dtype=np.float64).reshape(1, -1, 4, 4)
        present = np.ones(poses.shape[:2], dtype=bool)
        inside = in_spheres(joints[None], poses, present, self.config.safety_radius)
        speed = at_contact = 0.0
        period = self.config.control_period
        if self.links_before is not None:
            before = self.links_before[cell, a][self._distance_links][:, :3, 3]
            speed = float(frame_speeds(joints, before, period))
            if touched:
                now = self.dynamics.link_poses()[cell, a]
                at_contact = contact_speed(self.links_before[cell, a], now, people, period)
        return Truth(
            self.dynamics.person_gaps(agent, cell),
            bool(inside[0]),
            speed,
            bool(self.driven[cell, a]),
            at_contact,
        )

    def joint_positions(self, agent: str, cell: int = 0) -> FloatArray:
        """(6,) ``agent``'s joint angles now, rad."""
        return self.dynamics.joint_positions(agent, cell)

    def distance_frames(self, agent: str, cell: int = 0) -> FloatArray:
        """(4, 3) world positions of ``agent``'s distance frames now (the tool last)."""
        return self.dynamics.distance_frames(agent, cell)

    def person_cloud(self, cell: int = 0) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        """The people's surface points and cluster labels, built once per world state:
        both arms (and a callable mate policy) read the same cloud; reset and advance
        invalidate it."""
        cloud = self._clouds[cell]
        if cloud is None:
            if self.obstacles.reads_bodies:
                self.dynamics.sync()
            if self.sensor is None:
                cloud = self.obstacles.person_cloud(self.dynamics.people_poses(cell))
            else:
                cloud = self._camera_frame(cell)
            self._clouds[cell] = cloud
        return cloud

    def _camera_frame(self, cell: int) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        """The camera's frame of the period starting now (its faults drawn): a new one,
        taken as long ago as its latency says (the people where they were then), or the
        one in hand."""
        now, frame = self._t[cell], self._frames[cell]
        state, delay = self.faults.next(now)
        frame.state = state
        if state == "ok":
            walks, starts = self._walks[cell], self._starts[cell]
            if delay > 0:
                # A frame taken before the episode began shows the people where it begins:
                # the scene did not start empty, and the monitor grows them by the age.
                taken = max(now - delay, 0.0)
                for person, walk, start in zip(self.people, walks, starts, strict=False):
                    person.follow(walk, taken - start)
            frame.cloud = self.obstacles.person_cloud(self.dynamics.people_poses(cell))
            if delay > 0:
                for person, walk, start in zip(self.people, walks, starts, strict=False):
                    person.follow(walk, now - start)
            frame.stamp, frame.unread = now - delay, True
        return frame.cloud

    def sensor_status(self, cell: int = 0) -> SensorStatus:
        """What the camera gave this period and what the monitor made of it (the camera
        sources; the privileged source's is :class:`SensorStatus`'s defaults)."""
        if self.sensor is None:
            return SensorStatus()
        f = self._frames[cell]
        return SensorStatus(f.state, self._t[cell] - f.stamp, f.watchdog, len(f.returns))

    def last_scan(self, cell: int = 0) -> FloatArray:
        """(N, 3) the floor scanners' returns the monitor read at its last check (the
        people's legs in the scan plane; none without scanners)."""
        return self._frames[cell].returns

    def state(
        self, agent: str, collisions: dict[str, int] | None = None, cell: int = 0
    ) -> ArmState:
        """The obstacle state of ``agent`` now, and its distances to the person and to the
        mate separately."""
        arm = self.cell.robots[agent]
        cloud, labels = self.person_cloud(cell)
        mate = "robot_2" if agent == "robot_1" else "robot_1"
        links = self.obstacles.mate_links(long_links(self.distance_frames(mate, cell)))
        joints = self.distance_frames(agent, cell)
        base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
        cfg = self.config
        pad = POINT_BOUND if cfg.flat_observation else 0.0
        feats = geometry.obstacle_features(
            joints, base, cloud, labels, links, cfg.k_max, cfg.weights, pad
        )
        contacts = collisions or dict(NO_CONTACTS)
        truth = self.truth(agent, cell, contacts["arm_person"] > 0)
        shield = self.shield.verdict(cell, AGENTS.index(agent)) if self.shield else None
        return ArmState(
            feats, joints, contacts, truth, shield or ArmState.shield, self.sensor_status(cell)
        )

    def observation(self, agent: str, s: ArmState, cell: int = 0) -> Obs:
        """``agent``'s observation from its state ``s`` (see :mod:`~mldenv.world.observation`)."""
        return observation(self.config, self.joint_positions(agent, cell), s)

    def view(
        self, width: int = 320, height: int = 240, camera: View = DEFAULT_VIEW
    ) -> tuple[FloatArray, FloatArray]:
        """The (4, 4) view and projection matrices of :meth:`render`'s ``camera``
        (OpenGL's conventions, row-major here: ``clip = proj @ view @ [x, y, z, 1]``)."""
        c = self.sim.client
        view = c.computeViewMatrix(camera.eye, camera.target, [0.0, 0.0, 1.0])
        proj = c.computeProjectionMatrixFOV(camera.fov, width / height, 0.1, 10.0)
        # PyBullet's matrices are column-major lists.
        return np.reshape(view, (4, 4)).T, np.reshape(proj, (4, 4)).T

    def render(
        self,
        width: int = 320,
        height: int = 240,
        sync: bool = True,
        camera: View = DEFAULT_VIEW,
    ) -> npt.NDArray[np.uint8]:
        """A ``width`` x ``height`` RGB image of the cell from ``camera`` (a fixed corner
        view by default; ``sync=False``: PyBullet's bodies as they stand, posed by
        hand)."""
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be >= 1, got {width} x {height}")
        if sync:
            self.dynamics.sync()
        c = self.sim.client
        view, proj = self.view(width, height, camera)
        _, _, rgba, _, _ = c.getCameraImage(
            width,
            height,
            view.T.ravel().tolist(),
            proj.T.ravel().tolist(),
            renderer=c.ER_TINY_RENDERER,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        self.sim.close()


class _Frame:
    """A cell's camera frame in hand (see :meth:`Workspace._camera_frame`)."""

    def __init__(self) -> None:
        self.state = "ok"
        #: World time the frame was taken at (-inf before the first).
        self.stamp = -np.inf
        self.unread = False
        self.cloud: tuple[FloatArray, npt.NDArray[np.int64]] = (
            np.zeros((0, 3)),
            np.zeros(0, dtype=np.int64),
        )
        #: The monitor's last check: past the watchdog's bound; the scanners' returns.
        self.watchdog = False
        self.returns: FloatArray = np.zeros((0, 3))
