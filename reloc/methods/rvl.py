"""RVL (Huang et al., ICCV 2019): dropout on the input pixels, on the shared regressor (docs/method.md §7).

Each pixel of the preprocessed crop (all three channels together) is set to 0 (black) with probability
``pixel_dropout``, uniformly over the image (the paper's driving-scene prior, which concentrates dropout
on likely-dynamic regions, is not used) and without the 1/(1-p) rescaling of feature dropout [ours:
keeps the input in the image range]. Default rate 0.1 [ours; the paper tunes a prior map, which has
no counterpart here].

* Training: with the pixel dropout on, as RVL does. With a trainable backbone (or uncached features)
  every iteration draws fresh masks. With a frozen backbone and cached features, ``train_masks``
  independent masks per training image are drawn once and their features cached (N * train_masks
  backbone passes) [ours: the frozen-backbone version of "fresh masks"].
* Test: T passes (default: ``n_samples``), **each through the backbone** (inherently ~T times the
  cost of one prediction), chunked to ``chunk`` backbone rows; mean pose and uncertainty as for BPN
  (:func:`reloc.methods.passes.pass_uncertainty`). It needs images: a feature cannot be dropped.
"""

from __future__ import annotations

from typing import Any

import torch
from tqdm.auto import tqdm

from reloc.config import ModelConfig
from reloc.methods.base import Prediction
from reloc.methods.bpn import PassMethod
from reloc.registry import register_method
from reloc.regressor import PoseRegressor
from reloc.rng import Generators, rand

__all__ = ["RVLRegressor", "RVLMethod"]


class RVLRegressor(PoseRegressor):
    """The deterministic regressor trained and tested with dropout on its input pixels."""

    kind = "rvl"
    accepts_raw_features = False

    def __init__(self, config: ModelConfig | None = None, pixel_dropout: float = 0.1, train_masks: int = 8) -> None:
        super().__init__(config)
        if not 0.0 < pixel_dropout < 1.0:
            raise ValueError(f"pixel_dropout must be in (0, 1), got {pixel_dropout}")
        if train_masks < 1:
            raise ValueError(f"train_masks must be >= 1, got {train_masks}")
        self.pixel_dropout = float(pixel_dropout)
        self.train_masks = int(train_masks)
        self.init_kwargs = {"pixel_dropout": self.pixel_dropout, "train_masks": self.train_masks}

    def drop_pixels(self, x: torch.Tensor, generator: Generators = None) -> torch.Tensor:
        """x: (B, 3, S, S) in [0, 1] -> the same with each pixel zeroed with probability p."""
        keep = rand((x.shape[0], 1, *x.shape[-2:]), like=x, generator=generator) >= self.pixel_dropout
        return x * keep.to(x.dtype)

    def dropped_raw_features(
        self, images: Any, passes: int = 1, *, generator: torch.Generator | None = None, chunk: int = 256
    ) -> torch.Tensor:
        """Backbone features of ``passes`` independently pixel-dropped copies of each image: -> (B, T, F).
        Rows are ordered image-major and pushed through the backbone ``chunk`` at a time."""
        if passes < 1 or chunk < 1:
            raise ValueError(f"passes and chunk must be >= 1, got {passes}, {chunk}")
        x = self.preprocess(images)  # (B, 3, S, S), once
        B = x.shape[0]
        rows = torch.arange(B * passes, device=x.device) // passes  # image of each (b, t) row
        out = []
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.config.freeze_backbone):
            for r0 in range(0, B * passes, chunk):
                xr = self.drop_pixels(x[rows[r0 : r0 + chunk]], generator)
                out.append(self.backbone(xr.contiguous(memory_format=torch.channels_last)))
        return torch.cat(out).reshape(B, passes, -1)

    # training hooks: pixel-dropped inputs

    @torch.no_grad()
    def training_features(self, images: Any, generator, *, copies: int | None = None, progress: bool = False):
        """``copies`` (default ``train_masks``) pixel-dropped feature copies of every image: (K, N, F)."""
        k = copies or self.train_masks
        out = [
            self.dropped_raw_features(images[i : i + 64], k, generator=generator)
            for i in tqdm(range(0, len(images), 64), desc="masked features", disable=not progress, leave=False)
        ]
        return torch.cat(out).transpose(0, 1).contiguous()

    def training_input(self, x: torch.Tensor, generator) -> torch.Tensor:
        return self.drop_pixels(x, generator)

    @torch.no_grad()
    def sample_passes(
        self, images: Any = None, passes: int = 100, *, generator: Generators = None, chunk: int = 256
    ) -> torch.Tensor:
        """T passes, each with its own pixel mask through the backbone and the MLP: -> (B, T, 4, 4)."""
        if images is None:
            raise ValueError("RVL drops input pixels: it needs images, not precomputed features")
        if generator is None or isinstance(generator, torch.Generator):
            raw = self.dropped_raw_features(images, passes, generator=generator, chunk=chunk)
        else:  # one generator per image
            raw = torch.cat(
                [
                    self.dropped_raw_features(images[b : b + 1], passes, generator=g, chunk=chunk)
                    for b, g in enumerate(generator)
                ]
            )
        return self.decode_pose(self.normalize_features(raw), self._no_dropout())


@register_method
class RVLMethod(PassMethod):
    """RVL: uniform dropout on the input pixels (rate ``pixel_dropout``), in training and at test time."""

    name = "rvl"
    model_class = RVLRegressor
    accepts_features = False
    benchmark_options = {"passes": 8, "train_masks": 4}  # T backbone passes per image: CPU-sized

    def __init__(
        self,
        *,
        pixel_dropout: float = 0.1,
        train_masks: int = 8,
        passes: int | None = None,
        uncertainty: str = "nll",
        ridge: float = 1e-6,
        chunk: int = 256,
        batch_size: int = 64,
    ) -> None:
        super().__init__(passes=passes, uncertainty=uncertainty, ridge=ridge, batch_size=batch_size)
        if not 0.0 < pixel_dropout < 1.0:
            raise ValueError(f"pixel_dropout must be in (0, 1), got {pixel_dropout}")
        if train_masks < 1 or chunk < 1:
            raise ValueError(f"train_masks and chunk must be >= 1, got {train_masks}, {chunk}")
        self.pixel_dropout, self.train_masks, self.chunk = pixel_dropout, train_masks, chunk

    def model_config(self, model_cfg: ModelConfig) -> ModelConfig:
        return model_cfg.replace(dropout=0.0)

    def model_kwargs(self) -> dict[str, Any]:
        return {"pixel_dropout": self.pixel_dropout, "train_masks": self.train_masks}

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        passes = self.model.sample_passes(images, self._n_passes(n_samples), generator=generator, chunk=self.chunk)
        return self._from_passes(passes)
