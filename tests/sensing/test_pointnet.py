"""PointNet segmentation: the network's invariants, the split head layer against the
paper's concatenated one, the folded BatchNorms, the transforms and their regulariser,
and input validation."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mldenv.sensing.labels import NUM_CLASSES
from mldenv.sensing.pointnet import PointNetSeg, fold_batchnorm, orthogonality_loss
from tests.nets import SMALL, one_thread  # noqa: F401  (an autouse fixture)


def _warm_up(model: PointNetSeg, x: torch.Tensor) -> None:
    """A few training-mode passes, so BatchNorm's running statistics are not the identity."""
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(x)
    model.eval()


@pytest.mark.parametrize("transforms", [(False, False), (True, True)])
def test_shapes(transforms: tuple[bool, bool]) -> None:
    torch.manual_seed(0)
    it, ft = transforms
    model = PointNetSeg(input_transform=it, feature_transform=ft)
    logits = model(torch.randn(2, 64, 3))
    assert logits.shape == (2, 64, NUM_CLASSES)
    assert PointNetSeg(3, **SMALL)(torch.randn(2, 10, 3)).shape == (2, 10, 3)


def test_permuting_points_permutes_logits() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, **SMALL)
    x = torch.randn(2, 100, 3)
    _warm_up(model, x)
    perm = torch.randperm(100)
    with torch.inference_mode():
        torch.testing.assert_close(model(x[:, perm]), model(x)[:, perm], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("feature_transform", [False, True])
def test_split_head_layer_equals_the_concatenated_layer(feature_transform: bool) -> None:
    torch.manual_seed(0)
    model = PointNetSeg(feature_transform=feature_transform)
    x = torch.randn(2, 128, 3)
    _warm_up(model, x)
    weight = torch.cat([model.head_local.weight, model.head_global.weight], dim=1)
    assert weight.shape == (512, 64 + 1024)
    with torch.inference_mode():
        local, glob = model.features(x)
        joined = torch.cat([local, glob[:, None].expand(-1, local.shape[1], -1)], dim=2)
        reference = model.head_rest(F.linear(joined.reshape(-1, 1088), weight))
        torch.testing.assert_close(model(x), reference.reshape(2, 128, -1), atol=1e-5, rtol=0)


def test_folded_batchnorm_gives_the_same_logits() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, **SMALL)
    x = torch.randn(2, 100, 3)
    _warm_up(model, x)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in folded.modules())
    assert model.head_local.bias is None, "the original is left alone"
    with torch.inference_mode():
        torch.testing.assert_close(folded(x), model(x), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="model"):
        fold_batchnorm(folded)


@pytest.mark.parametrize("it", [False, True])
@pytest.mark.parametrize("ft", [False, True])
def test_transforms_train_forward_and_backward(it: bool, ft: bool) -> None:
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=it, feature_transform=ft, **SMALL)
    logits = model(torch.randn(3, 50, 3))
    loss = F.cross_entropy(logits.reshape(-1, NUM_CLASSES), torch.randint(0, 5, (150,)))
    loss = loss + 1e-3 * model.regularization_loss()
    loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())
    assert (model.input_tnet is not None) == it
    assert (model.feature_tnet is not None) == ft


def test_gradients_reach_every_parameter() -> None:
    """The T-Nets' output layers start at zero, which blocks the gradient to the layers
    before them until the first step moves them; after it every parameter learns."""
    torch.manual_seed(0)
    model = PointNetSeg(input_transform=True, feature_transform=True, dropout=0.3, **SMALL)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    x, y = torch.randn(4, 60, 3), torch.randint(0, 5, (240,))
    for _ in range(2):
        opt.zero_grad()
        loss = F.cross_entropy(model(x).reshape(-1, NUM_CLASSES), y)
        (loss + model.regularization_loss()).backward()
        opt.step()
    dead = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum()]
    assert dead == []


def test_orthogonality_loss() -> None:
    torch.manual_seed(0)
    q, _ = torch.linalg.qr(torch.randn(4, 16, 16))
    assert orthogonality_loss(q).item() < 1e-5
    assert orthogonality_loss(2 * torch.eye(3)[None]).item() == pytest.approx(27.0)
    with pytest.raises(ValueError, match="matrices"):
        orthogonality_loss(torch.zeros(2, 3, 4))
    model = PointNetSeg(feature_transform=True, **SMALL)
    with pytest.raises(RuntimeError, match="forward"):
        model.regularization_loss()
    model(torch.randn(2, 20, 3))
    # A fresh T-Net is the identity transform.
    assert model.regularization_loss().item() == 0.0
    assert PointNetSeg(**SMALL).regularization_loss().item() == 0.0


def test_predict_labels_and_mode() -> None:
    torch.manual_seed(0)
    model = PointNetSeg(**SMALL)
    points = np.random.default_rng(0).normal(size=(2, 30, 3))
    batch = model.predict(points)
    assert batch.shape == (2, 30) and batch.dtype == np.int64
    assert model.training, "predict restores the training mode"
    np.testing.assert_array_equal(model.predict(points[1]), batch[1])
    model.eval()
    with torch.no_grad():
        expected = model(torch.from_numpy(points.astype(np.float32))).argmax(2).numpy()
    np.testing.assert_array_equal(batch, expected)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 4)),
        np.zeros(3),
        np.zeros((0, 3)),
        np.zeros((10, 3), dtype=np.int64),
        np.array([[0.0, 0.0, np.nan]]),
        np.array([[np.inf, 0.0, 0.0]]),
        [[0.0, 0.0, 0.0]],
    ],
)
def test_bad_points_name_the_argument(bad: Any) -> None:
    model = PointNetSeg(**SMALL)
    with pytest.raises(ValueError, match="points"):
        model.predict(bad)


def test_bad_arguments_name_themselves() -> None:
    model = PointNetSeg(**SMALL)
    with pytest.raises(ValueError, match="points"):
        model(torch.zeros(10, 3))
    with pytest.raises(ValueError, match="head_widths"):
        PointNetSeg(head_widths=())
    with pytest.raises(ValueError, match="dropout"):
        PointNetSeg(dropout=1.0)


def test_further_inputs_pass_the_input_transform_untouched() -> None:
    """With ``in_features`` > 3 the input T-Net turns x, y, z only: a T-Net fixed to swap
    x and y gives the logits of the plain network on swapped points, the extra channels
    as they were."""
    torch.manual_seed(0)
    model = PointNetSeg(in_features=5, input_transform=True, **SMALL).eval()
    plain = PointNetSeg(in_features=5, **SMALL).eval()
    plain.load_state_dict(
        {k: v for k, v in model.state_dict().items() if not k.startswith("input_tnet")}
    )
    swap = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert model.input_tnet is not None
    with torch.no_grad():
        model.input_tnet.out.bias.copy_(swap.flatten())
        points = torch.randn(2, 40, 5)
        swapped = torch.cat([points[..., [1, 0, 2]], points[..., 3:]], dim=2)
        torch.testing.assert_close(model(points), plain(swapped))
    with pytest.raises(ValueError, match=r"\(B, N, 5\)"):
        model(torch.zeros(1, 4, 3))
    with pytest.raises(ValueError, match="in_features"):
        PointNetSeg(in_features=2)
