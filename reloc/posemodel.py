"""``PoseModel``: what every pose model of the package shares (the CVAE and the baseline regressors).

    image (B, H, W, 3) uint8 | (B, 3, H, W) float -> preprocess (resize shorter edge, centre crop)
        -> backbone -> raw feature (B, F) -> z-score with training statistics -> feature (B, F)
    pose (B, 4, 4) world_from_cam <-> 9-d vector: normalised translation (docs/method.md §2) + 6-d rotation

A subclass builds its networks in ``__init__`` after ``super().__init__(config)`` and writes the
training hooks that :func:`reloc.training.train_model` calls (template method):

* ``training_loss(features, world_from_cam, generator, iteration, cfg) -> (loss, record)``;
* ``training_diagnostics(features, world_from_cam, generator) -> dict`` (logged every ``log_every``);
* ``reset_output_bias(bias9)``: start decoded poses at the training mean (called by ``fit_data_stats``);
* optionally ``training_features`` / ``training_input`` (RVL's pixel dropout) and ``on_training_end``.

``kind`` names the registered method whose model this is (``reloc.registry``); ``init_kwargs`` holds
the extra constructor arguments a checkpoint needs to rebuild the model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from reloc.backbones import block_for_inference, build_backbone, fuse_for_inference
from reloc.checkpoint import save_checkpoint
from reloc.config import ModelConfig, TrainConfig
from reloc.geometry import check_world_from_cam, make_pose, matrix_to_rotation_6d, rotation_6d_to_matrix
from reloc.normalization import TranslationNormalizer
from reloc.runtime import extract_features, to_device

__all__ = ["PoseModel", "prepare_images", "check_images", "resize_shorter_edge", "resized_size"]


def check_images(images: Any, name: str = "images") -> int:
    """Validate an image batch (uint8 (N, H, W, 3) or float (N, 3, H, W)). -> N."""
    if not isinstance(images, (np.ndarray, torch.Tensor)):
        raise TypeError(f"{name} must be a numpy array or torch tensor, got {type(images).__name__}")
    if images.ndim != 4 or not (images.shape[-1] == 3 or images.shape[1] == 3):
        raise ValueError(f"{name} must be uint8 (N, H, W, 3) or float (N, 3, H, W), got shape {tuple(images.shape)}")
    if len(images) == 0:
        raise ValueError(f"got 0 {name}")
    return len(images)


def resized_size(height: int, width: int, shorter: int) -> tuple[int, int]:
    """(H', W') of an (H, W) image whose shorter edge is scaled to ``shorter``, the aspect ratio kept
    (rounded; an image whose shorter edge is already ``shorter`` keeps its size)."""
    s = shorter / min(height, width)
    return max(shorter, round(height * s)), max(shorter, round(width * s))


def resize_shorter_edge(x: torch.Tensor, shorter: int) -> torch.Tensor:
    """float (B, C, H, W) -> (B, C, H', W') with (H', W') = :func:`resized_size`: bilinear, antialiased
    (docs/method.md §6, the training and the test-time pipelines); returned as is when it already fits."""
    h, w = x.shape[-2:]
    if min(h, w) == shorter:
        return x
    return F.interpolate(x, size=resized_size(h, w, shorter), mode="bilinear", align_corners=False, antialias=True)


def prepare_images(images: Any, image_size: int, resize_shorter: int, device: torch.device) -> torch.Tensor:
    """uint8 (B, H, W, 3) or float (B, 3, H, W) in [0, 1] -> float32 (B, 3, S, S) on ``device``.

    Resizes so the shorter edge is ``resize_shorter`` (if it is not already) and centre-crops to
    ``image_size`` (docs/method.md §6, test-time pipeline).
    """
    if isinstance(images, np.ndarray):
        images = torch.from_numpy(np.ascontiguousarray(images))
    if not isinstance(images, torch.Tensor):
        raise TypeError(f"images must be a numpy array or torch tensor, got {type(images).__name__}")
    if images.dtype == torch.uint8:
        if images.dim() == 3:
            images = images[None]
        if images.dim() != 4 or images.shape[-1] != 3:
            raise ValueError(f"uint8 images must have shape (B, H, W, 3), got {tuple(images.shape)}")
        x = to_device(images, device).permute(0, 3, 1, 2).float() / 255.0
    elif images.is_floating_point():
        if images.dim() == 3:
            images = images[None]
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"float images must have shape (B, 3, H, W) in [0, 1], got {tuple(images.shape)}")
        x = to_device(images, device).to(torch.float32)
        if not torch.isfinite(x).all():
            raise ValueError("images contain NaN or inf")
    else:
        raise TypeError(f"images must be uint8 or floating point, got dtype {images.dtype}")
    x = resize_shorter_edge(x, resize_shorter)
    h, w = x.shape[-2:]
    if (h, w) != (image_size, image_size):
        top, left = (h - image_size) // 2, (w - image_size) // 2
        x = x[..., top : top + image_size, left : left + image_size]
    return x


class PoseModel(nn.Module):
    """Backbone, feature z-scoring, translation normalisation and the 9-d pose parametrisation."""

    kind: ClassVar[str] = ""
    accepts_raw_features: ClassVar[bool] = True  # False: training needs images (RVL drops input pixels)

    def __init__(self, config: ModelConfig | None = None, *, backbone: nn.Module | None = None) -> None:
        """``backbone``: share an existing (frozen) backbone module instead of building one (ensembles)."""
        super().__init__()
        self.config = config = config or ModelConfig()
        self.init_kwargs: dict[str, Any] = {}
        if backbone is not None and not config.freeze_backbone:
            raise ValueError("only a frozen backbone can be shared between models")
        self.backbone = backbone or build_backbone(
            config.backbone, pretrained=config.pretrained, seed=config.backbone_seed
        )
        self.backbone.to(memory_format=torch.channels_last)  # ~15 % faster convolutions on CPU
        self.feature_dim = feat_dim = self.backbone.feature_dim
        if config.freeze_backbone:
            for p in self.backbone.parameters():
                p.requires_grad_(False)
            self.backbone.eval()
        elif config.trainable_backbone_stages:
            stages = self.backbone.stages()
            k = config.trainable_backbone_stages
            if k > len(stages):
                raise ValueError(f"trainable_backbone_stages={k}, but {config.backbone} has {len(stages)} stages")
            self._frozen_stages = list(stages[: len(stages) - k])  # a plain list: the modules live in the backbone
            for stage in self._frozen_stages:
                for p in stage.parameters():
                    p.requires_grad_(False)
        self.register_buffer("feature_mean", torch.zeros(feat_dim))
        self.register_buffer("feature_std", torch.ones(feat_dim))
        self.normalizer = TranslationNormalizer()
        self.backbone_fused = False

    # ------------------------------------------------------------------------------------------
    # state

    @property
    def device(self) -> torch.device:
        return self.feature_mean.device

    def train(self, mode: bool = True) -> PoseModel:
        super().train(mode)
        if self.config.freeze_backbone:
            self.backbone.eval()  # a frozen backbone keeps its BatchNorm statistics
        elif self.config.trainable_backbone_stages:
            for stage in self._frozen_stages:
                stage.eval()  # so do its frozen stages
        return self

    @torch.no_grad()
    def fuse_backbone(self, block: bool | None = None) -> None:
        """Swap the frozen backbone for its inference twin: BatchNorm folded into the convolutions, "same"
        padding without a padded copy (:func:`reloc.backbones.fuse_for_inference`; public ops only) and, with
        ``block`` (default: on a CPU), its
        high-resolution layers run in blocks of images (:func:`reloc.backbones.block_for_inference`). The
        same features up to float rounding, checked on seeded probe images. For inference: the model can
        no longer be trained or saved."""
        if not self.config.freeze_backbone:
            raise ValueError("only a frozen backbone can be fused (a trainable one keeps its BatchNorm layers)")
        if self.backbone_fused:
            return
        g = torch.Generator().manual_seed(0)
        S = self.config.image_size
        probe = torch.rand(2, 3, S, S, generator=g).to(self.device).contiguous(memory_format=torch.channels_last)
        fused = fuse_for_inference(self.backbone.eval(), probe)
        if block is None:
            block = self.device.type == "cpu"  # a GPU wants the whole batch in each kernel
        if block:
            fused = block_for_inference(fused, probe)
        self.backbone = fused
        self.backbone_fused = True

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write a checkpoint (weights, config, normalisation, format version) atomically."""
        return save_checkpoint(self, path, meta=meta)

    # ------------------------------------------------------------------------------------------
    # data statistics (fitted once on the training set)

    @torch.no_grad()
    def fit_data_stats(self, world_from_cam: torch.Tensor, raw_features: torch.Tensor | None = None) -> None:
        """Fit translation normalisation (and feature z-scoring) on training data; init the output bias.

        world_from_cam: (N, 4, 4) training poses; raw_features: (N, F) backbone outputs.
        """
        poses = check_world_from_cam(world_from_cam, "training world_from_cam", min_count=1)
        norm = TranslationNormalizer.fit(poses.detach().cpu().float())
        self.normalizer.low.copy_(norm.low)
        self.normalizer.scale.copy_(norm.scale)
        if raw_features is not None and self.config.feature_norm:
            rf = raw_features.detach().float()
            self.feature_mean.copy_(rf.mean(0).to(self.device))
            self.feature_std.copy_(rf.std(0).clamp_min(1e-6).to(self.device))
        # output bias: the mean normalised translation and the chordal mean rotation
        wfc = poses.detach().to(self.device, torch.float32)
        t_mean = self.normalizer.normalize(wfc[:, :3, 3]).mean(0)
        if self.config.bounded_translation:
            t_mean = torch.logit(t_mean.clamp(1e-3, 1 - 1e-3))
        U, _, Vh = torch.linalg.svd(wfc[:, :3, :3].mean(0))
        d = torch.linalg.det(U @ Vh).sign().item()
        R_mean = U @ torch.diag(torch.tensor([1.0, 1.0, d], device=self.device)) @ Vh
        self.reset_output_bias(torch.cat([t_mean, matrix_to_rotation_6d(R_mean)]))

    def reset_output_bias(self, bias9: torch.Tensor) -> None:
        """Set the bias (9,) of the layer that outputs the 9-d pose vector."""
        raise NotImplementedError

    # ------------------------------------------------------------------------------------------
    # features

    def preprocess(self, images: Any) -> torch.Tensor:
        return prepare_images(images, self.config.image_size, self.config.resize_shorter, self.device)

    def raw_features(self, images: Any, batch_size: int | None = None) -> torch.Tensor:
        """Backbone output (B, F) without z-scoring; gradients flow only for a trainable backbone."""
        if batch_size is None:
            x = self.preprocess(images).contiguous(memory_format=torch.channels_last)
            with torch.set_grad_enabled(torch.is_grad_enabled() and not self.config.freeze_backbone):
                return self.backbone(x)
        return torch.cat([self.raw_features(images[i : i + batch_size]) for i in range(0, len(images), batch_size)])

    def normalize_features(self, raw: torch.Tensor) -> torch.Tensor:
        return (raw - self.feature_mean) / self.feature_std

    def features(self, images: Any, batch_size: int | None = None) -> torch.Tensor:
        """Image -> normalised feature (B, F), the conditioning input of the pose networks."""
        return self.normalize_features(self.raw_features(images, batch_size))

    def resolve_features(self, images: Any, features: torch.Tensor | None) -> torch.Tensor:
        """Normalised features (B, F) from ``features=`` (checked) or from ``images``."""
        if features is None:
            if images is None:
                raise ValueError("pass images or features=")
            return self.features(images)
        if not isinstance(features, torch.Tensor) or features.dim() != 2 or features.shape[-1] != self.feature_dim:
            shape = tuple(features.shape) if isinstance(features, torch.Tensor) else type(features).__name__
            raise ValueError(f"features must have shape (B, {self.feature_dim}), got {shape}")
        return features.to(self.device)

    # ------------------------------------------------------------------------------------------
    # pose parametrisation

    def pose_to_input(self, world_from_cam: torch.Tensor) -> torch.Tensor:
        """(..., 4, 4) -> (..., 9): normalised translation and 6-d rotation."""
        t = self.normalizer.normalize(world_from_cam[..., :3, 3])
        return torch.cat([t, matrix_to_rotation_6d(world_from_cam[..., :3, :3])], dim=-1)

    def output_to_pose(self, out: torch.Tensor) -> torch.Tensor:
        """Network output (..., 9) -> world_from_cam (..., 4, 4)."""
        t_norm = out[..., :3]
        if self.config.bounded_translation:
            t_norm = torch.sigmoid(t_norm)
        return make_pose(rotation_6d_to_matrix(out[..., 3:]), self.normalizer.denormalize(t_norm))

    # ------------------------------------------------------------------------------------------
    # training hooks (reloc.training.train_model)

    def training_features(
        self, images: Any, generator: torch.Generator | None, *, copies: int | None = None, progress: bool = False
    ) -> torch.Tensor:
        """Raw backbone features of the training images, ``(K, N, F)``: K = 1 copy here (RVL: K
        pixel-dropped copies). Computed once when features are cached."""
        return extract_features(self, images, progress=progress)[None]

    def training_input(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """Preprocessed (and augmented) training images (B, 3, S, S) before the backbone (identity here)."""
        return x

    def training_loss(
        self,
        features: torch.Tensor,
        world_from_cam: torch.Tensor,
        generator: torch.Generator,
        iteration: int,
        cfg: TrainConfig,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """-> (scalar loss to minimise, {name: scalar tensor} logged with the history)."""
        raise NotImplementedError

    def forward(
        self,
        inputs: torch.Tensor,
        world_from_cam: torch.Tensor,
        generator: torch.Generator,
        iteration: int,
        cfg: TrainConfig,
        *,
        features: bool,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """One training step's loss (what DistributedDataParallel wraps): ``inputs`` are normalised features
        (``features=True``) or preprocessed images (B, 3, S, S) that go through the backbone first."""
        if not features:
            inputs = self.normalize_features(self.backbone(inputs.contiguous(memory_format=torch.channels_last)))
        return self.training_loss(inputs, world_from_cam, generator, iteration, cfg)

    def training_diagnostics(
        self, features: torch.Tensor, world_from_cam: torch.Tensor, generator: torch.Generator
    ) -> dict[str, Any]:
        """Diagnostics on a fixed subset of training pairs (model in eval mode). -> JSON-able dict."""
        return {}

    def on_training_end(self, result: Any) -> None:
        """Hook after the last iteration (``result``: :class:`reloc.training.TrainResult`)."""
