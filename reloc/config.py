"""Model and training configurations (frozen, validated dataclasses) and named presets.

``paper`` reproduces every number docs/method.md gives (ImageNet ResNet-18; ``paper-lite`` the same with the
offline EfficientNet-Lite0); ``cpu`` trains in minutes on a 2-core laptop CPU (frozen ImageNet
EfficientNet-Lite0 at 128 px, cached features, smaller MLPs; chosen from the benchmark's across-seed
results, docs/benchmark.md); ``cpu-random`` is ``cpu`` with the seeded random ResNet-18 used before;
``tiny`` is for unit tests. Choices the paper does not make are marked [ours] and exposed as options.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from reloc.backbones import BACKBONES

__all__ = [
    "ModelConfig",
    "TrainConfig",
    "Preset",
    "PRESETS",
    "get_preset",
    "parse_key_values",
    "replace_checked",
    "coerce_value",
]


MAX_LAYERS = 1000
"""The most hidden layers an MLP of :class:`ModelConfig` may have (the paper: 5): a config read from a
checkpoint is built, so a bound keeps a corrupt one from building a million layers."""


# ----------------------------------------------------------------------------------------------
# key=value overrides (the CLIs' --model / --train), checked against a dataclass's fields


def parse_key_values(items: Sequence[str] | None, what: str = "override") -> dict[str, Any]:
    """``["latent_dim=4", "lr=1e-3", "name=x"]`` -> ``{"latent_dim": 4, "lr": 0.001, "name": "x"}``.

    Values are parsed as JSON where possible (numbers, true/false, null, lists), else kept as strings.
    ``ValueError`` names ``what`` (e.g. "--model") and the bad item.
    """
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = str(item).partition("=")
        key = key.strip()
        if not sep or not key or not key.isprintable() or any(ch.isspace() for ch in key):  # keys are names
            raise ValueError(f"{what}: expected KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except (ValueError, RecursionError):  # not JSON (also: nested too deeply, integers of > 4300 digits)
            out[key] = value
    return out


def _coerce(value: Any, hint: Any, label: str) -> Any:
    """``value`` as an instance of the type annotation ``hint`` (int, float, bool, str, X | None, tuple[...])."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, arg, label)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError(errors[0] if errors else f"{label}: invalid value {value!r}")
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ValueError(f"{label}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_coerce(v, a, label) for v, a in zip(value, args))
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{label}: expected true or false, got {value!r}")
    if hint is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):  # numpy integers too
            return int(value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ValueError(f"{label}: expected an integer, got {value!r}")
    if hint is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            try:
                return float(value)
            except OverflowError:  # an integer beyond 1.8e308
                raise ValueError(f"{label}: expected a number, got an integer too large for a float") from None
        if isinstance(value, str) and value.strip().lower() in ("nan", "inf", "-inf", "infinity", "-infinity"):
            return float(value)  # parsed, then refused by the config's own range checks
        raise ValueError(f"{label}: expected a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{label}: expected a string, got {value!r}")
    return value


def coerce_value(value: Any, hint: Any, label: str) -> Any:
    """``value`` as an instance of the annotation ``hint`` (int, float, bool, str, X | None, tuple[...];
    other hints: unchanged), e.g. the string ``"nan"`` of ``--option ridge=nan`` as a float; one-line
    ``ValueError`` starting with ``label`` otherwise."""
    return _coerce(value, hint, label)


def replace_checked(config: Any, overrides: Mapping[str, Any], what: str = "override") -> Any:
    """``dataclasses.replace(config, **overrides)`` with one-line errors: an unknown key lists the valid
    keys, a value of the wrong type names the expected type; the config's own ``__post_init__`` checks
    then apply (their ``ValueError`` is prefixed with ``what``)."""
    if not overrides:
        return config
    hints = typing.get_type_hints(type(config))
    names = [f.name for f in dataclasses.fields(config)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        plural = "s" if len(unknown) > 1 else ""
        raise ValueError(f"{what}: unknown key{plural} {', '.join(unknown)}; valid keys: {', '.join(names)}")
    values = {k: _coerce(v, hints[k], f"{what} {k}={v!r}") for k, v in overrides.items()}
    try:
        return dataclasses.replace(config, **values)
    except ValueError as e:
        raise ValueError(f"{what}: {e}") from None


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the CVAE (docs/method.md §2) and of the baselines that share it.

    backbone: key of ``reloc.backbones.BACKBONES`` ("resnet18", "small_cnn").
    pretrained: ImageNet weights through torchvision's weights API (needs network once).
    freeze_backbone: [ours; paper silent] True = fixed feature extractor (eval mode), False = fine-tune.
    trainable_backbone_stages: with ``freeze_backbone=False``, fine-tune only the last this many stages of
        the backbone (``backbone.stages()``: stem, the block groups, head), the rest frozen in eval mode
        [ours; 0 = the whole backbone, CPU-scale fine-tuning uses 1-2].
    backbone_seed: seed of the random initialisation when not pretrained; a frozen random backbone
        is rebuilt from this seed and is not stored in checkpoints.
    image_size: side of the square crop fed to the backbone (paper: 244).
    resize_shorter: images are resized so the shorter edge is this many pixels before cropping (paper: 256).
    latent_dim: size of z (paper: 2). For 2 the posterior covariance is R(theta) diag(exp(l)) R(theta)^T;
        for other sizes a Cholesky factor is used.
    hidden_dim, num_layers, skip_layer: MLP width, number of hidden layers and the hidden layer whose
        input receives the (linearly projected) network input (paper: 512, 5, 3).
    encoder_hidden_dim: width of the encoder MLP (defaults to hidden_dim).
    encoder_uses_image: condition q(z | y, x) on the image feature (paper: optional; default off).
    leaky_slope: negative slope of the LeakyReLUs [ours].
    noise_init_sigma: initial standard deviation of each of the 6 dofs of the homoscedastic noise [ours].
    logvar_range: clamp of the latent log-variances, for numerical safety [ours].
    feature_norm: z-score backbone features with training statistics [ours; essential for frozen random features].
    bounded_translation: squash decoded normalised translations into [0, 1] with a sigmoid so that the
        decoder cannot extrapolate far outside the mapped region [ours; off = paper].
    dropout: dropout rate in the MLPs (0 for the CVAE; used by the BPN baseline).
    z_fourier_features, z_fourier_scale: the decoder also sees sin/cos of this many random projections
        of z (frequencies ~ N(0, scale^2)), periodic features for a repetitive scene [ours; 0 = paper].
    noise_model: "homoscedastic" (paper: one 6x6 covariance for all samples) or "heteroscedastic"
        [ours]: the Cholesky factor is diag(exp(s(x))) L, with s a linear head on the image feature
        (initialised to 0, bounded to +-3), so the noise grows or shrinks per image.
    latent_components: C > 0 adds a discrete latent c in {0..C-1} (uniform prior, q(c | y) from the
        encoder) beside z, fed to the decoder as a one-hot vector: a slot for the repeat index of a
        repetitive scene [ours; 0 = paper]. Training and the likelihood sum over c exactly.
    component_init_scale: the decoder's first-layer (and skip) weights of the one-hot inputs are
        multiplied by this at initialisation, so that the components start apart [ours]. At 1 the
        continuous z takes the mode identity first and c stays unused (toy: 2 of 3 seeds); at 5 c
        takes it in every seed (tests/reloc/test_model.py, the discrete-component tests).
    """

    backbone: str = "resnet18"
    pretrained: bool = False
    freeze_backbone: bool = False
    trainable_backbone_stages: int = 0
    backbone_seed: int = 0
    image_size: int = 244
    resize_shorter: int = 256
    latent_dim: int = 2
    hidden_dim: int = 512
    num_layers: int = 5
    skip_layer: int = 3
    encoder_hidden_dim: int | None = None
    encoder_uses_image: bool = False
    leaky_slope: float = 0.2
    noise_init_sigma: float = 0.3
    logvar_range: tuple[float, float] = (-12.0, 6.0)
    feature_norm: bool = True
    bounded_translation: bool = False
    dropout: float = 0.0
    z_fourier_features: int = 0
    z_fourier_scale: float = 1.0
    noise_model: str = "homoscedastic"
    latent_components: int = 0
    component_init_scale: float = 5.0

    def __post_init__(self) -> None:
        if self.noise_model not in ("homoscedastic", "heteroscedastic"):
            raise ValueError(f"noise_model must be 'homoscedastic' or 'heteroscedastic', got {self.noise_model!r}")
        if self.latent_components < 0 or self.latent_components == 1:
            raise ValueError(f"latent_components must be 0 (off) or >= 2, got {self.latent_components}")
        if self.z_fourier_features < 0:
            raise ValueError(f"z_fourier_features must be >= 0, got {self.z_fourier_features}")

        if self.backbone not in BACKBONES:
            raise ValueError(f"unknown backbone {self.backbone!r}; choose one of {sorted(BACKBONES)}")
        if self.trainable_backbone_stages < 0:
            raise ValueError(f"trainable_backbone_stages must be >= 0, got {self.trainable_backbone_stages}")
        if self.trainable_backbone_stages and self.freeze_backbone:
            raise ValueError("trainable_backbone_stages needs freeze_backbone=False (it fine-tunes the last stages)")
        if self.latent_dim < 1:
            raise ValueError(f"latent_dim must be >= 1, got {self.latent_dim}")
        if not 1 <= self.num_layers <= MAX_LAYERS or not (1 <= self.skip_layer <= self.num_layers):
            raise ValueError(
                f"need 1 <= num_layers <= {MAX_LAYERS} and 1 <= skip_layer <= num_layers, got {self.num_layers}, "
                f"{self.skip_layer}"
            )
        if self.hidden_dim < 1 or (self.encoder_hidden_dim is not None and self.encoder_hidden_dim < 1):
            raise ValueError("hidden widths must be positive")
        if self.image_size < 16 or self.resize_shorter < self.image_size:
            raise ValueError(
                f"need 16 <= image_size <= resize_shorter, got image_size={self.image_size}, "
                f"resize_shorter={self.resize_shorter}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not (self.noise_init_sigma > 0 and math.isfinite(self.noise_init_sigma)):
            raise ValueError(f"noise_init_sigma must be a finite number > 0, got {self.noise_init_sigma}")
        for name in ("leaky_slope", "z_fourier_scale", "component_init_scale"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        lo, hi = self.logvar_range
        if not lo < hi:
            raise ValueError(f"logvar_range must be (low, high) with low < high, got {self.logvar_range}")
        object.__setattr__(self, "logvar_range", (float(lo), float(hi)))

    @property
    def encoder_width(self) -> int:
        return self.encoder_hidden_dim or self.hidden_dim

    def replace(self, **changes) -> ModelConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["logvar_range"] = list(self.logvar_range)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown ModelConfig fields {sorted(unknown)}")
        d = dict(d)
        if "logvar_range" in d:
            d["logvar_range"] = tuple(d["logvar_range"])
        return cls(**d)


@dataclass(frozen=True)
class TrainConfig:
    """Training of the ELBO (docs/method.md §3).

    iterations, batch_size, lr, weight_decay: AdamW with decoupled weight decay (paper: 30k, 128, 1e-4, 1e-2).
    mc_samples: K reparametrised samples of z ~ q(z|y) per training pair (paper: 100).
    kl_warmup_iters: iterations with KL weight 0 (paper: 10k); kl_ramp_iters: linear ramp 0 -> 1 after
        that [ours: 10k].
    free_bits: floor (nats) on the batch-mean KL term: the KL is not penalised below it [ours; 0 = paper].
        It keeps the latent alive where the image determines the pose (see docs/method.md, "Latent collapse").
    lr_schedule: "constant" (paper, silent on schedules) or "cosine" [ours].
    grad_clip: max gradient norm, None = off [ours].
    augment: docs/method.md §6 augmentation (random crop, Gaussian blur, colour jitter); only applies when
        features are computed on the fly (trainable backbone or cache_features=False).
    cache_features: compute backbone features once per training image (only valid for a frozen backbone).
    log_every: diagnostics period (iterations).
    seed: seed of every random draw in training (batches, z, augmentation).
    """

    iterations: int = 30_000
    batch_size: int = 128
    lr: float = 1e-4
    weight_decay: float = 1e-2
    mc_samples: int = 100
    kl_warmup_iters: int = 10_000
    kl_ramp_iters: int = 10_000
    free_bits: float = 0.0
    lr_schedule: str = "constant"
    grad_clip: float | None = None
    augment: bool = True
    cache_features: bool = False
    log_every: int = 500
    seed: int = 0

    def __post_init__(self) -> None:
        for name, cap in (
            ("iterations", 10_000_000),
            ("batch_size", 1_000_000),
            ("mc_samples", 100_000),
            ("log_every", 10_000_000),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= cap:
                raise ValueError(f"{name} must be an integer in [1, {cap}], got {v!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be a finite number > 0, got {self.lr}")
        if not (self.weight_decay >= 0 and math.isfinite(self.weight_decay)):
            raise ValueError(f"weight_decay must be a finite number >= 0, got {self.weight_decay}")
        if self.kl_warmup_iters < 0 or self.kl_ramp_iters < 0:
            raise ValueError("KL warm-up and ramp lengths must be >= 0")
        if not (self.free_bits >= 0 and math.isfinite(self.free_bits)):  # NaN fails both comparisons
            raise ValueError(f"free_bits must be a finite number >= 0 (nats; 0 = off), got {self.free_bits}")
        if self.grad_clip is not None and not (self.grad_clip > 0 and math.isfinite(self.grad_clip)):
            raise ValueError(f"grad_clip must be a finite number > 0 or None, got {self.grad_clip}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")

    def kl_weight(self, iteration: int) -> float:
        """beta(it): 0 during warm-up, then linear to 1 over the ramp, then 1."""
        if iteration < self.kl_warmup_iters:
            return 0.0
        if self.kl_ramp_iters == 0:
            return 1.0
        return min(1.0, (iteration - self.kl_warmup_iters + 1) / self.kl_ramp_iters)

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown TrainConfig fields {sorted(unknown)}")
        return cls(**d)


@dataclass(frozen=True)
class Preset:
    model: ModelConfig
    train: TrainConfig
    description: str = ""


_CPU_MODEL = ModelConfig(
    freeze_backbone=True, image_size=128, resize_shorter=128, hidden_dim=256, encoder_hidden_dim=256
)
_CPU_TRAIN = TrainConfig(
    iterations=2000,
    batch_size=64,
    lr=1e-3,
    mc_samples=8,
    kl_warmup_iters=0,
    kl_ramp_iters=600,
    free_bits=2.0,
    lr_schedule="cosine",
    grad_clip=10.0,
    augment=False,
    cache_features=True,
    log_every=250,
)

_PAPER_CPU_MODEL = ModelConfig(
    backbone="efficientnet_lite0", pretrained=True, freeze_backbone=True, image_size=128, resize_shorter=128
)
_PAPER_CPU_TRAIN = TrainConfig(augment=False, cache_features=True)  # every other field is the paper's

PRESETS: dict[str, Preset] = {
    "paper": Preset(
        ModelConfig(pretrained=True),
        TrainConfig(),
        "every number of the paper: ImageNet ResNet-18 (fine-tuned; torchvision's weights: downloaded once or "
        "placed in torch's hub cache), 244 px crops, MLPs 5x512, K=100, AdamW 1e-4 / 1e-2, batch 128, 30k "
        "iterations, KL weight 0 for 10k then ramp over 10k",
    ),
    "paper-lite": Preset(
        ModelConfig(backbone="efficientnet_lite0", pretrained=True),
        TrainConfig(),
        "the paper's recipe with the ImageNet EfficientNet-Lite0 backbone, whose weights are installed with "
        "this package (offline) instead of ResNet-18's; everything else as 'paper'",
    ),
    "cpu": Preset(
        _CPU_MODEL.replace(backbone="efficientnet_lite0", pretrained=True),
        _CPU_TRAIN,
        "2-core CPU: frozen ImageNet EfficientNet-Lite0 (offline weights) at 128 px with cached features, "
        "MLPs 5x256, K=8, AdamW 1e-3 cosine, 2000 iterations, free bits 2 nats (docs/method.md, 'Presets', says why)",
    ),
    "paper-cpu": Preset(
        _PAPER_CPU_MODEL,
        _PAPER_CPU_TRAIN,
        "the paper's training schedule exactly (AdamW 1e-4 / 1e-2, constant rate, batch 128, 30k iterations, "
        "K=100, KL weight 0 for 10k then ramp over 10k, no free bits, no clipping) and its MLPs 5x512, on "
        "frozen, cached ImageNet EfficientNet-Lite0 features at 128 px (no augmentation: features are cached)",
    ),
    "paper-cpu-mc8": Preset(
        _PAPER_CPU_MODEL,
        _PAPER_CPU_TRAIN.replace(mc_samples=8),
        "'paper-cpu' with K=8 Monte Carlo samples instead of 100 (the sample count only changes the "
        "gradient's variance): about a twelfth of the decoder rows per iteration",
    ),
    "cpu-random": Preset(
        _CPU_MODEL,
        _CPU_TRAIN,
        "the cpu preset with the frozen, seeded, randomly initialised ResNet-18 of every number before "
        "version 0.2 (no pretrained weights)",
    ),
    "tiny": Preset(
        ModelConfig(
            backbone="small_cnn",
            freeze_backbone=True,
            image_size=32,
            resize_shorter=32,
            hidden_dim=64,
            num_layers=3,
            skip_layer=2,
        ),
        TrainConfig(
            iterations=200,
            batch_size=32,
            lr=3e-3,
            mc_samples=4,
            kl_warmup_iters=0,
            kl_ramp_iters=50,
            free_bits=0.0,
            lr_schedule="cosine",
            augment=False,
            cache_features=True,
            log_every=50,
        ),
        "unit tests: small CNN, 32 px, MLPs 3x64",
    ),
}


def get_preset(name: str) -> Preset:
    """The named :class:`Preset`; ``ValueError`` listing the names for an unknown one."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None
