"""The two-arm cell for RLlib's multi-agent API: one policy (RLModule) per arm.

The PettingZoo env (:class:`~mldenv.envs.parallel.SharedWorkspaceParallelEnv`) is wrapped
in RLlib's ``ParallelPettingZooEnv`` and registered as :data:`ENV_NAME`; ``robot_1`` and
``robot_2`` map to modules of the same names. :func:`ppo_config` is a PPO config on the
new API stack with this package's training defaults where RLlib has the same knob
(:class:`~mldenv.learning.config.TrainConfig`: the kinematic mode, the training joint
limits, the discount, GAE, clip, entropy, epochs, batch and minibatch sizes, the policy's
layer sizes). It differs from :mod:`mldenv.learning`'s SB3 training in what RLlib does
not have in the same form: the observation's dict is flattened for RLlib's MLP encoder
(the LSTM obstacle encoder is SB3's), observations are not normalized (SB3's
``VecNormalize``), and the value network has the policy's layer sizes (SB3's is 32 x 32).
Every setting can be changed on the returned config, as RLlib's methods do::

    from mldenv.cluster import ray_session
    from mldenv.cluster.rllib import ppo_config

    with ray_session():  # an embedded Ray on the loopback interface; or an address
        algo = ppo_config(num_env_runners=2).build_algo()
        for _ in range(10):
            result = algo.train()
        algo.stop()
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mldenv.cluster.runtime import import_ray
from mldenv.envs.parallel import parallel_env
from mldenv.learning.config import TrainConfig
from mldenv.sim.cell import AGENTS

__all__ = ["ENV_NAME", "env_creator", "ppo_config", "register", "world_defaults"]

#: The name the two-arm env is registered under.
ENV_NAME = "mldenv_shared_workspace"


def world_defaults() -> dict[str, Any]:
    """The world options the arms learn in by default (:class:`TrainConfig`'s)."""
    train = TrainConfig()
    return {
        "dynamics": train.dynamics,
        "scenario": train.scenario,
        "reward": train.reward,
        "joint_limits": train.joint_limits,
        "action_scale": train.action_scale,
        "max_episode_steps": train.episode_steps,
    }


def env_creator(env_config: Mapping[str, Any]) -> Any:
    """The two-arm env as an RLlib ``MultiAgentEnv``; ``env_config`` holds the
    :class:`SharedWorkspaceParallelEnv` options over :func:`world_defaults` (an unknown
    one is a ``TypeError`` naming it)."""
    import_ray()
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(parallel_env(**{**world_defaults(), **dict(env_config)}))


def register(name: str = ENV_NAME) -> str:
    """Registers :func:`env_creator` with Tune's registry as ``name``; returns it."""
    import_ray()
    from ray.tune.registry import register_env

    register_env(name, env_creator)
    return name


def _module_of(agent_id: str, episode: Any, **kwargs: Any) -> str:
    """Each arm has its own module, named as the agent."""
    return agent_id


def _flatten(env: Any, spaces: Any, device: Any) -> Any:
    from ray.rllib.connectors.env_to_module import FlattenObservations

    return FlattenObservations(multi_agent=True)


def ppo_config(
    env_config: Mapping[str, Any] | None = None, num_env_runners: int = 0, seed: int = 0
) -> Any:
    """RLlib's ``PPOConfig`` for both arms (see the module docstring); ``env_config``
    over :func:`world_defaults`, ``num_env_runners`` sampling actors (0: the driver
    samples), ``seed`` RLlib's."""
    if num_env_runners < 0:
        raise ValueError(f"num_env_runners must be >= 0, got {num_env_runners}")
    name = register()
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    # RLlib has no warm start: its arms learn from scratch, with the minibatch for that.
    train = TrainConfig(warm_start=0)
    return (
        PPOConfig()
        .environment(name, env_config=dict(env_config or {}))
        .env_runners(num_env_runners=num_env_runners, env_to_module_connector=_flatten)
        .multi_agent(policies=set(AGENTS), policy_mapping_fn=_module_of)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={a: RLModuleSpec() for a in AGENTS}),
            # A value network of its own, as SB3's (RLlib shares the encoder by default).
            model_config=DefaultModelConfig(fcnet_hiddens=list(train.pi), vf_share_layers=False),
        )
        .training(
            gamma=train.gamma,
            lambda_=train.gae_lambda,
            lr=train.learning_rate,
            clip_param=train.clip_range,
            entropy_coeff=train.ent_coef,
            num_epochs=train.n_epochs,
            minibatch_size=train.n_batch,
            train_batch_size_per_learner=train.n_steps,
        )
        .debugging(seed=seed)
    )
