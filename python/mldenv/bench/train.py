"""The training suite: PPO with the LSTM encoder against PPO with the flat-MLP baseline,
both arms learning in the same world, with the shares of the wall time spent stepping the
world and in PPO's updates."""

from __future__ import annotations

import time
from pathlib import Path

from mldenv.bench.timing import time_calls

__all__ = ["run_train"]


def _train_once(policy: str, steps: int, workdir: Path) -> tuple[float, float, float]:
    """Steps per second of both arms learning, and the shares of the wall time spent
    stepping the world and in PPO's updates (the rest: SB3's acting and bookkeeping)."""
    from mldenv.learning.config import TrainConfig
    from mldenv.learning.trainer import Trainer

    cfg = TrainConfig(timesteps=steps, policy=policy, checkpoint_every=0, tensorboard=False)
    trainer = Trainer(cfg, workdir / policy)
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
