"""HR-APR's uncertainty (Liu et al., 2024) on the shared deterministic regressor (docs/method.md §7).

The pose is the regressor's single deterministic prediction. Its uncertainty comes from how well
the query resembles the training images **near the predicted position**:

    neighbours(x) = { training frames j : |c_j - c_hat(x)| <= radius }      (camera centres, metres)
    similarity(x) = max_{j in neighbours} cos(phi(x), phi_j)               (backbone features)
                  = -1 (the minimum) when there is no neighbour            (saturates: ties)
    uncertainty   = -similarity

``radius``: 0.2 m indoor and 1.5 m outdoor in the original; default 0.2 m here [ours: the
synthetic scenes are room-sized]. ``feature_space``: cosine of the z-scored features the MLP sees
("normalized", default [ours]) or of the raw backbone output ("raw"); a random frozen backbone's
raw features are post-ReLU averages, so their cosines all sit near 1 and z-scoring is needed.

The feature bank (raw training features, N x F) and the training camera centres (N x 3) are
buffers, so they travel in the checkpoint; ``bank_size`` is an init argument so that a checkpoint
can be rebuilt with the right shapes.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.nn import functional as F

from reloc.config import ModelConfig, TrainConfig
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.registry import register_method
from reloc.regressor import PoseRegressor
from reloc.runtime import extract_features

__all__ = ["HRAPRRegressor", "HRAPRMethod", "FEATURE_SPACES"]

FEATURE_SPACES = ("normalized", "raw")


class HRAPRRegressor(PoseRegressor):
    kind = "hrapr"

    def __init__(
        self,
        config: ModelConfig | None = None,
        radius: float = 0.2,
        feature_space: str = "normalized",
        bank_size: int = 0,
    ) -> None:
        super().__init__(config)
        if not radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {radius}")
        if feature_space not in FEATURE_SPACES:
            raise ValueError(f"unknown feature_space {feature_space!r}; choose one of {list(FEATURE_SPACES)}")
        self.radius = float(radius)
        self.feature_space = feature_space
        self.register_buffer("bank_features", torch.zeros(bank_size, self.feature_dim))
        self.register_buffer("bank_positions", torch.zeros(bank_size, 3))
        self._update_init_kwargs()

    def _update_init_kwargs(self) -> None:
        self.init_kwargs = {
            "radius": self.radius,
            "feature_space": self.feature_space,
            "bank_size": int(self.bank_features.shape[0]),
        }

    def set_radius(self, radius: float) -> None:
        if not radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {radius}")
        self.radius = float(radius)
        self._update_init_kwargs()

    @torch.no_grad()
    def build_bank(self, raw_features: torch.Tensor, world_from_cam: torch.Tensor) -> None:
        """Store the training images' raw backbone features (N, F) and camera centres of (N, 4, 4) poses."""
        if raw_features.dim() != 2 or raw_features.shape[1] != self.feature_dim:
            raise ValueError(f"raw_features must have shape (N, {self.feature_dim}), got {tuple(raw_features.shape)}")
        if world_from_cam.shape != (raw_features.shape[0], 4, 4):
            raise ValueError(
                f"world_from_cam must have shape ({raw_features.shape[0]}, 4, 4), got {tuple(world_from_cam.shape)}"
            )
        if not (torch.isfinite(raw_features).all() and torch.isfinite(world_from_cam).all()):
            raise ValueError("the feature bank contains NaN or inf")
        self.bank_features = raw_features.detach().to(self.device, torch.float32).clone()
        self.bank_positions = world_from_cam[:, :3, 3].detach().to(self.device, torch.float32).clone()
        self._update_init_kwargs()

    def _unit(self, raw: torch.Tensor) -> torch.Tensor:
        f = self.normalize_features(raw) if self.feature_space == "normalized" else raw
        return F.normalize(f, dim=-1)

    @torch.no_grad()
    def similarity(
        self, raw_features: torch.Tensor, predicted_world_from_cam: torch.Tensor, chunk: int = 4096
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Max cosine similarity to the bank frames within ``radius`` of the predicted camera centre.

        raw_features: (B, F) raw backbone features, predicted_world_from_cam: (B, 4, 4)
        -> (similarity (B,) in [-1, 1], -1 where there is no neighbour; neighbour count (B,)).
        """
        if self.bank_features.shape[0] == 0:
            raise RuntimeError("the HR-APR feature bank is empty: call build_bank(training features, poses)")
        q = self._unit(raw_features.to(self.device, torch.float32))  # (B, F)
        c_hat = predicted_world_from_cam[:, :3, 3].to(self.device, torch.float32)  # (B, 3)
        best = torch.full((q.shape[0],), -torch.inf, device=self.device)
        count = torch.zeros(q.shape[0], dtype=torch.long, device=self.device)
        for j0 in range(0, self.bank_features.shape[0], chunk):
            bank = self._unit(self.bank_features[j0 : j0 + chunk])
            near = torch.cdist(c_hat, self.bank_positions[j0 : j0 + chunk]) <= self.radius  # (B, n)
            cos = (q @ bank.T).clamp(-1.0, 1.0)
            best = torch.maximum(best, torch.where(near, cos, torch.full_like(cos, -torch.inf)).max(1).values)
            count += near.sum(1)
        return torch.where(count > 0, best, torch.full_like(best, -1.0)), count

    @torch.no_grad()
    def predict_with_uncertainty(self, images: Any = None, *, raw_features: torch.Tensor | None = None):
        """-> (pose (B, 4, 4), uncertainty = -similarity (B,), similarity (B,), neighbour count (B,))."""
        if raw_features is None:
            if images is None:
                raise ValueError("pass images or raw_features=")
            raw_features = self.raw_features(images)
        elif raw_features.dim() != 2 or raw_features.shape[1] != self.feature_dim:
            raise ValueError(f"raw_features must have shape (B, {self.feature_dim}), got {tuple(raw_features.shape)}")
        raw_features = raw_features.to(self.device)
        pose = self.predict_poses(features=self.normalize_features(raw_features))
        sim, count = self.similarity(raw_features, pose)
        return pose, -sim, sim, count


@register_method
class HRAPRMethod(UncertaintyMethod):
    """HR-APR: the deterministic regressor's pose; uncertainty = -(max cosine similarity of the query's
    feature to the training frames within ``radius`` metres of the predicted position), 1 (= -(-1), the
    minimum similarity) when there is none. ``radius`` / ``feature_space``: None on load keeps the
    checkpoint's."""

    name = "hrapr"
    model_class = HRAPRRegressor
    benchmark_options = {"radius": 0.3}  # the synthetic scenes; the real-data benchmark sets its kind's

    def __init__(
        self, *, radius: float | None = 0.2, feature_space: str | None = "normalized", batch_size: int = 64
    ) -> None:
        super().__init__(batch_size=batch_size)
        if radius is not None and not radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {radius}")
        if feature_space is not None and feature_space not in FEATURE_SPACES:
            raise ValueError(f"unknown feature_space {feature_space!r}; choose one of {list(FEATURE_SPACES)}")
        self.radius, self.feature_space = radius, feature_space

    def model_config(self, model_cfg: ModelConfig) -> ModelConfig:
        return model_cfg.replace(dropout=0.0)

    def model_kwargs(self) -> dict[str, Any]:
        return {"radius": self.radius or 0.2, "feature_space": self.feature_space or "normalized"}

    def _attach(self) -> None:
        if self.radius is not None:
            self.model.set_radius(self.radius)
        if self.feature_space is not None:
            self.model.feature_space = self.feature_space
            self.model._update_init_kwargs()

    def _after_fit(
        self, images: Any, poses: torch.Tensor, raw_features, train_cfg: TrainConfig, progress: bool
    ) -> None:
        # the feature bank: the final backbone's features of the training images
        model = self.model
        bank = raw_features if raw_features is not None else extract_features(model, images, self.batch_size, progress)
        model.build_bank(bank, poses)

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        pose, u, sim, count = self.model.predict_with_uncertainty(images, raw_features=raw_features)
        return Prediction(pose, u, None, {"similarity": sim, "neighbours": count})
