"""The training suite: steps per second per arm with both arms learning in the same world,
for PPO with the LSTM encoder and the flat-MLP baseline, in the physics and the kinematic
mode (its default cells), with the shares of the wall time spent stepping the world and in
PPO's updates; then the LSTM policy in the kinematic mode per PPO minibatch (64, the
from-scratch default; 256, the default after a warm start)."""

from __future__ import annotations

import time
from pathlib import Path

from mldenv.bench.timing import time_calls

__all__ = ["run_train"]

CONTENDERS = (("lstm", "physics"), ("lstm", "kinematic"), ("mlp", "physics"), ("mlp", "kinematic"))
#: The minibatches the LSTM policy is timed with in the kinematic mode besides the one its
#: contender above runs with (the from-scratch default: no warm start there).
MINIBATCHES = (128, 256)


def _train_once(
    policy: str, dynamics: str, steps: int, workdir: Path, batch_size: int | None = None
) -> tuple[float, float, float, int]:
    """Steps per second of both arms learning, the shares of the wall time spent stepping
    the world and in PPO's updates (the rest: SB3's acting and bookkeeping), and the
    cells."""
    from mldenv.learning.config import TrainConfig
    from mldenv.learning.trainer import Trainer

    cfg = TrainConfig(
        timesteps=steps,
        policy=policy,
        dynamics=dynamics,
        # PPO's steps per second: the warm start is a one-off before them.
        warm_start=0,
        batch_size=batch_size,
        checkpoint_every=0,
        tensorboard=False,
    )
    trainer = Trainer(cfg, workdir / f"{policy}-{dynamics}-{cfg.n_batch}")
    env_s, update_s = [0.0], [0.0]
    time_calls(trainer.shared, "step", env_s)
    for model in trainer.models.values():
        time_calls(model, "train", update_s)
    try:
        t0 = time.perf_counter()
        trainer.train()
        wall = time.perf_counter() - t0
    finally:
        trainer.close()
    return steps / wall, env_s[0] / wall, update_s[0] / wall, cfg.n_cells


def run_train(steps: int, repeat: int) -> str:
    """The contenders (policy x dynamics, then the minibatches) in alternating runs; the
    best of ``repeat`` each."""
    import tempfile

    from mldenv.learning.config import TrainConfig

    best: dict[tuple[str, str], tuple[float, float, float, int]] = {}
    batches: dict[int, tuple[float, float, float, int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            for key in CONTENDERS:
                r = _train_once(*key, steps, Path(tmp) / str(i))
                if key not in best or r[0] > best[key][0]:
                    best[key] = r
            for size in MINIBATCHES:
                r = _train_once("lstm", "kinematic", steps, Path(tmp) / str(i), size)
                if size not in batches or r[0] > batches[size][0]:
                    batches[size] = r
    scratch = TrainConfig(warm_start=0).n_batch
    batches = {scratch: best[("lstm", "kinematic")], **batches}
    lines = [
        "| policy | dynamics | cells | steps/s per arm | vs physics | share stepping the world "
        "| share in updates |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for (policy, dynamics), (rate, env_share, update_share, cells) in best.items():
        ratio = rate / best[(policy, "physics")][0]
        lines.append(
            f"| PPO + {policy} | {dynamics} | {cells} | {rate:.0f} | {ratio:.2f}x | "
            f"{env_share:.0%} | {update_share:.0%} |"
        )
    lines += [
        "",
        f"| PPO + lstm, kinematic, minibatch | steps/s per arm | vs {scratch} | share in updates |",
        "|---:|---:|---:|---:|",
    ]
    for size, (rate, _, update_share, _) in batches.items():
        lines.append(
            f"| {size} | {rate:.0f} | {rate / batches[scratch][0]:.2f}x | {update_share:.0%} |"
        )
    return "\n".join(lines)
