"""Image-space OOD effects as data, and the per-frame render conditions that carry them.

A frame's :class:`RenderConditions` is everything besides the pose that decides its pixels: the
``light_scale`` the backends shade with, and an image ``effect`` (a name of :data:`IMAGE_EFFECTS`,
or ``"none"``) at a ``level`` with a per-frame ``seed``. :class:`synth_scenes.Renderer` renders the
clean image with the light scale, then applies the effect to the *output* image with
:func:`apply_effect`, so the effect is the same function for the ``lean`` and the ``pyrender``
backend. Each effect is registered once, as an :class:`ImageEffect`, and becomes an OOD family of kind
``"image"`` in :data:`synth_scenes.ood.OOD_FAMILIES` (level unit, in-distribution level, default
levels; the distance along the axis is the level itself, in the level's unit).

Pixel convention: an effect works on the rendered sRGB-encoded image as float64 grey levels in
[0, 255] (H, W, 3), no linearisation; :func:`apply_effect` rounds the result half-to-even
(``np.rint``) and clips it to uint8. At the in-distribution level the image is returned unchanged
(byte-identical to the clean render). Effects use NumPy only, in a fixed order of operations, so they
do not depend on the thread count; random effects draw from
``np.random.default_rng(SeedSequence([name_code(effect), seed]))``: the same seed gives the same bytes.

| effect | level (unit) | in distribution | what it does |
|---|---|---|---|
| ``blur`` | Gaussian sigma, pixels (``"px"``) | 0 | defocus: separable Gaussian, radius ⌈3σ⌉, edges reflected |
| ``noise`` | read-noise sigma, grey levels of 255 (``"grey"``) | 0 | ``I + σ·sqrt(1 + I/255)·z``, z ~ N(0, 1), seeded |
| ``occlusion`` | covered fraction of the view (``"fraction"``) | 0 | a flat plane from a seeded side, depth 0.15 m |
| ``appearance`` | re-colouring strength in [0, 1] (``"fraction"``) | 0 | the floor (found from depth) re-tiled blue/yellow |
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .lighting import check_light_scale

__all__ = [
    "NO_EFFECT",
    "RenderConditions",
    "EffectContext",
    "ImageEffect",
    "IMAGE_EFFECTS",
    "apply_effect",
    "as_conditions",
    "frame_seed",
    "name_code",
]

NO_EFFECT = "none"
"""The ``effect`` of a frame rendered without an image effect."""

_SEED_HIGH = 2**63


def name_code(name: str) -> int:
    """A stable 32-bit code of ``name``: the first 4 bytes of its SHA-256 (big-endian)."""
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:4], "big")


def frame_seed(*codes: int) -> int:
    """A 63-bit seed from non-negative integer ``codes`` (e.g. dataset seed, family code, level code,
    frame index) through ``np.random.SeedSequence``: stable across processes and platforms."""
    state = np.random.SeedSequence([int(c) for c in codes]).generate_state(2, np.uint32)
    return (int(state[0]) << 31 | int(state[1]) >> 1) % _SEED_HIGH


@dataclass(frozen=True)
class EffectContext:
    """What an effect may use besides the image: ``depth`` float32 (H, W) z-depth in metres (0 = no
    hit; ``None`` unless the effect ``needs_depth``), the camera ``world_from_cam`` (4, 4) (OpenGL axes),
    the intrinsics ``K`` (3, 3) (pixel centres at integers) and the frame's ``light_scale``."""

    depth: np.ndarray | None
    world_from_cam: np.ndarray
    K: np.ndarray
    light_scale: float = 1.0


EffectFn = Callable[[np.ndarray, float, np.random.Generator, EffectContext], tuple[np.ndarray, np.ndarray | None]]
"""``fn(rgb, level, rng, ctx) -> (rgb, depth)``: ``rgb`` float64 (H, W, 3) grey levels in [0, 255],
a level above the in-distribution one; returns the new float image and the new depth (``None``: the
depth is unchanged)."""


@dataclass(frozen=True)
class ImageEffect:
    """One graded image-space effect (registered in :data:`IMAGE_EFFECTS`).

    Attributes:
        name: registry key, also the OOD family's name.
        unit: unit of the level (and of the distance along the axis), e.g. ``"px"``.
        description: one line for help output.
        default_levels: graded levels, first = ``in_distribution_level`` (0).
        max_level: the largest valid level (inclusive).
        fn: the effect (:data:`EffectFn`).
        needs_depth: whether ``fn`` reads ``ctx.depth`` (the renderer then draws depth for it).
        in_distribution_level: the level that leaves the image unchanged (0).
    """

    name: str
    unit: str
    description: str
    default_levels: tuple[float, ...]
    max_level: float
    fn: EffectFn
    needs_depth: bool = False
    in_distribution_level: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier() or self.name == NO_EFFECT:
            raise ValueError(f"image effect name must be an identifier other than {NO_EFFECT!r}, got {self.name!r}")
        if not (math.isfinite(self.max_level) and self.max_level > self.in_distribution_level):
            raise ValueError(f"max_level of {self.name!r} must be finite and above the in-distribution level")
        object.__setattr__(self, "default_levels", tuple(self.check_level(v) for v in self.default_levels))

    def check_level(self, level: float) -> float:
        """``level`` as a float, or a one-line ``ValueError``: a finite number in [0, ``max_level``]."""
        if isinstance(level, bool) or not isinstance(level, (int, float, np.integer, np.floating)):
            raise ValueError(f"{self.name} level must be a number, got {type(level).__name__}")
        value = float(level)
        if not (math.isfinite(value) and self.in_distribution_level <= value <= self.max_level):
            raise ValueError(
                f"{self.name} level must be a finite number in [{self.in_distribution_level:g}, "
                f"{self.max_level:g}] ({self.unit}), got {level!r}"
            )
        return value

    def is_in_distribution(self, level: float) -> bool:
        return abs(float(level) - self.in_distribution_level) <= 1e-9


# ---------------------------------------------------------------------- the effects


def _gaussian_blur(rgb: np.ndarray, sigma: float, rng: np.random.Generator, ctx: EffectContext):
    """Defocus: a separable Gaussian of standard deviation ``sigma`` px, radius ⌈3σ⌉, edges reflected
    (rows, then columns; float64 sums in a fixed order)."""
    r = int(math.ceil(3.0 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    h, w = rgb.shape[:2]
    pad = np.pad(rgb, ((r, r), (0, 0), (0, 0)), mode="symmetric")
    rows = sum(k[j] * pad[j : j + h] for j in range(2 * r + 1))
    pad = np.pad(rows, ((0, 0), (r, r), (0, 0)), mode="symmetric")
    return sum(k[j] * pad[:, j : j + w] for j in range(2 * r + 1)), None


def _sensor_noise(rgb: np.ndarray, sigma: float, rng: np.random.Generator, ctx: EffectContext):
    """Read noise plus shot noise: ``I + sigma * sqrt(1 + I / 255) * z``, z ~ N(0, 1) per pixel and
    channel (read noise ``sigma`` grey levels at black, shot noise of variance ``sigma**2 * I / 255``)."""
    z = rng.standard_normal(rgb.shape)
    return rgb + sigma * np.sqrt(1.0 + rgb / 255.0) * z, None


OCCLUDER_RGB = (92.0, 80.0, 68.0)
"""Grey levels of the occluder at full light (scaled by the frame's light scale)."""
OCCLUDER_DEPTH_M = 0.15
"""z-depth of the occluder (metres): a plane parallel to the image, just beyond the near plane."""


def _occlusion(rgb: np.ndarray, fraction: float, rng: np.random.Generator, ctx: EffectContext):
    """A flat plane in front of the camera entering from one side (left, right, top or bottom, drawn
    from ``rng``) and covering ``round(fraction * side)`` columns or rows: :data:`OCCLUDER_RGB` times
    the light scale, depth :data:`OCCLUDER_DEPTH_M`."""
    side = int(rng.integers(4))
    h, w = rgb.shape[:2]
    n = int(round(fraction * (w if side < 2 else h)))
    mask = np.zeros((h, w), dtype=bool)
    if n:
        sl = [np.s_[:, :n], np.s_[:, w - n :], np.s_[:n, :], np.s_[h - n :, :]][side]
        mask[sl] = True
    out = rgb.copy()
    out[mask] = np.asarray(OCCLUDER_RGB) * ctx.light_scale
    depth = None
    if ctx.depth is not None:
        depth = ctx.depth.copy()
        depth[mask] = OCCLUDER_DEPTH_M
    return out, depth


FLOOR_Y = 0.0
"""World height of the floor (every family: ``synth_scenes.geometry``'s convention, floor at y = 0)."""
FLOOR_TOLERANCE_M = 0.02
"""A pixel is floor when its back-projected point lies within this height of :data:`FLOOR_Y`."""
FLOOR_TILE_M = 0.5
_LUMA = np.array([0.299, 0.587, 0.114])
FLOOR_TINTS = (
    np.array([0.25, 0.45, 1.0]) * (1.3 / float(np.sum(_LUMA * [0.25, 0.45, 1.0]))),
    np.array([1.0, 0.85, 0.25]) * (0.7 / float(np.sum(_LUMA * [1.0, 0.85, 0.25]))),
)
"""The new floor's two colours (a blue and a yellow, luminance 1.3 and 0.7 times the old floor's)."""


def _floor_retexture(rgb: np.ndarray, strength: float, rng: np.random.Generator, ctx: EffectContext):
    """Appearance change: the floor re-tiled as a world-fixed checkerboard of :data:`FLOOR_TINTS`
    (tiles of :data:`FLOOR_TILE_M` on x and z, so consistent between views), keeping the shading
    (luminance ``0.299 R + 0.587 G + 0.114 B`` times the tint); ``strength`` blends old -> new."""
    h, w = rgb.shape[:2]
    z = ctx.depth.astype(np.float64)
    v, u = np.mgrid[:h, :w].astype(np.float64)
    K = ctx.K
    # back-projection to OpenGL camera axes (x right, y up, looking along -z), image rows point down
    p_cam = ((u - K[0, 2]) / K[0, 0] * z, -(v - K[1, 2]) / K[1, 1] * z, -z)
    R, t = ctx.world_from_cam[:3, :3], ctx.world_from_cam[:3, 3]
    # world point = R p_cam + t, written out (no BLAS call: the same sums whatever the thread count)
    x, y, zw = (R[i, 0] * p_cam[0] + R[i, 1] * p_cam[1] + R[i, 2] * p_cam[2] + t[i] for i in range(3))
    floor = (z > 0) & (np.abs(y - FLOOR_Y) < FLOOR_TOLERANCE_M)
    parity = (np.floor(x / FLOOR_TILE_M) + np.floor(zw / FLOOR_TILE_M)) % 2
    tint = np.where(parity[..., None] == 0, FLOOR_TINTS[0], FLOOR_TINTS[1])
    luma = _LUMA[0] * rgb[..., 0] + _LUMA[1] * rgb[..., 1] + _LUMA[2] * rgb[..., 2]
    new = luma[..., None] * tint
    out = rgb.copy()
    out[floor] += strength * (new[floor] - rgb[floor])
    return out, None


_EFFECTS: tuple[ImageEffect, ...] = (
    ImageEffect(
        "blur",
        "px",
        "defocus blur: a Gaussian of sigma `level` pixels",
        (0.0, 0.5, 1.0, 2.0, 4.0),
        32.0,
        _gaussian_blur,
    ),
    ImageEffect(
        "noise",
        "grey",
        "sensor noise: Gaussian read noise of sigma `level` grey levels plus shot noise",
        (0.0, 2.0, 5.0, 10.0, 20.0),
        128.0,
        _sensor_noise,
    ),
    ImageEffect(
        "occlusion",
        "fraction",
        "a foreground plane covering the fraction `level` of the view from a random side",
        (0.0, 0.1, 0.2, 0.35, 0.5),
        1.0,
        _occlusion,
    ),
    ImageEffect(
        "appearance",
        "fraction",
        "the floor re-textured (a new tiling the map never saw), blended with strength `level`",
        (0.0, 0.25, 0.5, 0.75, 1.0),
        1.0,
        _floor_retexture,
        needs_depth=True,
    ),
)

IMAGE_EFFECTS: dict[str, ImageEffect] = {e.name: e for e in _EFFECTS}
"""Registered image effects, in order (each is also the OOD family of the same name)."""


# ---------------------------------------------------------------------- conditions and application


@dataclass(frozen=True)
class RenderConditions:
    """The non-pose render knobs of one frame: ``light_scale`` in (0, 1], an image ``effect`` (a name
    of :data:`IMAGE_EFFECTS` or ``"none"``) at ``level`` (its unit; 0 for ``"none"``) with a
    per-frame ``seed`` in [0, 2**63). The default is the clean, fully lit render."""

    light_scale: float = 1.0
    effect: str = NO_EFFECT
    level: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "light_scale", check_light_scale(self.light_scale))
        if self.effect == NO_EFFECT:
            if self.level != 0:
                raise ValueError(f"effect 'none' takes level 0, got {self.level!r}")
            object.__setattr__(self, "level", 0.0)
        else:
            object.__setattr__(self, "level", get_effect(self.effect).check_level(self.level))
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < _SEED_HIGH:
            raise ValueError(f"render seed must be an integer in [0, 2**63), got {seed!r}")
        object.__setattr__(self, "seed", int(seed))

    def record(self) -> dict[str, object]:
        """The manifest fields of the effect (:data:`synth_scenes.dataset.EFFECT_META`): ``{}`` without
        one (``"none"``), else ``effect``, ``effect_level`` and ``effect_seed``."""
        if self.effect == NO_EFFECT:
            return {}
        return {"effect": self.effect, "effect_level": self.level, "effect_seed": self.seed}

    @property
    def has_effect(self) -> bool:
        """Whether the image effect changes the clean render (an effect above its in-distribution level)."""
        return self.effect != NO_EFFECT and not get_effect(self.effect).is_in_distribution(self.level)

    @property
    def needs_depth(self) -> bool:
        return self.has_effect and get_effect(self.effect).needs_depth


def get_effect(name: str) -> ImageEffect:
    """The registered effect ``name``; ``ValueError`` listing the registered names otherwise."""
    effect = IMAGE_EFFECTS.get(name) if isinstance(name, str) else None
    if effect is None:
        raise ValueError(f"unknown image effect {name!r}; choose from {[NO_EFFECT, *IMAGE_EFFECTS]}")
    return effect


def as_conditions(values) -> list[RenderConditions]:
    """(N,) light scales (floats in (0, 1]) or N :class:`RenderConditions` -> a list of N conditions
    (a light scale becomes the conditions of that light scale alone, no effect)."""
    if isinstance(values, RenderConditions):
        raise ValueError("as_conditions needs a sequence of light scales or RenderConditions, got one RenderConditions")
    return [v if isinstance(v, RenderConditions) else RenderConditions(light_scale=float(v)) for v in values]


def apply_effect(
    rgb: np.ndarray, conditions: RenderConditions, ctx: EffectContext
) -> tuple[np.ndarray, np.ndarray | None]:
    """Apply ``conditions``' image effect to a rendered ``rgb`` uint8 (H, W, 3). -> (rgb uint8, depth).

    Without an effect (``"none"`` or the in-distribution level) ``rgb`` and ``ctx.depth`` come back
    unchanged (the same objects). Otherwise the effect runs on float64 grey levels and the result is
    rounded half-to-even and clipped to [0, 255]; the depth is the effect's (e.g. an occluder's) or
    ``ctx.depth``.
    """
    if not conditions.has_effect:
        return rgb, ctx.depth
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"apply_effect needs an RGB uint8 (H, W, 3) image, got {rgb.dtype} {rgb.shape}")
    effect = get_effect(conditions.effect)
    if effect.needs_depth and (ctx.depth is None or ctx.depth.shape != rgb.shape[:2]):
        raise ValueError(f"image effect {effect.name!r} needs the depth (H, W) of the image")
    rng = np.random.default_rng(np.random.SeedSequence([name_code(effect.name), conditions.seed]))
    out, depth = effect.fn(rgb.astype(np.float64), conditions.level, rng, ctx)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8), (ctx.depth if depth is None else depth)
