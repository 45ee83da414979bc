"""One interface over the CVAE and the baselines (METHOD.md §5, §7): fit, predict, save, load.

    method = make_method("bpn")                       # or UNCERTAINTY_METHODS["bpn"]()
    method.fit(images, world_from_cam, train_cfg=preset.train, model_cfg=preset.model)
    pred = method.predict(test_images, n_samples=100, generator=torch.Generator().manual_seed(0))
    pred.point        # (B, 4, 4) world_from_cam
    pred.samples      # (B, S, 4, 4) or None
    pred.uncertainty  # (B,), higher = less certain
    method.save("bpn.pt"); method = load_method("bpn.pt")

| name    | point estimate              | samples                       | uncertainty                               |
|---------|-----------------------------|-------------------------------|-------------------------------------------|
| "cvae"  | medoid of the samples       | decoder samples, z ~ N(0, I)  | -epistemic score (N, M importance samples) |
| "bpn"   | mean of the dropout passes  | the passes (MLP dropout)      | NLL of the mean under the passes (or variance) |
| "rvl"   | mean of the dropout passes  | the passes (pixel dropout)    | same as BPN                               |
| "hrapr" | the regressor's prediction  | None                          | -max cosine to training frames near the pose |

``n_samples`` is the number of samples per image: the CVAE's decoder samples, BPN's and RVL's
stochastic passes (unless the method's ``passes`` option overrides it); HR-APR ignores it.

Frozen-backbone methods that allow it (CVAE, BPN, HR-APR; ``accepts_features``) take precomputed
raw backbone features (``raw_features=``, from :meth:`UncertaintyMethod.raw_features`) so that an
evaluator computes them once per dataset; RVL drops input pixels and needs images. All randomness
comes from the explicit ``torch.Generator`` (same seed -> identical outputs); ``generator=None``
uses torch's global generator.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from reloc.config import ModelConfig, TrainConfig
from reloc.train import TrainResult, extract_features

logger = logging.getLogger(__name__)

__all__ = [
    "Prediction",
    "UncertaintyMethod",
    "CVAEMethod",
    "BPNMethod",
    "RVLMethod",
    "HRAPRMethod",
    "UNCERTAINTY_METHODS",
    "get_method",
    "make_method",
    "load_method",
]


# ----------------------------------------------------------------------------------------------
# predictions


@dataclass
class Prediction:
    """Output of :meth:`UncertaintyMethod.predict` for B images.

    point: (B, 4, 4) world_from_cam; uncertainty: (B,), higher = less certain;
    samples: (B, S, 4, 4) or None (deterministic methods); extras: method-specific (B, ...) tensors
    (CVAE "score", HR-APR "similarity" and "neighbours").
    """

    point: torch.Tensor
    uncertainty: torch.Tensor
    samples: torch.Tensor | None = None
    extras: dict[str, torch.Tensor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.point.dim() != 3 or self.point.shape[-2:] != (4, 4):
            raise ValueError(f"point must have shape (B, 4, 4), got {tuple(self.point.shape)}")
        B = self.point.shape[0]
        if self.uncertainty.shape != (B,):
            raise ValueError(f"uncertainty must have shape ({B},), got {tuple(self.uncertainty.shape)}")
        if self.samples is not None and (
            self.samples.dim() != 4 or self.samples.shape[0] != B or self.samples.shape[-2:] != (4, 4)
        ):
            raise ValueError(f"samples must have shape ({B}, S, 4, 4), got {tuple(self.samples.shape)}")

    def __len__(self) -> int:
        return self.point.shape[0]

    @classmethod
    def cat(cls, parts: list[Prediction]) -> Prediction:
        """Concatenate the predictions of consecutive batches."""
        if not parts:
            raise ValueError("nothing to concatenate")
        samples = None if parts[0].samples is None else torch.cat([p.samples for p in parts])
        extras = {k: torch.cat([p.extras[k] for p in parts]) for k in parts[0].extras}
        return cls(torch.cat([p.point for p in parts]), torch.cat([p.uncertainty for p in parts]), samples, extras)

    def cpu(self) -> Prediction:
        return Prediction(
            self.point.cpu(),
            self.uncertainty.cpu(),
            None if self.samples is None else self.samples.cpu(),
            {k: v.cpu() for k, v in self.extras.items()},
        )


# ----------------------------------------------------------------------------------------------
# input checks


def _as_poses(world_from_cam: Any, n: int | None = None) -> torch.Tensor:
    poses = torch.as_tensor(
        np.asarray(world_from_cam) if not isinstance(world_from_cam, torch.Tensor) else world_from_cam
    )
    if poses.dim() != 3 or poses.shape[-2:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {tuple(poses.shape)}")
    if n is not None and poses.shape[0] != n:
        raise ValueError(f"got {poses.shape[0]} poses for {n} images")
    if poses.shape[0] < 2:
        raise ValueError(f"need at least 2 training poses, got {poses.shape[0]}")
    if not torch.isfinite(poses).all():
        bad = (~torch.isfinite(poses)).flatten(1).any(1).nonzero().flatten()[:5].tolist()
        raise ValueError(f"world_from_cam contains NaN or inf (frames {bad}...)")
    poses = poses.to(torch.float32)
    R = poses[:, :3, :3]
    err = (R.transpose(-1, -2) @ R - torch.eye(3)).abs().amax((-1, -2))
    if bool((err > 1e-3).any()) or bool((torch.linalg.det(R) < 0).any()):
        raise ValueError("world_from_cam rotations must be proper rotation matrices (R^T R = I, det R = +1)")
    return poses


def _check_images(images: Any) -> int:
    if not isinstance(images, (np.ndarray, torch.Tensor)):
        raise TypeError(f"images must be a numpy array or torch tensor, got {type(images).__name__}")
    if images.ndim != 4 or not (images.shape[-1] == 3 or images.shape[1] == 3):
        raise ValueError(f"images must be uint8 (N, H, W, 3) or float (N, 3, H, W), got shape {tuple(images.shape)}")
    if len(images) == 0:
        raise ValueError("got 0 images")
    return len(images)


# ----------------------------------------------------------------------------------------------
# the interface


class UncertaintyMethod:
    """Base class: subclasses write ``_build``, ``_train`` and ``_predict_batch`` (template method).

    Options (constructor keywords) are JSON-able and stored in the checkpoint's meta, so that
    :func:`load_method` restores them; keywords given to ``load`` override the stored ones.
    """

    name: ClassVar[str]
    model_kind: ClassVar[str]
    accepts_features: ClassVar[bool] = True  # predict(raw_features=...) with a frozen backbone

    def __init__(self, *, batch_size: int = 64) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.batch_size = batch_size
        self.model: nn.Module | None = None

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({opts}{', fitted' if self.model is not None else ''})"

    # -- options ---------------------------------------------------------------------------------

    def options(self) -> dict[str, Any]:
        """The constructor keywords of this instance (JSON-able)."""
        return {"batch_size": self.batch_size}

    # -- training --------------------------------------------------------------------------------

    def fit(
        self,
        images: Any,
        world_from_cam: Any,
        *,
        raw_features: torch.Tensor | None = None,
        train_cfg: TrainConfig | None = None,
        model_cfg: ModelConfig | None = None,
        progress: bool = False,
        device: str | torch.device | None = None,
    ) -> TrainResult:
        """Build a fresh model from ``model_cfg`` and train it on (image, pose) pairs.

        images: uint8 (N, H, W, 3) or float (N, 3, H, W) (may be None when ``raw_features`` are given
        and the method accepts them); world_from_cam: (N, 4, 4); raw_features: (N, F) backbone
        outputs of a frozen backbone. ``device``: where the model lives (default CPU). The weights are
        initialised from ``train_cfg.seed``, so a seed fixes the whole fit.
        """
        model_cfg = model_cfg or ModelConfig()
        train_cfg = train_cfg or TrainConfig()
        if images is None and raw_features is None:
            raise ValueError("pass images (or raw_features= for a frozen backbone)")
        if raw_features is not None and not self.accepts_features:
            raise ValueError(f"{self.name} needs images, not precomputed features")
        if raw_features is not None and not model_cfg.freeze_backbone:
            raise ValueError("raw_features need a frozen backbone (ModelConfig.freeze_backbone=True)")
        n = _check_images(images) if images is not None else len(raw_features)
        poses = _as_poses(world_from_cam, n)
        if raw_features is not None and (raw_features.dim() != 2 or raw_features.shape[0] != n):
            raise ValueError(f"raw_features must have shape ({n}, F), got {tuple(raw_features.shape)}")
        with torch.random.fork_rng(devices=[]):  # the MLP initialisation: seeded, global RNG untouched
            torch.manual_seed(train_cfg.seed)
            self.model = self._build(model_cfg)
        self.model.to(torch.device(device or "cpu"))
        logger.info("training %s on %d frames", self.name, n)
        return self._train(images, poses, raw_features, train_cfg, progress)

    def _build(self, model_cfg: ModelConfig) -> nn.Module:
        raise NotImplementedError

    def _train(self, images, poses: torch.Tensor, raw_features, train_cfg: TrainConfig, progress: bool) -> TrainResult:
        raise NotImplementedError

    # -- prediction ------------------------------------------------------------------------------

    def _require_model(self) -> nn.Module:
        if self.model is None:
            raise RuntimeError(f"{self.name}: call fit(...) or load(path) first")
        return self.model

    @property
    def feature_dim(self) -> int:
        return self._require_model().feature_dim

    def raw_features(self, images: Any, batch_size: int | None = None, progress: bool = False) -> torch.Tensor:
        """Raw backbone features (N, F) to share between methods with the same frozen backbone."""
        model = self._require_model()
        _check_images(images)
        return extract_features(model, images, batch_size or self.batch_size, progress)

    def predict(
        self,
        images: Any = None,
        *,
        raw_features: torch.Tensor | None = None,
        n_samples: int = 100,
        generator: torch.Generator | None = None,
        progress: bool = False,
    ) -> Prediction:
        """Pose estimates and uncertainties for B images (or their raw backbone features), in batches
        of ``batch_size`` images. Outputs live on the CPU."""
        from tqdm.auto import tqdm

        model = self._require_model()
        if n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples}")
        if raw_features is not None:
            if not self.accepts_features:
                raise ValueError(f"{self.name} needs images: it cannot use precomputed features")
            if not model.config.freeze_backbone:
                raise ValueError("raw_features need a frozen backbone; pass images")
            if raw_features.dim() != 2 or raw_features.shape[1] != model.feature_dim:
                raise ValueError(
                    f"raw_features must have shape (B, {model.feature_dim}), got {tuple(raw_features.shape)}"
                )
            if not torch.isfinite(raw_features).all():
                raise ValueError("raw_features contain NaN or inf")
            n = raw_features.shape[0]
        elif images is None:
            raise ValueError("pass images or raw_features=")
        else:
            n = _check_images(images)
        model.eval()
        parts = []
        for i in tqdm(range(0, n, self.batch_size), desc=f"predict {self.name}", disable=not progress, leave=False):
            imgs = None if images is None else images[i : i + self.batch_size]
            raw = None if raw_features is None else raw_features[i : i + self.batch_size].to(model.device)
            with torch.no_grad():
                parts.append(self._predict_batch(imgs, raw, n_samples, generator).cpu())
        return Prediction.cat(parts)

    def _predict_batch(self, images, raw_features, n_samples: int, generator) -> Prediction:
        raise NotImplementedError

    def _features(self, images, raw_features) -> torch.Tensor:
        """Normalised features of a batch from raw features or images."""
        model = self.model
        return model.normalize_features(raw_features) if raw_features is not None else model.features(images)

    # -- persistence -----------------------------------------------------------------------------

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """A checkpoint of the model (reloc.checkpoint) with this method's name and options in its meta."""
        model = self._require_model()
        return model.save(path, meta={**(meta or {}), "method": self.name, "method_options": self.options()})

    @classmethod
    def load(
        cls, path: str | Path, map_location: str | torch.device | None = None, **options: Any
    ) -> UncertaintyMethod:
        """Rebuild the method from a checkpoint written by :meth:`save` (or by ``model.save``)."""
        from reloc.checkpoint import CheckpointError, load_checkpoint, read_checkpoint

        meta = read_checkpoint(path).get("meta") or {}
        stored = meta.get("method_options", {}) if meta.get("method") == cls.name else {}
        method = cls(**{**stored, **options})
        model = load_checkpoint(path, map_location)
        if model.kind != cls.model_kind:
            raise CheckpointError(
                f"{path} holds a {model.kind!r} model, not the {cls.model_kind!r} model of {cls.name}"
            )
        method.model = model
        method._attach()
        return method

    def _attach(self) -> None:
        """Hook: apply options to a loaded model."""


# ----------------------------------------------------------------------------------------------
# the methods


class CVAEMethod(UncertaintyMethod):
    """The paper's CVAE (reloc.model.CVAE): uncertainty = -epistemic score with N generated poses and
    M importance samples each (paper: N = M = 100; smaller values for interactive use); the point is
    the medoid of the ``n_samples`` decoder samples (the score's own samples when ``n_samples == n``).
    ``aggregate="median"`` [ours]: median instead of mean of the samples' log-likelihoods."""

    name = "cvae"
    model_kind = "cvae"

    def __init__(
        self, *, n: int = 100, m: int = 100, max_rows: int = 65536, batch_size: int = 64, aggregate: str = "mean"
    ) -> None:
        super().__init__(batch_size=batch_size)
        if n < 1 or m < 1:
            raise ValueError(f"n and m must be >= 1, got {n}, {m}")
        if aggregate not in ("mean", "median"):
            raise ValueError(f"aggregate must be 'mean' (paper) or 'median', got {aggregate!r}")
        self.n, self.m, self.max_rows, self.aggregate = n, m, max_rows, aggregate

    def options(self) -> dict[str, Any]:
        return {**super().options(), "n": self.n, "m": self.m, "max_rows": self.max_rows, "aggregate": self.aggregate}

    def _build(self, model_cfg):
        from reloc.model import CVAE

        return CVAE(model_cfg)

    def _train(self, images, poses, raw_features, train_cfg, progress):
        from reloc.train import train_cvae

        return train_cvae(self.model, poses, images=images, raw_features=raw_features, cfg=train_cfg, progress=progress)

    def _predict_batch(self, images, raw_features, n_samples, generator):
        from reloc.model import medoid_pose

        feats = self._features(images, raw_features)
        score, samples, _ = self.model.epistemic_score(
            n=self.n,
            m=self.m,
            features=feats,
            generator=generator,
            return_samples=True,
            max_rows=self.max_rows,
            aggregate=self.aggregate,
        )
        if n_samples != self.n:
            samples = self.model.sample_poses(n=n_samples, features=feats, generator=generator)
        return Prediction(medoid_pose(samples), -score, samples, {"score": score})


class _PassMethod(UncertaintyMethod):
    """Shared by BPN and RVL: T stochastic passes -> mean pose and pass uncertainty."""

    def __init__(
        self, *, passes: int | None = None, uncertainty: str = "nll", ridge: float = 1e-6, batch_size: int = 64
    ) -> None:
        from reloc.baselines.passes import PASS_UNCERTAINTIES

        super().__init__(batch_size=batch_size)
        if passes is not None and passes < 2:
            raise ValueError(f"passes must be >= 2 (a covariance needs two), got {passes}")
        if uncertainty not in PASS_UNCERTAINTIES:
            raise ValueError(f"unknown uncertainty {uncertainty!r}; choose one of {list(PASS_UNCERTAINTIES)}")
        if ridge < 0:
            raise ValueError(f"ridge must be >= 0, got {ridge}")
        self.passes, self.uncertainty, self.ridge = passes, uncertainty, ridge

    def options(self) -> dict[str, Any]:
        return {**super().options(), "passes": self.passes, "uncertainty": self.uncertainty, "ridge": self.ridge}

    def _n_passes(self, n_samples: int) -> int:
        t = self.passes or n_samples
        if t < 2:
            raise ValueError(f"{self.name} needs at least 2 passes, got {t}")
        return t

    def _train(self, images, poses, raw_features, train_cfg, progress):
        from reloc.baselines import train_regressor

        return train_regressor(
            self.model, poses, images=images, raw_features=raw_features, cfg=train_cfg, progress=progress
        )

    def _from_passes(self, passes: torch.Tensor) -> Prediction:
        from reloc.baselines.passes import pass_uncertainty

        u, mean = pass_uncertainty(passes, self.uncertainty, self.ridge)
        return Prediction(mean, u, passes)


class BPNMethod(_PassMethod):
    """Bayesian PoseNet: MLP dropout kept on at test time, T passes (default n_samples = 100).
    ``dropout``: the rate (None = ``model_cfg.dropout`` if > 0, else 0.1)."""

    name = "bpn"
    model_kind = "bpn"

    def __init__(
        self,
        *,
        dropout: float | None = None,
        passes: int | None = None,
        uncertainty: str = "nll",
        ridge: float = 1e-6,
        batch_size: int = 64,
    ) -> None:
        super().__init__(passes=passes, uncertainty=uncertainty, ridge=ridge, batch_size=batch_size)
        if dropout is not None and not 0.0 < dropout < 1.0:
            raise ValueError(f"dropout must be in (0, 1), got {dropout}")
        self.dropout = dropout

    def options(self) -> dict[str, Any]:
        return {**super().options(), "dropout": self.dropout}

    def _build(self, model_cfg):
        from reloc.baselines import BayesianPoseNet

        rate = self.dropout if self.dropout is not None else (model_cfg.dropout or 0.1)
        return BayesianPoseNet(model_cfg.replace(dropout=rate))

    def _predict_batch(self, images, raw_features, n_samples, generator):
        feats = self._features(images, raw_features)
        return self._from_passes(
            self.model.sample_passes(features=feats, passes=self._n_passes(n_samples), generator=generator)
        )


class RVLMethod(_PassMethod):
    """RVL: uniform dropout on the input pixels (rate ``pixel_dropout``), in training and at test
    time; T passes each through the backbone, ``chunk`` backbone rows at a time. Needs images."""

    name = "rvl"
    model_kind = "rvl"
    accepts_features = False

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

    def options(self) -> dict[str, Any]:
        return {
            **super().options(),
            "pixel_dropout": self.pixel_dropout,
            "train_masks": self.train_masks,
            "chunk": self.chunk,
        }

    def _build(self, model_cfg):
        from reloc.baselines import RVLRegressor

        return RVLRegressor(
            model_cfg.replace(dropout=0.0), pixel_dropout=self.pixel_dropout, train_masks=self.train_masks
        )

    def _predict_batch(self, images, raw_features, n_samples, generator):
        passes = self.model.sample_passes(images, self._n_passes(n_samples), generator=generator, chunk=self.chunk)
        return self._from_passes(passes)


class HRAPRMethod(UncertaintyMethod):
    """HR-APR: the deterministic regressor's pose; uncertainty = -(max cosine similarity of the
    query's feature to the training frames within ``radius`` metres of the predicted position),
    1 (= -(-1), the minimum similarity) when there is none. ``radius`` / ``feature_space``: None on
    load keeps the checkpoint's."""

    name = "hrapr"
    model_kind = "hrapr"

    def __init__(
        self, *, radius: float | None = 0.2, feature_space: str | None = "normalized", batch_size: int = 64
    ) -> None:
        from reloc.baselines.hrapr import FEATURE_SPACES

        super().__init__(batch_size=batch_size)
        if radius is not None and not radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {radius}")
        if feature_space is not None and feature_space not in FEATURE_SPACES:
            raise ValueError(f"unknown feature_space {feature_space!r}; choose one of {list(FEATURE_SPACES)}")
        self.radius, self.feature_space = radius, feature_space

    def options(self) -> dict[str, Any]:
        return {**super().options(), "radius": self.radius, "feature_space": self.feature_space}

    def _build(self, model_cfg):
        from reloc.baselines import HRAPRRegressor

        return HRAPRRegressor(
            model_cfg.replace(dropout=0.0), radius=self.radius or 0.2, feature_space=self.feature_space or "normalized"
        )

    def _attach(self) -> None:
        if self.radius is not None:
            self.model.set_radius(self.radius)
        if self.feature_space is not None:
            self.model.feature_space = self.feature_space
            self.model._update_init_kwargs()

    def _train(self, images, poses, raw_features, train_cfg, progress):
        from reloc.baselines import train_regressor

        model = self.model
        cached = model.config.freeze_backbone and (train_cfg.cache_features or raw_features is not None)
        if cached and raw_features is None:
            raw_features = extract_features(model, images, self.batch_size, progress)
        result = train_regressor(
            model, poses, images=images, raw_features=raw_features if cached else None, cfg=train_cfg, progress=progress
        )
        # the feature bank: the final backbone's features of the training images
        bank = raw_features if cached else extract_features(model, images, self.batch_size, progress)
        model.build_bank(bank, poses)
        return result

    def _predict_batch(self, images, raw_features, n_samples, generator):
        pose, u, sim, count = self.model.predict_with_uncertainty(images, raw_features=raw_features)
        return Prediction(pose, u, None, {"similarity": sim, "neighbours": count})


# ----------------------------------------------------------------------------------------------
# registry

UNCERTAINTY_METHODS: dict[str, type[UncertaintyMethod]] = {
    "cvae": CVAEMethod,
    "bpn": BPNMethod,
    "rvl": RVLMethod,
    "hrapr": HRAPRMethod,
}


def get_method(name: str) -> type[UncertaintyMethod]:
    """The method class registered under ``name``."""
    try:
        return UNCERTAINTY_METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown uncertainty method {name!r}; known methods: {sorted(UNCERTAINTY_METHODS)}") from None


def make_method(name: str, **options: Any) -> UncertaintyMethod:
    """A new, unfitted method: ``make_method("rvl", passes=20)``."""
    return get_method(name)(**options)


def load_method(
    path: str | Path, name: str | None = None, map_location: str | torch.device | None = None, **options: Any
) -> UncertaintyMethod:
    """Load a method checkpoint; the method is taken from the checkpoint's meta (or its model kind)
    unless ``name`` is given."""
    from reloc.checkpoint import CheckpointError, read_checkpoint

    if name is None:
        blob = read_checkpoint(path)
        name = (blob.get("meta") or {}).get("method") or blob["kind"]
        if name not in UNCERTAINTY_METHODS:
            raise CheckpointError(
                f"{path}: model kind {name!r} is not an uncertainty method ({sorted(UNCERTAINTY_METHODS)})"
            )
    return get_method(name).load(path, map_location, **options)
