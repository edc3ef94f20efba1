"""Benchmarks of mldenv against the peers people would otherwise use, in one process.

Run ``python -m mldenv.bench geometry``. Every case runs each contender on the same data,
reports the median of several runs, and the ratio of each peer's median to mldenv's
(> 1: mldenv is faster). Machines here are noisy: compare ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.scenes import cell_cloud

__all__ = ["main", "run_camera", "run_geometry", "run_perception"]

# The `dbscan` package reads its thread count when it loads: give it the cores rayon uses.
os.environ.setdefault("PARLAY_NUM_THREADS", str(os.cpu_count() or 1))


@dataclass
class Row:
    case: str
    contender: str
    median_s: float
    ratio: float | None = None
    note: str = ""


#: Pause before each contender: OpenMP and parlay worker threads of the previous one spin
#: for a while after returning and would steal the cores from the next.
SETTLE_S = 0.3
#: Alternating blocks of env steps when env speeds are compared (one episode each by default).
ENV_ROUNDS = 5


def _median_time(fn: Callable[[], Any], repeat: int, budget_s: float) -> float:
    """Median wall time of ``fn`` over ``repeat`` runs after one warm-up, fewer runs once
    ``budget_s`` is spent (slow peers at 100k points take seconds per run)."""
    time.sleep(SETTLE_S)
    fn()
    times = []
    start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget_s:
            break
    return statistics.median(times)


def _alternating_medians(fns: Sequence[Callable[[], Any]], repeat: int) -> list[float]:
    """Median wall time of each of ``fns`` over ``repeat`` rounds that call each once in
    turn (after one warm-up round), so that the machine's drift falls on all alike."""
    time.sleep(SETTLE_S)
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for fn, spent in zip(fns, times, strict=True):
            t0 = time.perf_counter()
            fn()
            spent.append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def _optional(name: str) -> Any | None:
    try:
        return __import__(name)
    except ImportError:
        return None


@dataclass
class Contender:
    """One thing to time in one case: ``run`` is called repeatedly, ``note`` says how its
    result compares with mldenv's."""

    case: str
    name: str
    run: Callable[[], Any]
    note: str = ""
    # The `dbscan` package's worker threads keep spinning after it returns (about a third
    # of a core, measured while the process slept), which would slow everything timed
    # after it: such contenders are timed last, after every other case.
    spins_after: bool = False
    # Computes `note` by running the contender once, just before it is timed: run while
    # the cases were built, the `dbscan` package's spinning threads slowed the first
    # contenders timed (mldenv at 20k points and eps 0.05: 15.1 ms against 11.9 ms).
    check: Callable[[], str] | None = None


def _dbscan_cases(cloud: npt.NDArray[np.float64], eps: float) -> list[Contender]:
    from sklearn.cluster import DBSCAN

    case = f"dbscan n={len(cloud)} eps={eps}"
    ours = geometry.dbscan(cloud, eps, 5)
    ref = DBSCAN(eps=eps, min_samples=5).fit_predict(cloud)
    out = [
        Contender(case, "mldenv", lambda: geometry.dbscan(cloud, eps, 5)),
        Contender(
            case,
            "scikit-learn DBSCAN",
            lambda: DBSCAN(eps=eps, min_samples=5).fit_predict(cloud),
            "labels identical" if np.array_equal(ours, ref) else "LABELS DIFFER",
        ),
        Contender(
            case,
            "scikit-learn DBSCAN n_jobs=-1",
            lambda: DBSCAN(eps=eps, min_samples=5, n_jobs=-1).fit_predict(cloud),
        ),
    ]
    o3d = _optional("open3d")
    if o3d is not None:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
        theirs = np.asarray(pcd.cluster_dbscan(eps, 5))
        same = "identical" if np.array_equal(theirs < 0, ours < 0) else "differs"
        out.append(
            Contender(
                case,
                "open3d cluster_dbscan",
                lambda: pcd.cluster_dbscan(eps, 5),
                f"noise set {same}",
            )
        )
    pkg = _optional("dbscan")
    if pkg is not None:

        def wang() -> Any:
            return pkg.DBSCAN(cloud, eps=eps, min_samples=5)

        def wang_noise() -> str:
            theirs, _ = wang()
            return "noise set " + (
                "identical" if np.array_equal(theirs < 0, ours < 0) else "differs"
            )

        threads = os.environ["PARLAY_NUM_THREADS"]
        name = f"dbscan (Wang et al.) {threads} threads"
        out.append(Contender(case, name, wang, spins_after=True, check=wang_noise))
    return out


def _nearest_cases(cloud: npt.NDArray[np.float64]) -> list[Contender]:
    from scipy.spatial import cKDTree

    case = f"nearest 4 joints n={len(cloud)}"
    queries = np.array([[-1.0, 0.0, 0.95], [-0.55, 0.1, 1.35], [-0.05, 0.0, 1.1], [0.0, 0.0, 1.0]])

    def matrix_trick() -> npt.NDArray[np.intp]:
        d2 = (cloud**2).sum(1)[:, None] - 2.0 * cloud @ queries.T + (queries**2).sum(1)
        nearest: npt.NDArray[np.intp] = np.argmin(d2, axis=0)
        return nearest

    tree = cKDTree(cloud)
    ours = geometry.nearest_points(cloud, queries)
    same = "indices identical" if np.array_equal(ours[2], tree.query(queries)[1]) else "DIFFER"
    return [
        Contender(case, "mldenv", lambda: geometry.nearest_points(cloud, queries)),
        Contender(
            case,
            "NumPy matrix trick",
            matrix_trick,
            "same indices" if np.array_equal(matrix_trick(), ours[2]) else "other indices",
        ),
        Contender(case, "SciPy cKDTree build + query", lambda: cKDTree(cloud).query(queries), same),
        Contender(case, "SciPy cKDTree query only", lambda: tree.query(queries)),
    ]


def _transform_cases(cloud: npt.NDArray[np.float64]) -> list[Contender]:
    case = f"transform n={len(cloud)}"
    m = geometry.pose_to_matrix([1.0, -0.5, 0.3], [0.1, 0.2, 0.3, 0.9])
    r, t = m[:3, :3], m[:3, 3]
    same = np.allclose(geometry.transform_points(m, cloud), cloud @ r.T + t, atol=1e-12)
    return [
        Contender(case, "mldenv", lambda: geometry.transform_points(m, cloud)),
        Contender(
            case, "NumPy points @ R.T + t", lambda: cloud @ r.T + t, "agrees" if same else "DIFFERS"
        ),
    ]


def run_geometry(
    sizes: list[int], eps_values: list[float], repeat: int, budget: float
) -> list[Row]:
    """All geometry cases; each row's ratio is its median over mldenv's in the same case."""
    contenders: list[Contender] = []
    for n in sizes:
        cloud = cell_cloud(n, seed=n)
        for eps in eps_values:
            contenders += _dbscan_cases(cloud, eps)
        contenders += _nearest_cases(cloud)
        contenders += _transform_cases(cloud)
    # Fast calls get more runs, so every median rests on enough samples.
    order = [c for c in contenders if not c.spins_after] + [c for c in contenders if c.spins_after]
    timed = {}
    for c in order:
        if c.check is not None:
            c.note = c.check()
        runs = repeat if c.case.startswith("dbscan") else repeat * 20
        timed[id(c)] = _median_time(c.run, runs, budget)
    rows = [Row(c.case, c.name, timed[id(c)], note=c.note) for c in contenders]
    for r in rows:
        if r.contender == "mldenv" and r.case.startswith("nearest"):
            n = int(r.case.rsplit("=", 1)[1])
            r.note = f"{r.median_s / n * 1e9:.2f} ns per cloud point"
    ours = {r.case: r.median_s for r in rows if r.contender == "mldenv"}
    for r in rows:
        r.ratio = r.median_s / ours[r.case]
    return rows


def _timed_physics(sim: Any) -> list[float]:
    """Wraps ``sim.step`` so the seconds spent in PyBullet's stepping add up in the list."""
    spent = [0.0]
    inner = sim.step

    def step() -> None:
        t0 = time.perf_counter()
        inner()
        spent[0] += time.perf_counter() - t0

    sim.step = step
    return spent


class _EnvRunner:
    """Random steps on one env (seeded; resetting when its episodes end), with the wall
    seconds of the steps and the seconds spent in PyBullet's stepping adding up over every
    :meth:`run`, so blocks of several envs can alternate."""

    def __init__(self, env: Any, sim: Any, parallel: bool = False) -> None:
        self.env, self.parallel = env, parallel
        self.rng = np.random.default_rng(0)
        # Installed once: a wrapper per block would nest and slow every later block.
        self.physics = _timed_physics(sim)
        self.wall = 0.0
        self.steps = 0
        env.reset(seed=0)
        self.physics[0] = 0.0

    def _action(self, space: Any) -> Any:
        return self.rng.uniform(space.low, space.high).astype(space.dtype)

    def run(self, steps: int) -> None:
        env = self.env
        t0 = time.perf_counter()
        for _ in range(steps):
            if self.parallel:
                if not env.agents:
                    env.reset()
                env.step({a: self._action(env.action_space(a)) for a in env.agents})
            else:
                _, _, terminated, truncated, _ = env.step(self._action(env.action_space))
                if terminated or truncated:
                    env.reset()
        self.wall += time.perf_counter() - t0
        self.steps += steps

    def warm_up(self, steps: int = 20) -> None:
        """Runs ``steps`` steps and forgets their times."""
        self.run(steps)
        self.wall, self.steps, self.physics[0] = 0.0, 0, 0.0

    @property
    def rate(self) -> float:
        """Env steps per wall second."""
        return self.steps / self.wall

    @property
    def physics_share(self) -> float:
        """Share of the wall time spent in PyBullet's stepping."""
        return self.physics[0] / self.wall


def _alternate(runners: dict[str, _EnvRunner], steps: int, rounds: int) -> None:
    """``steps`` steps of every runner in ``rounds`` alternating blocks: these machines
    drift by up to 2x within minutes, and alternating puts the drift on every env alike."""
    per = max(1, steps // rounds)
    for _ in range(rounds):
        for runner in runners.values():
            # rayon's workers spin a while after a render.
            time.sleep(SETTLE_S)
            runner.run(per)


def run_env(steps: int) -> str:
    """Env steps per second, simulated seconds per wall second and the physics share, for
    both mldenv envs and panda-gym's PandaReachJoints-v3, in alternating blocks in the same
    process."""
    import gymnasium as gym

    import mldenv

    names = {
        "single": "mldenv/SharedWorkspace-v0 (privileged, person, idle mate)",
        "parallel": "mldenv.parallel_env (both arms)",
        "panda": "panda-gym PandaReachJoints-v3",
    }
    envs: dict[str, Any] = {}
    runners: dict[str, _EnvRunner] = {}
    periods: dict[str, float] = {}
    try:
        envs["single"] = gym.make("mldenv/SharedWorkspace-v0")
        runners["single"] = _EnvRunner(envs["single"], envs["single"].unwrapped.world.sim)
        periods["single"] = envs["single"].unwrapped.world.config.control_period
        envs["parallel"] = mldenv.parallel_env()
        runners["parallel"] = _EnvRunner(envs["parallel"], envs["parallel"].world.sim, True)
        periods["parallel"] = envs["parallel"].world.config.control_period
        if _optional("panda_gym") is not None:
            envs["panda"] = gym.make("PandaReachJoints-v3")
            runners["panda"] = _EnvRunner(envs["panda"], envs["panda"].unwrapped.sim)
            periods["panda"] = envs["panda"].unwrapped.sim.dt
        for runner in runners.values():
            runner.warm_up()
        _alternate(runners, steps, ENV_ROUNDS)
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


def _timed(obj: Any, name: str, spent: list[float]) -> None:
    """Wraps ``obj.name`` so the seconds spent in it add up in ``spent[0]``."""
    inner = getattr(obj, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    setattr(obj, name, timed)


def run_perception(
    steps: int, sources: list[str], points: int, camera_backend: str = "rust"
) -> str:
    """Env steps per second per obstacle source, with the share of a step in each stage
    (physics, render, de-projection and crop, PointNet, DBSCAN, features), and PointNet's
    inference time on a cloud of ``points``."""
    import gymnasium as gym

    import mldenv  # noqa: F401  (registers the env)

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
        runner = _EnvRunner(env, world.sim)
        if world.sensor is not None:
            _timed(world.sensor.camera, "capture", spent["render"])
            _timed(world.sensor, "cloud", spent["de-projection"])
        if getattr(world.obstacles, "segmenter", None) is not None:
            _timed(world.obstacles, "segmenter", spent["PointNet"])
        _timed(geometry, "dbscan", spent["DBSCAN"])
        _timed(geometry, "obstacle_features", spent["features"])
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
        from mldenv.segmentation import Segmenter
        from mldenv.shipped import shipped_segmenter

        seg = Segmenter(shipped_segmenter())
    except FileNotFoundError:
        return table
    cloud = np.random.default_rng(0).uniform(-1.5, 1.5, (points, 3))
    t = _median_time(lambda: seg.labels(cloud), 20, 10.0)
    return f"{table}\n\nPointNet inference, {points} points: {t * 1e3:.1f} ms (median of 20)"


def run_camera(frames: int, steps: int) -> str:
    """Frame times of TinyRenderer against the Rust ray caster (pose reads included) at
    three image sizes, and a ``camera_labels`` env step against a privileged one, with
    each backend, in one process."""
    import gymnasium as gym

    import mldenv  # noqa: F401  (registers the env)
    from mldenv.camera import Camera, CameraConfig, DepthCamera
    from mldenv.raycam import GEOMETRIES, RayCamera
    from mldenv.workspace import Workspace, WorkspaceConfig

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
            tiny, *ray = _alternating_medians([c.capture for c in cams], frames)
            lines.append(
                f"| {width} x {height} | {_fmt_time(tiny)} | {_fmt_time(ray[0])} | "
                f"{tiny / ray[0]:.1f}x | {_fmt_time(ray[1])} | {tiny / ray[1]:.1f}x |"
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
    runners: dict[str, _EnvRunner] = {}
    try:
        for name, kwargs in cases.items():
            envs[name] = gym.make("mldenv/SharedWorkspace-v0", **kwargs)
            runners[name] = _EnvRunner(envs[name], envs[name].unwrapped.world.sim)
            runners[name].warm_up()
        _alternate(runners, steps, ENV_ROUNDS)
    finally:
        for env in envs.values():
            env.close()
    rates = {name: r.rate for name, r in runners.items()}
    for name, rate in rates.items():
        lines.append(f"| {name} | {rate:.0f} | {rates['privileged'] / rate:.2f}x |")
    return "\n".join(lines)


def _train_once(policy: str, steps: int, workdir: Path) -> tuple[float, float, float]:
    """Steps per second of both arms learning, and the shares of the wall time spent
    stepping the world and in PPO's updates (the rest: SB3's acting and bookkeeping)."""
    from mldenv.training import TrainConfig, Trainer

    cfg = TrainConfig(timesteps=steps, policy=policy, checkpoint_every=0, tensorboard=False)
    trainer = Trainer(cfg, workdir / policy)
    env_s, update_s = [0.0], [0.0]
    _timed(trainer.shared, "step", env_s)
    for model in trainer.models.values():
        _timed(model, "train", update_s)
    try:
        t0 = time.perf_counter()
        trainer.train()
        wall = time.perf_counter() - t0
    finally:
        trainer.close()
    return steps / wall, env_s[0] / wall, update_s[0] / wall


def run_train(steps: int, repeat: int) -> str:
    """PPO with the LSTM encoder against PPO with the flat-MLP baseline, both arms learning
    in the same world, alternating runs; the best of ``repeat`` per policy."""
    import tempfile

    best: dict[str, tuple[float, float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            for policy in ("lstm", "mlp"):
                r = _train_once(policy, steps, Path(tmp) / str(i))
                if policy not in best or r[0] > best[policy][0]:
                    best[policy] = r
    lines = [
        "| policy | steps/s per arm | time vs mlp | share stepping the world | share in updates |",
        "|---|---:|---:|---:|---:|",
    ]
    for policy, (rate, env_share, update_share) in best.items():
        ratio = best["mlp"][0] / rate
        lines.append(
            f"| PPO + {policy} | {rate:.0f} | {ratio:.2f}x | {env_share:.0%} | {update_share:.0%} |"
        )
    return "\n".join(lines)


def _fmt_time(s: float) -> str:
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.2f} ms"
    return f"{s * 1e6:.1f} us"


def format_table(rows: list[Row]) -> str:
    lines = [
        "| case | contender | median | peer / mldenv | note |",
        "|---|---|---:|---:|---|",
    ]
    for r in rows:
        ratio = "1 (reference)" if r.contender == "mldenv" else f"{r.ratio:.1f}x"
        lines.append(f"| {r.case} | {r.contender} | {_fmt_time(r.median_s)} | {ratio} | {r.note} |")
    return "\n".join(lines)


def _machine() -> str:
    import numpy

    versions = [f"numpy {numpy.__version__}"]
    for name in ("sklearn", "scipy", "open3d"):
        mod = _optional(name)
        if mod is not None:
            versions.append(f"{name} {mod.__version__}")
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; " + ", ".join(versions)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mldenv.bench", description=__doc__)
    sub = parser.add_subparsers(dest="suite", required=True)
    geo = sub.add_parser("geometry", help="DBSCAN, nearest points and transforms vs peers")
    geo.add_argument("--sizes", type=int, nargs="+", default=[20_000, 100_000])
    geo.add_argument("--eps", type=float, nargs="+", default=[0.05, 0.2])
    geo.add_argument("--repeat", type=int, default=5, help="runs per contender (median)")
    geo.add_argument("--budget", type=float, default=20.0, help="seconds per contender, at most")
    geo.add_argument("--output", type=Path, help="also write the table to this Markdown file")
    envs = sub.add_parser("env", help="env steps per second against panda-gym")
    envs.add_argument("--steps", type=int, default=400)
    cam = sub.add_parser("camera", help="TinyRenderer against the Rust ray caster")
    cam.add_argument("--frames", type=int, default=20, help="frames per case (median)")
    cam.add_argument("--steps", type=int, default=200, help="env steps per source")
    perc = sub.add_parser("perception", help="env steps per obstacle source, per stage")
    perc.add_argument("--steps", type=int, default=200)
    perc.add_argument("--sources", nargs="+", default=["privileged", "camera_labels", "pointnet"])
    perc.add_argument("--points", type=int, default=4096, help="PointNet inference cloud")
    perc.add_argument("--camera-backend", default="rust", choices=["rust", "pybullet"])
    train = sub.add_parser("train", help="PPO + LSTM against PPO + MLP training speed")
    train.add_argument("--steps", type=int, default=2048, help="steps per arm per run")
    train.add_argument("--repeat", type=int, default=2, help="runs per policy (best kept)")
    args = parser.parse_args(argv)
    if args.suite == "train":
        print(run_train(args.steps, args.repeat))
        return 0
    if args.suite == "env":
        print(run_env(args.steps))
        return 0
    if args.suite == "camera":
        print(run_camera(args.frames, args.steps))
        return 0
    if args.suite == "perception":
        print(run_perception(args.steps, args.sources, args.points, args.camera_backend))
        return 0

    rows = run_geometry(args.sizes, args.eps, args.repeat, args.budget)
    table = format_table(rows)
    given = sys.argv[1:] if argv is None else argv
    command = "python -m mldenv.bench " + " ".join(given)
    print(table)
    if args.output is not None:
        args.output.write_text(
            f"# Geometry benchmark\n\nCommand: `{command.strip()}`\n\nMachine: {_machine()}\n\n"
            f"{table}\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
