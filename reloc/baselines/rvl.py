"""RVL (Huang et al., ICCV 2019): dropout on the input pixels, on the shared regressor (METHOD.md §7).

Each pixel of the preprocessed crop (all three channels together) is set to 0 (black) with
probability ``pixel_dropout``, uniformly over the image (the paper's driving-scene prior, which
concentrates dropout on likely-dynamic regions, is not used) and without the 1/(1-p) rescaling of
feature dropout [ours: keeps the input in the image range]. Default rate 0.1 [ours; the paper
tunes a prior map, which has no counterpart here].

* Training: with the pixel dropout on, as RVL does. With a trainable backbone (or uncached
  features) every iteration draws fresh masks. With a frozen backbone and cached features,
  ``train_masks`` independent masks per training image are drawn once and their features cached
  (N * train_masks backbone passes) [ours: the frozen-backbone version of "fresh masks"].
* Test: T passes (default 100), **each through the backbone** (inherently ~T times the cost of one
  prediction), chunked to ``chunk`` backbone rows; mean pose and uncertainty as for BPN
  (:func:`reloc.baselines.passes.pass_uncertainty`). It needs images: a feature cannot be dropped.
"""

from __future__ import annotations

from typing import Any

import torch

from reloc.baselines.passes import pass_uncertainty
from reloc.baselines.regressor import PoseRegressor, uniform
from reloc.config import ModelConfig

__all__ = ["RVLRegressor"]


class RVLRegressor(PoseRegressor):
    kind = "rvl"

    def __init__(self, config: ModelConfig | None = None, pixel_dropout: float = 0.1, train_masks: int = 8) -> None:
        super().__init__(config)
        if not 0.0 < pixel_dropout < 1.0:
            raise ValueError(f"pixel_dropout must be in (0, 1), got {pixel_dropout}")
        if train_masks < 1:
            raise ValueError(f"train_masks must be >= 1, got {train_masks}")
        self.pixel_dropout = float(pixel_dropout)
        self.train_masks = int(train_masks)
        self.init_kwargs = {"pixel_dropout": self.pixel_dropout, "train_masks": self.train_masks}

    def drop_pixels(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """x: (B, 3, S, S) in [0, 1] -> the same with each pixel zeroed with probability p."""
        keep = uniform((x.shape[0], 1, *x.shape[-2:]), like=x, generator=generator) >= self.pixel_dropout
        return x * keep.to(x.dtype)

    def dropped_raw_features(
        self, images: Any, passes: int = 1, *, generator: torch.Generator | None = None, chunk: int = 256
    ) -> torch.Tensor:
        """Backbone features of ``passes`` independently pixel-dropped copies of each image: -> (B, T, F).

        Rows are ordered image-major and pushed through the backbone ``chunk`` at a time.
        """
        if passes < 1 or chunk < 1:
            raise ValueError(f"passes and chunk must be >= 1, got {passes}, {chunk}")
        x = self.preprocess(images)  # (B, 3, S, S), once
        B = x.shape[0]
        rows = torch.arange(B * passes, device=x.device) // passes  # image of each (b, t) row
        out = []
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.config.freeze_backbone):
            for r0 in range(0, B * passes, chunk):
                xr = self.drop_pixels(x[rows[r0 : r0 + chunk]], generator)
                out.append(self.backbone(xr))
        return torch.cat(out).reshape(B, passes, -1)

    @torch.no_grad()
    def sample_passes(
        self,
        images: Any = None,
        passes: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        chunk: int = 256,
        **_: Any,
    ) -> torch.Tensor:
        """T passes, each with its own pixel mask through the backbone and the MLP: -> (B, T, 4, 4)."""
        if features is not None or images is None:
            raise ValueError("RVL drops input pixels: it needs images, not precomputed features")
        raw = self.dropped_raw_features(images, passes, generator=generator, chunk=chunk)
        return self.head(self.normalize_features(raw), self._no_dropout())

    @torch.no_grad()
    def predict_with_uncertainty(
        self,
        images: Any,
        passes: int = 100,
        *,
        generator: torch.Generator | None = None,
        uncertainty: str = "nll",
        ridge: float = 1e-6,
        chunk: int = 256,
    ):
        """-> (mean pose (B, 4, 4), uncertainty (B,), passes (B, T, 4, 4))."""
        samples = self.sample_passes(images, passes, generator=generator, chunk=chunk)
        u, mean = pass_uncertainty(samples, uncertainty, ridge)
        return mean, u, samples
