"""The paper's policy: an LSTM that embeds the variable set of obstacles, for SB3.

:class:`ObstacleLSTMExtractor` reads the Dict observation of ``mldenv/SharedWorkspace-v0``
and feeds the LSTM one obstacle per step, in the env's order (by ``D_min``, the closest
last, as in GA3C-CADRL); each step is the obstacle's 4 points in the arm's base frame and
their 4 distances. Its last hidden state after the true number of obstacles (read from
``obstacle_mask``) is concatenated with the joint positions. Masked slots never reach the
output, wherever they lie and whatever they hold; with no obstacle the embedding is the
LSTM's zero initial state.

:func:`lstm_policy_kwargs` gives SB3 the original's sizes: 64 LSTM units, policy head
3 x 128, value head 2 x 32.
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["ObstacleLSTMExtractor", "lstm_policy_kwargs", "mlp_policy_kwargs"]

#: The keys the extractor reads.
KEYS = ("joint_positions", "obstacle_points", "obstacle_distances", "obstacle_mask")


class ObstacleLSTMExtractor(BaseFeaturesExtractor):
    """LSTM over the obstacles, concatenated with the joint positions.

    Args:
        observation_space: the env's Dict space (keys :data:`KEYS`; ``obstacle_points``
            of shape (K, P, 3), ``obstacle_distances`` (K, P), ``obstacle_mask`` (K,)).
        lstm_units: hidden size of the LSTM (the original: 64).
        use_distances: feed each obstacle's P distances with its points.
    """

    def __init__(
        self, observation_space: spaces.Dict, lstm_units: int = 64, use_distances: bool = True
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                f"observation_space must be a gymnasium.spaces.Dict, got {observation_space}"
            )
        missing = [k for k in KEYS if k not in observation_space.spaces]
        if missing:
            raise ValueError(f"observation_space lacks the keys {missing}")
        if lstm_units < 1:
            raise ValueError(f"lstm_units must be >= 1, got {lstm_units}")
        shapes = {k: observation_space[k].shape for k in KEYS}
        k, p, three = shapes["obstacle_points"] or (0, 0, 0)
        if three != 3 or shapes["obstacle_distances"] != (k, p) or shapes["obstacle_mask"] != (k,):
            raise ValueError(
                "need obstacle_points (K, P, 3), obstacle_distances (K, P) and obstacle_mask "
                f"(K,), got {shapes}"
            )
        (n_joints,) = shapes["joint_positions"] or (0,)
        super().__init__(observation_space, features_dim=lstm_units + n_joints)
        self.use_distances = use_distances
        self.lstm = nn.LSTM(p * 3 + (p if use_distances else 0), lstm_units, batch_first=True)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        points = observations["obstacle_points"].flatten(2)
        steps = (
            torch.cat([points, observations["obstacle_distances"]], dim=2)
            if self.use_distances
            else points
        )
        valid = observations["obstacle_mask"] > 0.5
        # Valid obstacles first, in their order (a stable sort): the LSTM is causal, so its
        # output after the last valid step depends on the valid steps alone.
        order = torch.sort((~valid).to(torch.int8), dim=1, stable=True).indices
        steps = torch.gather(steps, 1, order.unsqueeze(2).expand_as(steps))
        lengths = valid.sum(dim=1)
        # Past the longest row's last obstacle every row holds padding, which no output
        # read below depends on: the LSTM stops there (most slots are padding: a mate's
        # two links and a person or two fill 2 to 4 of the 8).
        longest = max(int(lengths.max()), 1)
        out, _ = self.lstm(steps[:, :longest])
        last = out[torch.arange(out.shape[0], device=out.device), (lengths - 1).clamp(min=0)]
        embedding = torch.where((lengths > 0).unsqueeze(1), last, torch.zeros_like(last))
        return torch.cat([embedding, observations["joint_positions"]], dim=1)


def lstm_policy_kwargs(
    lstm_units: int = 64,
    pi: tuple[int, ...] = (128, 128, 128),
    vf: tuple[int, ...] = (32, 32),
    use_distances: bool = True,
) -> dict[str, Any]:
    """``policy_kwargs`` of the paper's policy for SB3's ``MultiInputPolicy`` (defaults:
    the original's sizes)."""
    return {
        "features_extractor_class": ObstacleLSTMExtractor,
        "features_extractor_kwargs": {"lstm_units": lstm_units, "use_distances": use_distances},
        "net_arch": {"pi": list(pi), "vf": list(vf)},
    }


def mlp_policy_kwargs(
    pi: tuple[int, ...] = (128, 128, 128), vf: tuple[int, ...] = (32, 32)
) -> dict[str, Any]:
    """``policy_kwargs`` of the flat-MLP baseline (``MlpPolicy`` on the original
    90-vector): the same heads as the paper's policy."""
    return {"net_arch": {"pi": list(pi), "vf": list(vf)}}
