"""The deterministic absolute pose regressor shared by the baselines (METHOD.md §7).

    backbone -> z-scored feature (B, F) -> ResidualMLP(F -> 9) -> translation (normalised) + 6-d rotation -> SE(3)

Same backbone, feature z-scoring, MLP widths/depth/skip, translation normalisation and 6-d rotation
as the CVAE decoder (the regressor is the CVAE decoder without z), trained with the same Lie-algebra
Gaussian NLL and learned homoscedastic 6x6 noise covariance (:class:`reloc.noise.CholeskyNoise`):

    loss = -log N(log(f(x)^{-1} y)^vee; 0, Sigma)

With ``config.dropout > 0`` every hidden layer of the MLP is followed by dropout during training,
and :meth:`PoseRegressor.sample_passes` keeps it on at test time with explicit masks from a
``torch.Generator`` (this is BPN, :mod:`reloc.baselines.bpn`).

The data-statistics, feature and pose-parametrisation methods are the CVAE's own
(:class:`reloc.model.CVAE`): the MLP is named ``decoder`` so that they apply unchanged.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from reloc.config import ModelConfig
from reloc.model import CVAE, init_backbone_features
from reloc.networks import ResidualMLP
from reloc.noise import CholeskyNoise, se3_residual

__all__ = ["PoseRegressor", "uniform"]


def uniform(shape: tuple[int, ...], *, like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """U[0, 1) draws with the dtype/device of ``like`` from ``generator`` (any device)."""
    if generator is None:
        return torch.rand(shape, dtype=like.dtype, device=like.device)
    return torch.rand(shape, dtype=like.dtype, device=generator.device, generator=generator).to(like.device)


class PoseRegressor(nn.Module):
    """Image -> one SE(3) camera pose (world_from_cam), with an optional MC-dropout head."""

    kind = "regressor"

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or ModelConfig()
        self.init_kwargs: dict[str, Any] = {}
        feat_dim = init_backbone_features(self, config)
        self.decoder = ResidualMLP(
            feat_dim, 9, config.hidden_dim, config.num_layers, config.skip_layer, config.leaky_slope, config.dropout
        )
        self.noise = CholeskyNoise(6, config.noise_init_sigma)

    # the CVAE's data statistics, feature pipeline, pose parametrisation and persistence
    device = CVAE.device
    fit_data_stats = CVAE.fit_data_stats
    preprocess = CVAE.preprocess
    raw_features = CVAE.raw_features
    normalize_features = CVAE.normalize_features
    features = CVAE.features
    _resolve_features = CVAE._resolve_features
    pose_to_input = CVAE.pose_to_input
    output_to_pose = CVAE.output_to_pose
    save = CVAE.save

    def train(self, mode: bool = True) -> PoseRegressor:
        super().train(mode)
        if self.config.freeze_backbone:
            self.backbone.eval()  # a frozen backbone keeps its BatchNorm statistics
        return self

    # ------------------------------------------------------------------------------------------
    # head

    def dropout_masks(
        self, shape: tuple[int, ...], *, like: torch.Tensor, generator: torch.Generator | None
    ) -> list[torch.Tensor] | None:
        """Inverted-dropout masks (keep / (1 - p)), one (*shape, hidden) tensor per hidden layer; None if p = 0."""
        p = self.config.dropout
        if p == 0:
            return None
        h = self.config.hidden_dim
        return [
            (uniform((*shape, h), like=like, generator=generator) >= p).to(like.dtype) / (1 - p)
            for _ in range(self.config.num_layers)
        ]

    def _no_dropout(self) -> list[float]:
        """Unit masks: a deterministic head even in training mode."""
        return [1.0] * self.config.num_layers

    def head(self, features: torch.Tensor, dropout_mask: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Normalised features (..., F) -> world_from_cam (..., 4, 4). Dropout only through ``dropout_mask``
        (or ``F.dropout`` in training mode without masks)."""
        return self.output_to_pose(self.decoder(features, dropout_mask))

    def nll(
        self, features: torch.Tensor, world_from_cam: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Training loss per pair: -log N(log(f(x)^{-1} y)^vee; 0, Sigma), with fresh dropout masks
        (training) when ``config.dropout > 0``. features: (B, F) normalised, world_from_cam: (B, 4, 4) -> (B,)."""
        masks = self.dropout_masks((features.shape[0],), like=features, generator=generator) if self.training else None
        y_hat = self.head(features, masks)
        return -self.noise.log_prob(se3_residual(y_hat, world_from_cam.to(y_hat)))

    # ------------------------------------------------------------------------------------------
    # prediction

    @torch.no_grad()
    def predict_poses(self, images: Any = None, *, features: torch.Tensor | None = None) -> torch.Tensor:
        """Deterministic prediction (dropout off): -> (B, 4, 4) world_from_cam. Call ``eval()`` first
        for a trainable backbone (BatchNorm)."""
        feats = self._resolve_features(images, features)
        return self.head(feats, self._no_dropout())

    @torch.no_grad()
    def sample_passes(
        self,
        images: Any = None,
        passes: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        max_rows: int = 65536,
    ) -> torch.Tensor:
        """T stochastic passes of the MLP with dropout ON (independent masks per pass), the backbone
        feature computed once: -> (B, T, 4, 4). Without dropout (p = 0) all passes are the deterministic
        prediction. Rows are batched as (B * T) and chunked to ``max_rows``."""
        if passes < 1:
            raise ValueError(f"passes must be >= 1, got {passes}")
        feats = self._resolve_features(images, features)
        B = feats.shape[0]
        if self.config.dropout == 0:
            return self.head(feats, self._no_dropout())[:, None].expand(B, passes, 4, 4).clone()
        step = max(1, max_rows // passes)
        out = []
        for b0 in range(0, B, step):
            f = feats[b0 : b0 + step]
            masks = self.dropout_masks((f.shape[0], passes), like=f, generator=generator)
            out.append(self.head(f[:, None].expand(f.shape[0], passes, f.shape[1]), masks))
        return torch.cat(out)
