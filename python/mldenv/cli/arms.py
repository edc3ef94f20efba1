"""The arms' commands: ``train``, ``evaluate``, ``plot``, ``reproduce`` and ``demo``.

Why this module is long: it holds the five commands' parsers beside their handlers, and
the handlers share the world's flags (dynamics, source, shield, faults, the trained arms'
world); split per command, each would carry its own copy of those readers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mldenv.cli.cluster import add_ray_flags, cpus_per_run, ray_executor, run_sweep
from mldenv.cli.common import config_file, overrides

#: ``mldenv reproduce``'s conditions (:data:`mldenv.learning.experiment.CONDITIONS`; named
#: here so that the parser does not import the learning stack).
CONDITION_NAMES = ("person", "person_paper", "no_person", "paper")
#: The camera's faults by name (:data:`mldenv.sensing.faults.FAULTS`).
FAULT_NAMES = ("lost", "late", "frozen", "camera_fails")

__all__ = ["add_arm_parsers"]

ARM_HELP = (
    "'learn', 'idle', 'scripted', 'random', 'shipped' (the trained arm inside the package) "
    "or a trained arm's directory"
)


def _add_world(p: argparse.ArgumentParser, dynamics_default: str) -> None:
    p.add_argument(
        "--dynamics",
        choices=["physics", "kinematic"],
        help=f"how the cell steps: PyBullet's physics, or the exact kinematics in Rust "
        f"({dynamics_default})",
    )
    p.add_argument(
        "--human",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a person walks in the cell (default: yes)",
    )
    p.add_argument(
        "--speed-range",
        type=float,
        nargs=2,
        metavar=("LOW", "HIGH"),
        help="the person's walking speed per episode, m/s (default 0.3 1.5)",
    )
    p.add_argument("--action-scale", type=float, help="fraction of the velocity limits (0.5)")
    p.add_argument(
        "--physics-hz",
        dest="physics_hz",
        type=float,
        help="physics steps per simulated second (240; trained arms: as trained)",
    )
    p.add_argument(
        "--obstacle-source",
        dest="obstacle_source",
        choices=["privileged", "camera_labels", "pointnet"],
        help="where the obstacle state comes from (privileged; trained arms: as trained)",
    )
    _add_shield(p, "scales both arms' commands")
    p.add_argument(
        "--sensor-faults",
        dest="sensor_faults",
        choices=FAULT_NAMES,
        help="the camera's faults (camera sources): frames lost in bursts up to 1 s, 100 to "
        "150 ms late, frozen, or the camera failing for good 1.5 s in (default: none)",
    )
    p.add_argument(
        "--scanner",
        action="store_true",
        default=None,
        help="floor laser scanners fused in the monitor beside the camera (camera sources, "
        "--shield ssm)",
    )


def _add_shield(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--shield",
        choices=["ssm"],
        help=f"speed and separation monitoring (ISO/TS 15066) {what} to keep every person "
        "beyond the protective separation distance (default: none)",
    )


def _scenarios(value: str) -> str | tuple[str, ...]:
    """A ``--scenario`` of one name or a comma-separated mix, checked."""
    from mldenv.world.scenarios import scenario_names

    names = tuple(v.strip() for v in value.split(","))
    try:
        scenario_names(names)
    except ValueError as e:
        raise SystemExit(f"--scenario: {e}") from None
    return names[0] if len(names) == 1 else names


def _baselines(value: str) -> tuple[str, ...]:
    """``--baselines``: ``none`` or a comma-separated list of fixed controllers."""
    if value == "none":
        return ()
    names = tuple(v.strip() for v in value.split(","))
    fixed = ("idle", "scripted", "random")
    unknown = [n for n in names if n not in fixed]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"must be 'none' or among {fixed}, got {value!r}")
    return names


def _scenario_table_names(value: str) -> tuple[str, ...]:
    """``--scenarios``: ``all``, ``none`` or a comma-separated list, checked."""
    if value == "none":
        return ()
    from mldenv.learning.safety import scenario_list

    try:
        return scenario_list(value)
    except ValueError as e:
        raise SystemExit(f"--scenarios: {e}") from None


def _resolve_arm(spec: str, agent: str) -> str:
    if spec == "shipped":
        from mldenv.learning.arms import shipped_arm

        return str(shipped_arm(agent))
    return spec


def _train_options(args: argparse.Namespace) -> dict[str, Any]:
    """The training options of ``train``'s flags over its ``--config`` file."""
    d = config_file(args.config)
    d.update(
        overrides(
            args,
            [
                "seed",
                "timesteps",
                "policy",
                "human",
                "action_scale",
                "physics_hz",
                "obstacle_source",
                "n_steps",
                "checkpoint_every",
                "dynamics",
                "cells",
                "shield",
                "reward",
                "warm_start",
            ],
        )
    )
    if args.speed_range:
        d["speed_range"] = tuple(args.speed_range)
    if args.scenario:
        d["scenario"] = _scenarios(args.scenario)
    for agent in ("robot_1", "robot_2"):
        spec = getattr(args, agent)
        if spec is not None:
            d[agent] = _resolve_arm(spec, agent)
    return d


def cmd_train(args: argparse.Namespace) -> int:
    from mldenv.learning.config import TrainConfig
    from mldenv.learning.trainer import Trainer

    if args.sweep:
        return run_sweep(args, _train_options(args))
    if args.ray is not None:
        raise SystemExit("--ray trains on Ray with --sweep: one run trains here")
    cpus_per_run(args, on_ray=False)
    run_dir = Path(args.run_dir)
    if args.resume:
        trainer = Trainer.resume(run_dir, args.timesteps)
    else:
        if (run_dir / "checkpoint").exists():
            raise SystemExit(f"{run_dir} holds a run already: pass --resume or another --run-dir")
        d = _train_options(args)
        d.setdefault("progress", sys.stderr.isatty())
        trainer = Trainer(TrainConfig.from_dict(d), run_dir)
    try:
        trainer.train()
        out = trainer.save()
    finally:
        trainer.close()
    print(f"trained {', '.join(trainer.models)}: {out}")
    return 0


def _arm_dirs(args: argparse.Namespace) -> tuple[str, str]:
    specs = []
    for agent in ("robot_1", "robot_2"):
        spec = getattr(args, agent)
        if spec is None and args.run_dir is not None:
            spec = str(Path(args.run_dir, agent))
            if not Path(spec, "model.zip").is_file():
                raise SystemExit(
                    f"{args.run_dir} has no trained {agent}: pass --{agent.replace('_', '-')}"
                )
        specs.append(_resolve_arm(spec or "shipped", agent))
    return specs[0], specs[1]


def _world(args: argparse.Namespace) -> dict[str, Any]:
    w: dict[str, Any] = {}
    if args.human is not None:
        w["human"] = args.human
    if args.speed_range:
        w["speed_range"] = tuple(args.speed_range)
    names = ("action_scale", "physics_hz", "obstacle_source", "dynamics", "shield")
    for name in (*names, "sensor_faults", "scanner"):
        if getattr(args, name, None) is not None:
            w[name] = getattr(args, name)
    return w


def _checked_world(world: dict[str, Any]) -> dict[str, Any]:
    """``world``, refused by name (a SystemExit) where the cell takes no such options."""
    from mldenv.world.config import WorkspaceConfig

    try:
        WorkspaceConfig(**world)
    except ValueError as e:
        raise SystemExit(f"mldenv: {e}") from None
    return world


def _trained_world(robot_1: str, robot_2: str) -> dict[str, Any]:
    """The action scale and physics rate the arms were trained with (their run's config)."""
    from mldenv.learning.arms import trained_world

    return trained_world(robot_1, robot_2)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from mldenv.learning.evaluation import evaluate

    r1, r2 = _arm_dirs(args)
    world = _checked_world({**_trained_world(r1, r2), **_world(args)})
    if args.scenario is not None:
        return _evaluate_scenarios(args, r1, r2, world)
    result = evaluate(r1, r2, args.episodes, args.seed, progress=sys.stderr.isatty(), **world)
    if args.json:
        result.to_json(args.json)
    print(result.table())
    return 0


def _evaluate_scenarios(args: argparse.Namespace, r1: str, r2: str, world: dict[str, Any]) -> int:
    from mldenv.learning.safety import evaluate_scenarios, scenario_list

    try:
        names = scenario_list(args.scenario)
    except ValueError as e:
        raise SystemExit(f"--scenario: {e}") from None
    report = evaluate_scenarios(
        r1,
        r2,
        names,
        args.episodes,
        args.seed,
        baselines=args.baselines,
        label="arms",
        progress=lambda what: print(f"evaluating {what}", file=sys.stderr, flush=True),
        **world,
    )
    if args.json:
        report.to_json(args.json)
    if args.plot:
        report.plot(args.plot)
    print(report.table())
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from mldenv.learning.curves import learning_curves, plot_curves

    curves = learning_curves({"runs": [Path(r) for r in args.runs]}, args.bin)
    plot_curves(curves, args.output)
    print(f"wrote {args.output}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from mldenv.learning.experiment import ExperimentConfig, reproduce

    d = config_file(args.config)
    base = {k: v for k, v in d.items() if k != "experiment"}
    if args.physics_hz is not None:
        base["physics_hz"] = args.physics_hz
    # Flags not given keep the experiment's defaults.
    given = overrides(args, ["seeds", "timesteps", "paper_timesteps", "scenario_episodes"])
    if args.budget is not None:
        given["timesteps"] = args.budget
    if args.conditions:
        given["conditions"] = tuple(args.conditions)
    exp = ExperimentConfig(
        output=Path(args.output),
        workers=args.workers,
        eval_episodes=args.eval_episodes,
        obstacle_source=args.obstacle_source,
        dynamics=args.dynamics or base.pop("dynamics", "kinematic"),
        eval_dynamics=tuple(args.eval_dynamics),
        scenarios=_scenario_table_names(args.scenarios),
        shield=args.shield,
        train=base,
        **given,
    )
    if args.ray is None:
        cpus_per_run(args, on_ray=False)
        report = reproduce(exp, progress=not args.quiet)
    else:
        with ray_executor(args) as executor:
            report = reproduce(exp, progress=not args.quiet, executor=executor)
    print(report.read_text())
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from mldenv.learning.demo import record

    r1, r2 = _arm_dirs(args)
    world = {**_trained_world(r1, r2), **_world(args)}
    if args.scenario:
        world["scenario"] = _scenarios(args.scenario)
    _checked_world(world)
    out = record(
        r1,
        r2,
        args.output,
        seed=args.seed,
        episodes=args.episodes,
        width=args.size[0],
        height=args.size[1],
        smooth=args.smooth,
        **world,
    )
    print(f"wrote {out}")
    return 0


def add_arm_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Registers the arms' commands under ``sub``."""
    p = sub.add_parser("train", help="train one or both arms (one PPO each, lock-step)")
    p.add_argument("--config", help="TOML file of training options")
    p.add_argument("--run-dir", default="runs/train", help="where logs, checkpoints and arms go")
    p.add_argument("--resume", action="store_true", help="go on from --run-dir's checkpoint")
    p.add_argument("--seed", type=int)
    p.add_argument("--timesteps", type=int, help="steps per learning arm (56000)")
    p.add_argument("--policy", choices=["lstm", "mlp"])
    p.add_argument("--robot-1", dest="robot_1", help=ARM_HELP + " (default: learn)")
    p.add_argument("--robot-2", dest="robot_2", help=ARM_HELP + " (default: learn)")
    p.add_argument("--n-steps", dest="n_steps", type=int, help="PPO rollout length (512)")
    p.add_argument(
        "--checkpoint-every",
        dest="checkpoint_every",
        type=int,
        help="steps between checkpoints (5120; 0: none)",
    )
    p.add_argument(
        "--cells",
        type=int,
        help="copies of the cell learned in at once (kinematic mode: 16; physics: 1)",
    )
    p.add_argument(
        "--scenario",
        help="what the people do while the arms learn: a scenario or a comma-separated mix "
        "(default: default,in_the_way,crossing,lingering)",
    )
    p.add_argument(
        "--reward",
        choices=["wait", "paper"],
        help="what a step is worth: wait (default; holding back near a person pays) or "
        "paper (Eq. 1 exactly)",
    )
    p.add_argument(
        "--warm-start",
        dest="warm_start",
        type=int,
        help="world steps of scripted episodes each arm imitates before PPO (512; 0: none)",
    )
    p.add_argument(
        "--sweep",
        action="append",
        metavar="NAME=V1,V2",
        help="train every combination of these option values (repeatable), each in "
        "RUN_DIR/NAME=V,... as a Ray Tune trial (on an embedded Ray unless --ray names one); "
        "started again, finished runs are kept and the others resume",
    )
    add_ray_flags(p, "with --sweep, the runs train")
    _add_world(p, "kinematic")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="success, return, distances, collisions over N episodes")
    p.add_argument("--run-dir", help="a training run whose arms to evaluate")
    p.add_argument("--robot-1", dest="robot_1", help=ARM_HELP + " (default: shipped)")
    p.add_argument("--robot-2", dest="robot_2", help=ARM_HELP + " (default: shipped)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=10_000, help="first episode's seed")
    p.add_argument("--json", help="write the metrics and episodes as JSON here")
    p.add_argument(
        "--scenario",
        help="a scenario, a comma-separated list or 'all': a table of the arms against the "
        "scripted and idle baselines in each (mldenv.world.scenarios)",
    )
    p.add_argument("--plot", help="with --scenario: the true person distance per scenario (PNG)")
    p.add_argument(
        "--baselines",
        type=_baselines,
        default=("scripted", "idle"),
        help="with --scenario: the fixed controllers the arms are read against, "
        "comma-separated, or 'none' (default: scripted,idle)",
    )
    _add_world(p, "physics")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("plot", help="per-episode return curves of training runs (PNG)")
    p.add_argument("runs", nargs="+", help="training run directories (seeds of one setting)")
    p.add_argument("--output", default="curves.png")
    p.add_argument("--bin", type=int, default=2000, help="steps per curve point")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "reproduce",
        help="the paper's experiment: seeds x (person, person under Eq. 1, no person, the "
        "paper's setting)",
    )
    p.add_argument("--config", help="TOML file of training options for every run")
    p.add_argument("--output", default="results", help="where runs, curves and the report go")
    p.add_argument("--seeds", type=int, help="seeds per condition (5)")
    p.add_argument(
        "--timesteps",
        type=int,
        help="steps per arm after its warm start (100000)",
    )
    p.add_argument(
        "--paper-timesteps",
        dest="paper_timesteps",
        type=int,
        help="steps per arm in the paper's setting (the paper's: 56000)",
    )
    p.add_argument("--budget", type=int, help="a longer run: steps per arm, overrides --timesteps")
    p.add_argument("--workers", type=int, default=2, help="runs trained at once (processes)")
    p.add_argument("--eval-episodes", dest="eval_episodes", type=int, default=50)
    p.add_argument(
        "--dynamics",
        choices=["physics", "kinematic"],
        help="how the cell steps while the arms learn (default: the config's, else "
        "kinematic: in Rust)",
    )
    p.add_argument(
        "--eval-dynamics",
        dest="eval_dynamics",
        nargs="+",
        default=["physics", "kinematic"],
        choices=["physics", "kinematic"],
        help="the modes the trained arms are evaluated in (both by default)",
    )
    p.add_argument(
        "--scenarios",
        default="all",
        help="the scenarios the arms of person and person_paper are evaluated in against the "
        "baselines: all, none or a comma-separated list",
    )
    p.add_argument(
        "--scenario-episodes",
        dest="scenario_episodes",
        type=int,
        help="held-out episodes per seed and scenario (100)",
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress line (it goes to stderr otherwise)"
    )
    p.add_argument(
        "--conditions",
        nargs="+",
        choices=CONDITION_NAMES,
        help="what the runs train under (default: all four): the person with the default "
        "reward, the person with the paper's Eq. 1, no person, the paper's setting (Eq. 1 "
        "from scratch on the default walks)",
    )
    p.add_argument(
        "--physics-hz",
        dest="physics_hz",
        type=float,
        help="physics steps per simulated second of every run (240)",
    )
    p.add_argument(
        "--obstacle-source",
        dest="obstacle_source",
        default="privileged",
        choices=["privileged", "camera_labels", "pointnet"],
        help="where the obstacle state comes from (pointnet: the paper's full pipeline)",
    )
    _add_shield(p, "in the scenario tables (arms and baselines alike; training unshielded)")
    add_ray_flags(p, "each run a Ray task,")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "demo", help="an animation (GIF or WebP) of a pair of arms with the people walking"
    )
    p.add_argument("--run-dir", help="a training run whose arms to show")
    p.add_argument("--robot-1", dest="robot_1", help=ARM_HELP + " (default: shipped)")
    p.add_argument("--robot-2", dest="robot_2", help=ARM_HELP + " (default: shipped)")
    p.add_argument("--output", default="demo.gif", help="a .gif or .webp file")
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument(
        "--scenario", help="what the people do (in_the_way puts a person in an arm's way)"
    )
    p.add_argument("--size", type=int, nargs=2, default=[640, 480], metavar=("WIDTH", "HEIGHT"))
    p.add_argument("--smooth", type=int, default=4, help="frames per 0.3 s control step")
    _add_world(p, "physics")
    p.set_defaults(func=cmd_demo)
