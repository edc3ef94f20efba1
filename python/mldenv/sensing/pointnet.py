"""PointNet semantic segmentation (Qi et al. 2017, "PointNet: Deep Learning on Point Sets
for 3D Classification and Segmentation"): one class label per point of a cloud.

The network, as in the paper's Fig. 2 (on ``in_features`` channels per point: the
coordinates, then any further per-point inputs, such as the distances to the cell's
bodies of :func:`mldenv.sensing.segmenter.point_features`):

- optional input transform: a T-Net predicts a 3 x 3 matrix from the cloud, and every
  point is multiplied by it;
- shared per-point MLP in_features -> 64 -> 64: the *local* feature of each point;
- optional feature transform: a T-Net predicts a 64 x 64 matrix applied to the local
  features, kept near orthogonal by the paper's regulariser ``||I - A A^T||_F^2``;
- shared per-point MLP 64 -> 64 -> 128 -> 1024, max-pooled over the points: the cloud's
  *global* feature;
- segmentation head on each point's ``[local 64 ; global 1024]`` (1088) -> 512 -> 256 ->
  128 -> classes.

Every hidden layer is followed by BatchNorm and ReLU, as in the paper; layers followed by
BatchNorm carry no bias (the norm's shift makes it redundant). Per-point layers are
``Linear`` layers over all the batch's points at once, one matrix product each (the same
map as the paper's 1 x 1 convolutions).

The head's first layer is computed in two parts: ``W [l ; g] = W_l l + W_g g``, so the
1024-d global part is multiplied once per cloud and broadcast over its points, rather than
once per point after concatenating. That is the same function, and the most expensive
per-point layer of the concatenated form (1088 x 512) shrinks to 64 x 512.

For inference, :func:`fold_batchnorm` folds every BatchNorm into the layer before it (in
eval mode a BatchNorm is a fixed affine map per channel): the same logits, without the
BatchNorm passes over every point's features (about a tenth of the time on a CPU).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_linear_bn_eval

from mldenv.sensing.labels import NUM_CLASSES

__all__ = ["PointNetSeg", "TNet", "fold_batchnorm", "orthogonality_loss"]


def _check_widths(name: str, widths: Sequence[int]) -> tuple[int, ...]:
    widths = tuple(int(w) for w in widths)
    if not widths or any(w < 1 for w in widths):
        raise ValueError(f"{name} must hold positive layer widths, got {widths}")
    return widths


def _mlp(in_features: int, widths: Sequence[int]) -> nn.Sequential:
    """Linear -> BatchNorm -> ReLU per width, over rows of an (R, in_features) input (rows
    are points for the shared per-point MLPs, clouds for the T-Nets' fully connected part)."""
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(in_features, w, bias=False), nn.BatchNorm1d(w), nn.ReLU(inplace=True)]
        in_features = w
    return nn.Sequential(*layers)


def orthogonality_loss(matrices: Tensor) -> Tensor:
    """The paper's regulariser of a feature transform, ``||I - A A^T||_F^2``, averaged over
    the batch: zero exactly when every matrix is orthogonal.

    Args:
        matrices: (B, k, k) transforms.
    """
    if matrices.ndim != 3 or matrices.shape[1] != matrices.shape[2]:
        raise ValueError(f"matrices must have shape (B, k, k), got {tuple(matrices.shape)}")
    eye = torch.eye(matrices.shape[1], dtype=matrices.dtype, device=matrices.device)
    diff = eye - torch.bmm(matrices, matrices.transpose(1, 2))
    return diff.square().sum(dim=(1, 2)).mean()


class TNet(nn.Module):
    """A mini-PointNet that predicts a k x k transform of its input cloud (the paper's
    T-Net): shared MLP per point, max-pool, fully connected layers, then k*k outputs.

    The output layer starts at zero weights and an identity bias (as the paper's code), so
    a fresh T-Net is the identity transform and training starts from the plain network.
    """

    def __init__(
        self,
        k: int,
        point_widths: Sequence[int] = (64, 128, 1024),
        fc_widths: Sequence[int] = (512, 256),
    ) -> None:
        super().__init__()
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        point_widths = _check_widths("point_widths", point_widths)
        fc_widths = _check_widths("fc_widths", fc_widths)
        self.k = k
        self.point_mlp = _mlp(k, point_widths)
        self.fc = _mlp(point_widths[-1], fc_widths)
        self.out = nn.Linear(fc_widths[-1], k * k)
        nn.init.zeros_(self.out.weight)
        with torch.no_grad():
            self.out.bias.copy_(torch.eye(k).flatten())

    def forward(self, x: Tensor) -> Tensor:
        """(B, N, k) points or features -> (B, k, k) transforms."""
        b, n, k = x.shape
        h = self.point_mlp(x.reshape(b * n, k)).reshape(b, n, -1).amax(dim=1)
        out: Tensor = self.out(self.fc(h))
        return out.reshape(b, k, k)


class PointNetSeg(nn.Module):
    """PointNet for semantic segmentation: (B, N, in_features) points -> (B, N,
    num_classes) logits.

    Args:
        num_classes: labels per point (the cell's five classes by default).
        in_features: channels per point: x, y, z first (the input transform turns those),
            then any further inputs (3: the coordinates alone, as in the paper).
        local_widths: the per-point MLP before the global one; its last width is the local
            feature concatenated into the head (paper: 64, 64).
        global_widths: the per-point MLP whose max over the points is the global feature
            (paper: 64, 128, 1024).
        head_widths: the hidden layers of the segmentation head (paper: 512, 256, 128).
        input_transform: predict and apply a 3 x 3 input transform (T-Net).
        feature_transform: predict and apply a transform of the local features (T-Net),
            regularised by :meth:`regularization_loss`.
        tnet_point_widths, tnet_fc_widths: the T-Nets' layers (paper: 64, 128, 1024 and
            512, 256).
        dropout: dropout probability before the classifier layer (0: none).
    """

    def __init__(
        self,
        num_classes: int = NUM_CLASSES,
        *,
        in_features: int = 3,
        local_widths: Sequence[int] = (64, 64),
        global_widths: Sequence[int] = (64, 128, 1024),
        head_widths: Sequence[int] = (512, 256, 128),
        input_transform: bool = False,
        feature_transform: bool = False,
        tnet_point_widths: Sequence[int] = (64, 128, 1024),
        tnet_fc_widths: Sequence[int] = (512, 256),
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if num_classes < 1:
            raise ValueError(f"num_classes must be >= 1, got {num_classes}")
        if in_features < 3:
            raise ValueError(f"in_features must be >= 3 (x, y, z first), got {in_features}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {dropout}")
        local_widths = _check_widths("local_widths", local_widths)
        global_widths = _check_widths("global_widths", global_widths)
        head_widths = _check_widths("head_widths", head_widths)
        tnet_point_widths = _check_widths("tnet_point_widths", tnet_point_widths)
        tnet_fc_widths = _check_widths("tnet_fc_widths", tnet_fc_widths)
        #: The constructor's arguments: what a saved model needs to be rebuilt.
        self.kwargs: dict[str, Any] = {
            "num_classes": int(num_classes),
            "in_features": int(in_features),
            "local_widths": list(local_widths),
            "global_widths": list(global_widths),
            "head_widths": list(head_widths),
            "input_transform": bool(input_transform),
            "feature_transform": bool(feature_transform),
            "tnet_point_widths": list(tnet_point_widths),
            "tnet_fc_widths": list(tnet_fc_widths),
            "dropout": float(dropout),
        }
        local_dim, global_dim = local_widths[-1], global_widths[-1]
        self.input_tnet = TNet(3, tnet_point_widths, tnet_fc_widths) if input_transform else None
        self.in_features = int(in_features)
        self.local_mlp = _mlp(self.in_features, local_widths)
        self.feature_tnet = (
            TNet(local_dim, tnet_point_widths, tnet_fc_widths) if feature_transform else None
        )
        self.global_mlp = _mlp(local_dim, global_widths)
        # The head's first layer on [local ; global], split (see the module docstring).
        self.head_local = nn.Linear(local_dim, head_widths[0], bias=False)
        self.head_global = nn.Linear(global_dim, head_widths[0], bias=False)
        rest: list[nn.Module] = [nn.BatchNorm1d(head_widths[0]), nn.ReLU(inplace=True)]
        rest.append(_mlp(head_widths[0], head_widths[1:]))
        if dropout > 0.0:
            rest.append(nn.Dropout(dropout))
        rest.append(nn.Linear(head_widths[-1], num_classes))
        self.head_rest = nn.Sequential(*rest)
        self._feature_matrix: Tensor | None = None

    def features(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """Each point's local feature (B, N, local) and each cloud's global feature
        (B, global), after the transforms that are enabled."""
        c = self.in_features
        if points.ndim != 3 or points.shape[2] != c or points.shape[1] < 1:
            raise ValueError(f"points must have shape (B, N, {c}), got {tuple(points.shape)}")
        b, n, _ = points.shape
        if self.input_tnet is not None:
            xyz = torch.bmm(points[..., :3], self.input_tnet(points[..., :3]))
            points = torch.cat([xyz, points[..., 3:]], dim=2)
        local = self.local_mlp(points.reshape(b * n, c)).reshape(b, n, -1)
        if self.feature_tnet is not None:
            matrix = self.feature_tnet(local)
            self._feature_matrix = matrix
            local = torch.bmm(local, matrix)
        glob = self.global_mlp(local.reshape(b * n, -1)).reshape(b, n, -1).amax(dim=1)
        return local, glob

    def forward(self, points: Tensor) -> Tensor:
        """Per-point class logits.

        Args:
            points: (B, N, in_features) float32: metres, world frame, then the further
                inputs.

        Returns:
            (B, N, num_classes) logits.
        """
        local, glob = self.features(points)
        b, n, c = local.shape
        h = self.head_local(local.reshape(b * n, c)).reshape(b, n, -1)
        # In place: the matrix product's backward does not need its output.
        h.add_(self.head_global(glob).unsqueeze(1))
        logits: Tensor = self.head_rest(h.reshape(b * n, -1))
        return logits.reshape(b, n, -1)

    def regularization_loss(self) -> Tensor:
        """The feature transform's orthogonality loss of the last forward pass (a zero
        scalar when the network has no feature transform)."""
        if self.feature_tnet is None:
            return torch.zeros(())
        if self._feature_matrix is None:
            raise RuntimeError("regularization_loss needs a forward pass first")
        return orthogonality_loss(self._feature_matrix)

    def predict(self, points: npt.NDArray[np.floating[Any]]) -> npt.NDArray[np.int64]:
        """The most likely class of every point, in eval mode and without autograd.

        Args:
            points: (N, C) or (B, N, C) floating-point, C = ``in_features``.

        Returns:
            (N,) or (B, N) int64 labels, as ``points`` is shaped.
        """
        if not isinstance(points, np.ndarray) or not np.issubdtype(points.dtype, np.floating):
            kind = points.dtype if isinstance(points, np.ndarray) else type(points).__name__
            raise ValueError(f"points must be a floating-point numpy array, got {kind}")
        c = self.in_features
        if points.ndim not in (2, 3) or points.shape[-1] != c or points.shape[-2] < 1:
            raise ValueError(f"points must have shape (N, {c}) or (B, N, {c}), got {points.shape}")
        if not np.isfinite(points).all():
            raise ValueError("points must be finite (no NaN or inf)")
        batch = points if points.ndim == 3 else points[None]
        x = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32))
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode():
                labels = self(x).argmax(dim=2).numpy()
        finally:
            self.train(was_training)
        out: npt.NDArray[np.int64] = labels.astype(np.int64, copy=False)
        return out if points.ndim == 3 else out[0]


def fold_batchnorm(model: PointNetSeg) -> PointNetSeg:
    """An inference copy of ``model``: eval mode, no gradients, and every BatchNorm folded
    into the linear layer before it (scaled weights plus a bias), so its logits equal
    ``model``'s in eval mode up to float rounding. The copy is for inference only: it has
    no BatchNorm left to train, and its state dict does not load into a ``PointNetSeg``.
    """
    folded = copy.deepcopy(model).eval().requires_grad_(False)
    for seq in [m for m in folded.modules() if isinstance(m, nn.Sequential)]:
        for i in range(len(seq) - 1):
            linear, bn = seq[i], seq[i + 1]
            if isinstance(linear, nn.Linear) and isinstance(bn, nn.BatchNorm1d):
                seq[i], seq[i + 1] = fuse_linear_bn_eval(linear, bn), nn.Identity()
    # The head's first BatchNorm follows the sum of its two parts: both are scaled, and
    # the shift goes into the per-point part's bias.
    bn = folded.head_rest[0]
    if not isinstance(bn, nn.BatchNorm1d) or bn.running_var is None:
        raise ValueError("model must be a PointNetSeg whose BatchNorms are not folded yet")
    folded.head_local = fuse_linear_bn_eval(folded.head_local, bn)
    scale = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
    folded.head_global.weight.mul_(scale[:, None])
    folded.head_rest[0] = nn.Identity()
    return folded
