"""The LSTM obstacle encoder against a per-sample oracle: an LSTM run on the valid
obstacles alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from mldenv.policies import ObstacleLSTMExtractor, lstm_policy_kwargs

K = 6


def _space(k: int = K) -> spaces.Dict:
    return spaces.Dict(
        {
            "joint_positions": spaces.Box(-6.3, 6.3, (6,), np.float32),
            "obstacle_points": spaces.Box(-10, 10, (k, 4, 3), np.float32),
            "obstacle_distances": spaces.Box(0, 20, (k, 4), np.float32),
            "obstacle_mask": spaces.Box(0, 1, (k,), np.float32),
        }
    )


def _obs(rng: np.random.Generator, counts: list[int], pad: float = 0.0) -> dict[str, torch.Tensor]:
    b = len(counts)
    points = rng.normal(size=(b, K, 4, 3)).astype(np.float32)
    dists = rng.uniform(0, 3, (b, K, 4)).astype(np.float32)
    mask = np.zeros((b, K), np.float32)
    for i, n in enumerate(counts):
        mask[i, :n] = 1
        points[i, n:] = pad
        dists[i, n:] = pad
    return {
        "joint_positions": torch.as_tensor(rng.normal(size=(b, 6)).astype(np.float32)),
        "obstacle_points": torch.as_tensor(points),
        "obstacle_distances": torch.as_tensor(dists),
        "obstacle_mask": torch.as_tensor(mask),
    }


@pytest.fixture
def extractor() -> ObstacleLSTMExtractor:
    torch.manual_seed(0)
    return ObstacleLSTMExtractor(_space(), lstm_units=16)


def test_shapes_and_oracle(extractor: ObstacleLSTMExtractor) -> None:
    rng = np.random.default_rng(1)
    counts = [0, 1, 3, K]
    obs = _obs(rng, counts)
    out = extractor(obs)
    assert out.shape == (4, 16 + 6) == (4, extractor.features_dim)
    torch.testing.assert_close(out[:, 16:], obs["joint_positions"])
    for i, n in enumerate(counts):
        if n == 0:
            assert torch.all(out[i, :16] == 0)
            continue
        seq = torch.cat(
            [obs["obstacle_points"][i, :n].flatten(1), obs["obstacle_distances"][i, :n]], 1
        )
        _, (h, _) = extractor.lstm(seq[None])
        torch.testing.assert_close(out[i, :16], h[0, 0], rtol=1e-5, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    counts=st.lists(st.integers(0, K), min_size=1, max_size=5),
    pad=st.floats(-1e3, 1e3, allow_nan=False, width=32),
)
def test_padding_never_changes_the_output(counts: list[int], pad: float) -> None:
    torch.manual_seed(0)
    ex = ObstacleLSTMExtractor(_space(), lstm_units=8)
    a = _obs(np.random.default_rng(2), counts, 0.0)
    b = _obs(np.random.default_rng(2), counts, pad)
    torch.testing.assert_close(ex(a), ex(b), rtol=0, atol=0)


def test_valid_obstacles_may_lie_anywhere(extractor: ObstacleLSTMExtractor) -> None:
    """A mask with gaps means the valid obstacles in their order, gaps skipped."""
    rng = np.random.default_rng(3)
    packed = _obs(rng, [3])
    spread = {k: v.clone() for k, v in packed.items()}
    slots = [1, 3, 4]
    for key in ("obstacle_points", "obstacle_distances"):
        spread[key][:] = 7.0
        spread[key][0, slots] = packed[key][0, :3]
    spread["obstacle_mask"][:] = 0
    spread["obstacle_mask"][0, slots] = 1
    torch.testing.assert_close(extractor(spread), extractor(packed))


def test_gradients_reach_the_lstm_and_not_the_padding(extractor: ObstacleLSTMExtractor) -> None:
    obs = _obs(np.random.default_rng(4), [2, 0])
    obs["obstacle_points"].requires_grad_(True)
    extractor(obs).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in extractor.lstm.parameters())
    grad = obs["obstacle_points"].grad
    assert grad is not None
    assert grad[0, :2].abs().sum() > 0
    assert torch.all(grad[0, 2:] == 0) and torch.all(grad[1] == 0)


def test_without_distances() -> None:
    ex = ObstacleLSTMExtractor(_space(), lstm_units=4, use_distances=False)
    assert ex.lstm.input_size == 12
    assert ex(_obs(np.random.default_rng(5), [2])).shape == (1, 10)


def test_bad_spaces() -> None:
    with pytest.raises(TypeError, match="observation_space must be"):
        ObstacleLSTMExtractor(spaces.Box(0, 1, (90,)))  # type: ignore[arg-type]
    bad = _space()
    del bad.spaces["obstacle_mask"]
    with pytest.raises(ValueError, match="obstacle_mask"):
        ObstacleLSTMExtractor(bad)
    wrong = _space()
    wrong.spaces["obstacle_distances"] = spaces.Box(0, 20, (K, 3), np.float32)
    with pytest.raises(ValueError, match="obstacle_distances"):
        ObstacleLSTMExtractor(wrong)
    with pytest.raises(ValueError, match="lstm_units"):
        ObstacleLSTMExtractor(_space(), lstm_units=0)


def test_policy_kwargs_are_the_originals_and_fresh() -> None:
    a, b = lstm_policy_kwargs(), lstm_policy_kwargs()
    assert a["features_extractor_kwargs"]["lstm_units"] == 64
    assert a["net_arch"] == {"pi": [128, 128, 128], "vf": [32, 32]}
    a["net_arch"]["pi"].append(1)
    assert b["net_arch"]["pi"] == [128, 128, 128]
