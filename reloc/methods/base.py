"""One interface over the CVAE, the baselines and their combinations (docs/method.md §5, §7).

    method = make_method("bpn")                       # registered name -> a new, unfitted method
    method.fit(images, world_from_cam, train_cfg=preset.train, model_cfg=preset.model)
    pred = method.predict(test_images, n_samples=100, generator=torch.Generator().manual_seed(0))
    pred.point        # (B, 4, 4) world_from_cam
    pred.samples      # (B, S, 4, 4) or None
    pred.uncertainty  # (B,), higher = less certain
    method.save("bpn.pt"); method = load_method("bpn.pt")

A **model method** trains one :class:`~reloc.posemodel.PoseModel` (``model_class``) with the one
trainer (:func:`reloc.training.train_model`) and writes ``_predict_batch`` (template method). A
**combination** (:class:`CombinedMethod`) fuses the predictions of other registered methods
(``components``). Either is one file under ``reloc/methods/`` with a ``@register_method`` class.

Options are the keyword-only constructor arguments (JSON-able); :meth:`UncertaintyMethod.default_options`
reads them from the signature, :meth:`~UncertaintyMethod.options` returns an instance's, and checkpoints
store them so that :func:`load_method` restores them (keywords given to ``load`` override).

Frozen-backbone methods that allow it (``accepts_features``) take precomputed raw backbone features
(``raw_features=``) so that an evaluator computes them once per dataset (:func:`shared_features`); RVL
drops input pixels and needs images.

What the runs do with a method is declared on its class, read through :mod:`reloc.registry`, so that a
new method is one file: ``in_default_runs`` / ``costly`` (listed by default in every run / only in the
full benchmark, :func:`reloc.registry.default_methods`), ``needs_ood_labels`` (left out where the data
has none), ``benchmark_options`` (the benchmarks' options over the registered defaults) and
``sample_count_options`` (which of ``reloc evaluate --n/--m`` the constructor takes). All randomness comes from the explicit ``torch.Generator`` (or one generator per image,
:mod:`reloc.rng`): same seed -> identical outputs.
"""

from __future__ import annotations

import inspect
import json
import logging
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from tqdm.auto import tqdm

from reloc.checkpoint import CheckpointError, checkpoint_method_name, model_from_blob, read_checkpoint
from reloc.config import ModelConfig, TrainConfig, coerce_value
from reloc.geometry import check_world_from_cam
from reloc.io import atomic_write_json
from reloc.posemodel import PoseModel, check_images
from reloc.registry import get_method
from reloc.rng import Generators, slice_generators
from reloc.runtime import extract_features
from reloc.training import TrainResult, train_model

logger = logging.getLogger(__name__)

__all__ = [
    "Prediction",
    "EvalContext",
    "UncertaintyMethod",
    "CombinedMethod",
    "make_method",
    "load_method",
    "pose_estimate",
    "combine_fitted",
    "shared_features",
]


# ----------------------------------------------------------------------------------------------
# predictions


@dataclass
class Prediction:
    """Output of :meth:`UncertaintyMethod.predict` for B images.

    point: (B, 4, 4) world_from_cam; uncertainty: (B,), higher = less certain;
    samples: (B, S, 4, 4) or None (deterministic methods); extras: method-specific (B, ...) tensors
    (CVAE "score", HR-APR "similarity" and "neighbours", decompositions' terms).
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

    def with_uncertainty(self, uncertainty: torch.Tensor, **extras: torch.Tensor) -> Prediction:
        """The same poses with another uncertainty (combinations)."""
        return Prediction(self.point, uncertainty, self.samples, {**self.extras, **extras})


@dataclass(frozen=True)
class EvalContext:
    """What an evaluation knows about its frames beyond the images, for combinations that need it:
    ``family`` (N,) per-frame OOD axis ("test" = in distribution), ``in_distribution`` (N,) bool, ``seed``."""

    family: np.ndarray
    in_distribution: np.ndarray
    seed: int = 0


# ----------------------------------------------------------------------------------------------
# the interface


class UncertaintyMethod:
    """Base class: model methods set ``model_class`` and write ``_predict_batch``."""

    name: ClassVar[str] = ""
    model_class: ClassVar[type[PoseModel] | None] = None
    accepts_features: ClassVar[bool] = True  # predict(raw_features=...) with a frozen backbone
    sampling: ClassVar[bool] = False  # samples are the pose estimate (closest-fraction rule), not just a cloud
    components: ClassVar[tuple[str, ...]] = ()
    in_default_runs: ClassVar[bool] = True
    """Listed by the runs' default ``methods`` (the benchmarks, ``reloc evaluate``)."""
    costly: ClassVar[bool] = False
    """Listed by default only in the full synthetic benchmark (not the quick one, the real-data one or
    ``reloc evaluate``)."""
    needs_ood_labels: ClassVar[bool] = False
    """Fitted on the frames' OOD axes (an :class:`EvalContext`): refused on data without them (real datasets)."""
    benchmark_options: ClassVar[Mapping[str, Any]] = {}
    """Options the benchmarks run the method with, over its registered defaults (CPU-sized sample counts)."""
    sample_count_options: ClassVar[tuple[str, ...]] = ()
    """The evaluation's sample counts (``"n"``, ``"m"``: ``reloc evaluate --n/--m``) the constructor takes."""
    version: ClassVar[int] = 1
    """The method's code version: bump it with a change that alters its numbers, so that the benchmark's
    finished cells of the old code are not resumed (:meth:`reloc.benchmark.BenchmarkConfig.cell_digest`)."""

    def __init__(self, *, batch_size: int = 64) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        self.batch_size = batch_size
        self.model: PoseModel | None = None

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({opts}{', fitted' if self.is_fitted else ''})"

    # -- options ---------------------------------------------------------------------------------

    @classmethod
    def default_options(cls) -> dict[str, Any]:
        """The constructor's keyword-only options with their defaults (from the signature)."""
        sig = inspect.signature(cls.__init__)
        return {
            p.name: p.default
            for p in sig.parameters.values()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is not inspect.Parameter.empty
        }

    def options(self) -> dict[str, Any]:
        """The constructor keywords of this instance (JSON-able)."""
        return {name: getattr(self, name) for name in self.default_options()}

    @property
    def is_fitted(self) -> bool:
        return self.model is not None

    # -- training --------------------------------------------------------------------------------

    def model_config(self, model_cfg: ModelConfig) -> ModelConfig:
        """The architecture this method trains, from the shared ``model_cfg`` (e.g. BPN sets its dropout)."""
        return model_cfg

    def build_model(self, model_cfg: ModelConfig) -> PoseModel:
        if self.model_class is None:
            raise NotImplementedError(f"{type(self).__name__} sets no model_class")
        return self.model_class(self.model_config(model_cfg), **self.model_kwargs())

    def model_kwargs(self) -> dict[str, Any]:
        """Extra constructor arguments of the model (besides the config)."""
        return {}

    def check_fit_inputs(
        self, images: Any, world_from_cam: Any, raw_features: torch.Tensor | None, model_cfg: ModelConfig
    ) -> tuple[int, torch.Tensor]:
        """Validate a fit's inputs. -> (number of frames, the checked (N, 4, 4) poses)."""
        if images is None and raw_features is None:
            raise ValueError("pass images (or raw_features= for a frozen backbone)")
        if raw_features is not None and not self.accepts_features:
            raise ValueError(f"{self.name} needs images, not precomputed features")
        if raw_features is not None and not model_cfg.freeze_backbone:
            raise ValueError("raw_features need a frozen backbone (ModelConfig.freeze_backbone=True)")
        n = check_images(images) if images is not None else len(raw_features)
        poses = check_world_from_cam(world_from_cam, "training world_from_cam", min_count=2)
        if poses.shape[0] != n:
            raise ValueError(f"got {poses.shape[0]} poses for {n} images")
        return n, poses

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
        and the method accepts them); world_from_cam: (N, 4, 4); raw_features: (N, F) outputs of a frozen
        backbone. ``device``: where the model lives (default CPU). The weights are initialised from
        ``train_cfg.seed``, so a seed fixes the whole fit.
        """
        model_cfg = model_cfg or ModelConfig()
        train_cfg = train_cfg or TrainConfig()
        n, poses = self.check_fit_inputs(images, world_from_cam, raw_features, model_cfg)
        with torch.random.fork_rng(devices=[]):  # the weight initialisation: seeded, global RNG untouched
            torch.manual_seed(train_cfg.seed)
            self.model = self.build_model(model_cfg)
        self.model.to(torch.device(device or "cpu"))
        logger.info("training %s on %d frames", self.name, n)
        result = train_model(
            self.model, poses, images=images, raw_features=raw_features, cfg=train_cfg, progress=progress
        )
        self._after_fit(images, poses, raw_features, train_cfg, progress)
        return result

    def _after_fit(
        self, images: Any, poses: torch.Tensor, raw_features, train_cfg: TrainConfig, progress: bool
    ) -> None:
        """Hook after training (HR-APR builds its feature bank here)."""

    # -- prediction ------------------------------------------------------------------------------

    def _require_model(self) -> PoseModel:
        if self.model is None:
            raise RuntimeError(f"{self.name}: call fit(...) or load(path) first")
        return self.model

    @property
    def feature_dim(self) -> int:
        return self._require_model().feature_dim

    def raw_features(self, images: Any, batch_size: int | None = None, progress: bool = False) -> torch.Tensor:
        """Raw backbone features (N, F) to share between methods with the same frozen backbone."""
        model = self._require_model()
        check_images(images)
        return extract_features(model, images, batch_size or self.batch_size, progress)

    def _check_inputs(self, images: Any, raw_features: torch.Tensor | None) -> int:
        model = self._require_model()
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
            return raw_features.shape[0]
        if images is None:
            raise ValueError("pass images or raw_features=")
        return check_images(images)

    def predict(
        self,
        images: Any = None,
        *,
        raw_features: torch.Tensor | None = None,
        n_samples: int = 100,
        generator: Generators = None,
        progress: bool = False,
    ) -> Prediction:
        """Pose estimates and uncertainties for B images (or their raw backbone features), in batches of
        ``batch_size`` images. ``generator``: one, or B generators (one per image). Outputs live on the CPU."""
        if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
            raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
        n = self._check_inputs(images, raw_features)
        model = self._require_model()
        model.eval()
        parts = []
        for i in tqdm(range(0, n, self.batch_size), desc=f"predict {self.name}", disable=not progress, leave=False):
            imgs = None if images is None else images[i : i + self.batch_size]
            raw = None if raw_features is None else raw_features[i : i + self.batch_size].to(model.device)
            gens = slice_generators(generator, i, min(n, i + self.batch_size))
            with torch.no_grad():
                parts.append(self._predict_batch(imgs, raw, n_samples, gens).cpu())
        return Prediction.cat(parts)

    def _predict_batch(self, images: Any, raw_features: torch.Tensor | None, n_samples: int, generator) -> Prediction:
        raise NotImplementedError

    def _features(self, images: Any, raw_features: torch.Tensor | None) -> torch.Tensor:
        """Normalised features of a batch from raw features or images."""
        model = self._require_model()
        return model.normalize_features(raw_features) if raw_features is not None else model.features(images)

    # -- persistence -----------------------------------------------------------------------------

    checkpoint_suffix: ClassVar[str] = ".pt"

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """A checkpoint of the model (reloc.checkpoint) with this method's name and options in its meta."""
        model = self._require_model()
        return model.save(path, meta={**(meta or {}), "method": self.name, "method_options": self.options()})

    @classmethod
    def load(
        cls,
        path: str | Path,
        map_location: str | torch.device | None = None,
        *,
        blob: dict | None = None,
        **options: Any,
    ) -> UncertaintyMethod:
        """Rebuild the method from a checkpoint written by :meth:`save` (or by ``model.save``); ``blob``: the
        already read checkpoint (:func:`reloc.checkpoint.read_checkpoint`), so the file is read once."""
        blob = blob if blob is not None else read_checkpoint(path)
        meta = blob.get("meta") or {}
        stored = meta.get("method_options", {}) if meta.get("method") == cls.name else {}
        stored = {k: v for k, v in stored.items() if k in cls.default_options()}
        method = cls(**{**stored, **options})
        model = model_from_blob(path, blob, map_location)
        if model.kind != cls.name:
            raise CheckpointError(f"{path} holds a {model.kind!r} model, not the model of {cls.name!r}")
        method.model = model
        method._attach()
        return method

    def _attach(self) -> None:
        """Hook: apply options to a loaded model."""


class CombinedMethod(UncertaintyMethod):
    """A method that fuses the predictions of registered ``components`` (one uncertainty from several).

    ``fit`` fits each component (sharing raw features) unless fitted ones are given with :meth:`attach`.
    A combination may need state fitted on **held-out in-distribution** frames (training frames are no
    good: HR-APR's similarity of a training frame to itself is 1): :meth:`calibrate` fits it; or, in an
    evaluation, :meth:`combine` takes it from the frames an :class:`EvalContext` marks in distribution.
    Poses (point, samples) are those of the first component. The state is saved as JSON
    (``checkpoint_suffix = ".json"``); the components keep their own checkpoints.
    """

    checkpoint_suffix = ".json"

    def __init__(self, *, batch_size: int = 64) -> None:
        super().__init__(batch_size=batch_size)
        self.parts: dict[str, UncertaintyMethod] = {}
        self.state: dict[str, Any] = {}

    @property
    def is_fitted(self) -> bool:
        return bool(self.parts) and all(p.is_fitted for p in self.parts.values())

    @property
    def accepts_features(self) -> bool:  # type: ignore[override]
        return all(get_method(c).accepts_features for c in self.components)

    def attach(self, fitted: dict[str, UncertaintyMethod]) -> CombinedMethod:
        """Use already fitted component methods (e.g. the ones an evaluation trained anyway)."""
        missing = [c for c in self.components if c not in fitted]
        if missing:
            raise ValueError(f"{self.name} needs fitted components {missing}")
        self.parts = {c: fitted[c] for c in self.components}
        return self

    def fit(
        self,
        images: Any,
        world_from_cam: Any,
        *,
        raw_features=None,
        train_cfg=None,
        model_cfg=None,
        progress: bool = False,
        device=None,
    ) -> TrainResult:
        """Fit the components that are not fitted yet (then :meth:`calibrate` on held-out frames)."""
        if not self.parts:
            self.parts = {c: make_method(c) for c in self.components}
        result = TrainResult()
        for part in self.parts.values():
            if not part.is_fitted:
                raw = raw_features if part.accepts_features else None
                result = part.fit(
                    images,
                    world_from_cam,
                    raw_features=raw,
                    train_cfg=train_cfg,
                    model_cfg=model_cfg,
                    progress=progress,
                    device=device,
                )
        return result

    def calibrate(
        self,
        images: Any = None,
        raw_features: torch.Tensor | None = None,
        *,
        n_samples: int = 32,
        generator: Generators = None,
    ) -> CombinedMethod:
        """Fit the combination's state on held-out in-distribution frames (images or raw features)."""
        preds = self.component_predictions(images, raw_features, n_samples=n_samples, generator=generator)
        self.state = self._calibration(preds)
        return self

    def _calibration(self, preds: dict[str, Prediction]) -> dict[str, Any]:
        return {}

    def component_predictions(
        self, images: Any, raw_features, *, n_samples: int, generator: Generators = None, progress: bool = False
    ) -> dict[str, Prediction]:
        if not self.is_fitted:
            raise RuntimeError(f"{self.name}: call fit(...) or attach(...) first")
        out = {}
        for name, part in self.parts.items():
            raw = raw_features if part.accepts_features else None
            out[name] = part.predict(
                None if raw is not None else images,
                raw_features=raw,
                n_samples=n_samples,
                generator=generator,
                progress=progress,
            )
        return out

    def predict(
        self,
        images: Any = None,
        *,
        raw_features=None,
        n_samples: int = 100,
        generator: Generators = None,
        progress: bool = False,
        context: EvalContext | None = None,
    ) -> Prediction:
        preds = self.component_predictions(
            images, raw_features, n_samples=n_samples, generator=generator, progress=progress
        )
        return self.combine(preds, context)

    def combine(self, predictions: dict[str, Prediction], context: EvalContext | None = None) -> Prediction:
        """Fuse component predictions of the same frames into one :class:`Prediction`."""
        raise NotImplementedError

    def _require_model(self) -> PoseModel:
        first = self.parts.get(self.components[0]) if self.parts else None
        if first is None:
            raise RuntimeError(f"{self.name}: call fit(...) or attach(...) first")
        return first._require_model()

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write the combination's options and state (JSON); save the components with their own ``save``."""
        blob = {
            "method": self.name,
            "method_options": self.options(),
            "state": self.state,
            "components": list(self.components),
            "meta": meta or {},
        }
        return atomic_write_json(path, blob)

    @classmethod
    def load(cls, path: str | Path, map_location=None, *, blob: dict | None = None, **options: Any) -> CombinedMethod:
        """Read what :meth:`save` wrote; then :meth:`attach` the loaded components."""
        try:
            blob = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CheckpointError(f"{path} is not a readable {cls.name} state file: {e}") from None
        if not isinstance(blob, dict) or blob.get("method") != cls.name:
            raise CheckpointError(f"{path} is not a {cls.name} state file")
        method = cls(**{**(blob.get("method_options") or {}), **options})
        method.state = dict(blob.get("state") or {})
        return method


# ----------------------------------------------------------------------------------------------
# construction through the registry


def make_method(name: str, **options: Any) -> UncertaintyMethod:
    """A new, unfitted method: ``make_method("rvl", passes=20)``. Unknown options give one line listing
    the valid ones."""
    cls = get_method(name)
    valid = cls.default_options()
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} for method "
            f"{name!r}; valid options: {', '.join(valid)}"
        )
    try:
        hints = typing.get_type_hints(cls.__init__)
    except (NameError, TypeError):  # pragma: no cover - annotations this module cannot resolve
        hints = {}
    # typed like --model / --train: a value the CLI left a string ("nan") or of the wrong type is refused here
    options = {k: coerce_value(v, hints[k], f"--option {k}={v!r}") if k in hints else v for k, v in options.items()}
    return cls(**options)


def load_method(
    path: str | Path, name: str | None = None, map_location: str | torch.device | None = None, **options: Any
) -> UncertaintyMethod:
    """Load a method checkpoint (read once); the method is taken from the checkpoint's meta (or its model
    kind) unless ``name`` is given. A combination's ``.json`` state file loads its :class:`CombinedMethod`."""
    if Path(path).suffix == ".json":
        try:
            name = name or json.loads(Path(path).read_text(encoding="utf-8")).get("method")
        except (OSError, UnicodeDecodeError, ValueError, AttributeError) as e:
            raise CheckpointError(f"{path} is not a readable method state file: {e}") from None
        return get_method(str(name)).load(path, map_location, **options)
    blob = read_checkpoint(path)
    name = name or checkpoint_method_name(blob)
    try:
        cls = get_method(name)
    except ValueError as e:
        raise CheckpointError(f"{path}: {e}") from None
    return cls.load(path, map_location, blob=blob, **options)


def shared_features(
    model_cfg: ModelConfig, *image_sets: Any, device: str | torch.device | None = None, progress: bool = False
) -> tuple[torch.Tensor, ...] | None:
    """Raw features (N_i, F) of each image set from the frozen backbone that every method trained with
    ``model_cfg`` builds (the same seeded weights, :func:`reloc.backbones.build_backbone`), computed once
    for all of them; None without a frozen backbone. The global RNG is left untouched."""
    if not model_cfg.freeze_backbone:
        return None
    with torch.random.fork_rng(devices=[]):
        extractor = PoseModel(model_cfg).to(torch.device(device or "cpu"))
    return tuple(extract_features(extractor, images, progress=progress) for images in image_sets)


def pose_estimate(name: str, pred: Prediction) -> torch.Tensor:
    """What the protocol scores (docs/method.md §8): the samples of a sampling method (or of a combination of
    one; the closest-fraction rule), else the point estimate. ``name`` may be ``method/signal``."""
    cls = get_method(name.split("/")[0])
    if pred.samples is not None and (cls.sampling or bool(cls.components)):
        return pred.samples
    return pred.point


def combine_fitted(
    name: str,
    options: dict[str, Any],
    fitted: dict[str, UncertaintyMethod],
    predictions: dict[str, Prediction],
    context: EvalContext | None,
) -> Prediction:
    """The prediction of the combination ``name`` from its already fitted components' predictions."""
    combo = make_method(name, **options)
    if not isinstance(combo, CombinedMethod):
        raise ValueError(f"{name!r} is not a combination of methods")
    combo.attach({c: fitted[c] for c in combo.components})
    return combo.combine({c: predictions[c] for c in combo.components}, context)
