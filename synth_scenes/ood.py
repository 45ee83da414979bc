"""Out-of-distribution (OOD) families as data, defined once for generation, evaluation and the env.

An :class:`OODFamily` says what one graded OOD axis is: how a level maps to a camera pose, a
light scale or an image effect (its :meth:`OODFamily.conditions`), which level is in distribution, the default levels, the per-frame distance along
the axis and its unit, and a seed code derived from the name (so adding a family never changes
the samples of another). :data:`OOD_FAMILIES` holds the registered ones, in a fixed order:

| name | kind | level (unit) | in distribution | distance along the axis |
|---|---|---|---|---|
| ``lateral`` | offset | sideways offset, metres (``"m"``) | 0 | ``distance_m`` (m) |
| ``height`` | offset | vertical offset, metres | 0 | ``distance_m`` (m) |
| ``yaw`` | offset | rotation about the vertical, radians (``"rad"``) | 0 | ``distance_deg`` (deg) |
| ``pitch`` | offset | up/down tilt, radians | 0 | ``distance_deg`` (deg) |
| ``light`` | light | light scale in (0, 1] (``"scale"``) | 1 | ``|ln light_scale|`` |
| ``unseen`` | region | metres beyond the mapped extent | 0 | ``distance_m`` (m) |
| one per :data:`synth_scenes.image_ood.IMAGE_EFFECTS` | image | the effect's level (its unit) | 0 | the level |

``distance_m`` / ``distance_deg`` are :func:`synth_scenes.distance_to_trajectory`'s outputs. Offset
levels are magnitudes: scenes draw a random sign per pose and call :meth:`OODFamily.apply` with the
signed level. Image families are in-distribution poses rendered with an image-space effect (see
:mod:`synth_scenes.image_ood`): a new one is one :class:`~synth_scenes.image_ood.ImageEffect` entry there.
Frames outside any OOD set (train and test frames) carry ``ood_family == "none"``,
which :func:`ood_labels` and :func:`axis_distance` treat as in distribution (see :data:`NOT_OOD`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .image_ood import IMAGE_EFFECTS, RenderConditions, frame_seed, name_code
from .lighting import check_light_scale
from .trajectory import PathPoints

__all__ = [
    "OODFamily",
    "OOD_FAMILIES",
    "OOD_KINDS",
    "NOT_OOD",
    "get_ood_family",
    "ood_labels",
    "axis_distance",
    "name_code",
]

OOD_KINDS = ("offset", "region", "light", "image")
"""``offset``: a signed offset from a mapped pose; ``region``: poses beyond the mapped extent;
``light``: in-distribution poses rendered with scaled lighting; ``image``: in-distribution poses with
an image-space effect applied to the render."""

_OFFSET_AXES = ("lateral", "vertical", "yaw", "pitch")
_LEVEL_UNITS = ("m", "rad", "scale")
_DISTANCE_UNITS = ("m", "deg", "|ln s|")
_IMAGE_UNITS = tuple(dict.fromkeys(e.unit for e in IMAGE_EFFECTS.values()))
"""Units of image families (level and distance alike): those of the registered effects."""
_ATOL = 1e-9  # levels closer than this to the in-distribution level are in distribution

NOT_OOD = frozenset({"none", "test", "train", ""})
"""``ood_family`` values of frames outside any OOD set (never OOD, distance 0)."""


@dataclass(frozen=True)
class OODFamily:
    """One graded OOD axis.

    Attributes:
        name: registry key (``"lateral"``, ``"height"``, ``"yaw"``, ``"pitch"``, ``"light"``, ``"unseen"``).
        kind: one of :data:`OOD_KINDS`.
        unit: unit of ``level``: ``"m"`` (lateral, height, unseen), ``"rad"`` (yaw, pitch) or
            ``"scale"`` (light: a dimensionless light scale in (0, 1]).
        description: one line for help output.
        in_distribution_level: the level that equals the test distribution (0.0; light: 1.0).
        default_levels: graded levels, first = ``in_distribution_level``, in order of growing
            distance (scenes may override them per family, e.g. the room's lateral levels).
        distance_unit: unit of :meth:`distance` and :meth:`level_distance`: ``"m"``, ``"deg"``
            (yaw, pitch: levels are radians, distances degrees) or ``"|ln s|"`` (light).
        offset_axis: for ``kind == "offset"``: ``"lateral"`` (along the path's lateral unit
            vector), ``"vertical"``, ``"yaw"`` or ``"pitch"``; ``None`` otherwise.
        effect: for ``kind == "image"``: the name of its :data:`~synth_scenes.image_ood.IMAGE_EFFECTS`
            entry (levels, unit and distance are the effect's level); ``None`` otherwise.
    """

    name: str
    kind: str
    unit: str
    description: str
    in_distribution_level: float
    default_levels: tuple[float, ...]
    distance_unit: str
    offset_axis: str | None = None
    effect: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"OOD family name must be an identifier, got {self.name!r}")
        if self.name in NOT_OOD:
            raise ValueError(f"OOD family name {self.name!r} is reserved for non-OOD frames ({sorted(NOT_OOD)})")
        if self.kind not in OOD_KINDS:
            raise ValueError(f"OOD family kind must be one of {OOD_KINDS}, got {self.kind!r}")
        units, distance_units = (
            (_IMAGE_UNITS, _IMAGE_UNITS) if self.kind == "image" else (_LEVEL_UNITS, _DISTANCE_UNITS)
        )
        if self.unit not in units:
            raise ValueError(f"OOD family unit must be one of {units} for kind {self.kind!r}, got {self.unit!r}")
        if self.distance_unit not in distance_units:
            raise ValueError(
                f"OOD distance_unit must be one of {distance_units} for kind {self.kind!r}, got {self.distance_unit!r}"
            )
        if (self.kind == "offset") != (self.offset_axis is not None) or (
            self.offset_axis is not None and self.offset_axis not in _OFFSET_AXES
        ):
            raise ValueError(
                f"offset_axis must be one of {_OFFSET_AXES} for kind 'offset' only, got {self.offset_axis!r}"
            )
        if (self.kind == "light") != (self.unit == "scale"):
            raise ValueError(f"unit 'scale' goes with kind 'light' only (family {self.name!r})")
        if (self.kind == "image") != (self.effect is not None) or (
            self.effect is not None and (self.effect not in IMAGE_EFFECTS or self.distance_unit != self.unit)
        ):
            raise ValueError(
                f"effect must name one of {list(IMAGE_EFFECTS)} (distance_unit = unit) for kind 'image' only, "
                f"got {self.effect!r} (family {self.name!r})"
            )
        object.__setattr__(self, "in_distribution_level", self.check_level(self.in_distribution_level))
        levels = tuple(self.check_level(v) for v in self.default_levels)
        if not levels or not self.is_in_distribution(levels[0]):
            raise ValueError(
                f"default_levels of {self.name!r} must start with {self.in_distribution_level}, got {levels}"
            )
        object.__setattr__(self, "default_levels", levels)

    # ------------------------------------------------------------------ levels
    @property
    def seed_code(self) -> int:
        """Stable from the name (first 4 bytes of SHA-256), never from the registry position."""
        return name_code(self.name)

    def check_level(self, level: float) -> float:
        """``level`` as a float, or ``ValueError``: light needs (0, 1], an image family its effect's
        range, the others a finite number >= 0."""
        if isinstance(level, bool) or not isinstance(level, (int, float, np.integer, np.floating)):
            raise ValueError(f"{self.name} level must be a number, got {_one_line(level)}")
        if self.kind == "light":
            return check_light_scale(level)
        if self.kind == "image":
            return IMAGE_EFFECTS[self.effect].check_level(level)
        value = float(level)
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"{self.name} level must be a finite number >= 0 ({self.unit}), got {level!r}")
        return value

    def is_in_distribution(self, level: float | np.ndarray) -> bool | np.ndarray:
        """Whether ``level`` (scalar or array) is the in-distribution level (within 1e-9)."""
        inside = np.isclose(np.asarray(level, dtype=float), self.in_distribution_level, rtol=0.0, atol=_ATOL)
        return bool(inside) if np.ndim(inside) == 0 else inside

    def light_scale(self, level: float) -> float:
        """The render-time light scale of ``level``: the level itself for ``light``, else 1.0."""
        level = self.check_level(level)
        return level if self.kind == "light" else 1.0

    def conditions(self, level: float, seed: int = 0) -> RenderConditions:
        """The :class:`~synth_scenes.image_ood.RenderConditions` of a frame at ``level``: the light scale
        for ``light``, the effect at ``level`` with the frame's ``seed`` for ``image``, else the clean render."""
        level = self.check_level(level)
        if self.kind == "image":
            return RenderConditions(effect=self.effect, level=level, seed=seed)
        return RenderConditions(light_scale=self.light_scale(level))

    def frame_conditions(self, level: float, n: int, *codes: int) -> list[RenderConditions]:
        """:meth:`conditions` of ``n`` frames at ``level``; frame ``j``'s seed is
        ``frame_seed(*codes, seed_code, code of the level's value, j)`` (``codes``: e.g. the dataset
        seed), so it depends on the family's name, the level and the frame, never on list positions."""
        level = self.check_level(level)
        level_code = name_code(float(level).hex())
        return [self.conditions(level, frame_seed(*codes, self.seed_code, level_code, j)) for j in range(int(n))]

    def level_distance(self, level: float | np.ndarray) -> np.ndarray:
        """Nominal distance of ``level`` from the in-distribution level, in :attr:`distance_unit`
        (metres; degrees for radian levels; ``|ln s|`` for light; the level's unit for image families).
        0 at the in-distribution level."""
        lv = np.asarray(level, dtype=float)
        if self.kind == "light":
            return np.abs(np.log(lv))
        d = np.abs(lv - self.in_distribution_level)
        return np.rad2deg(d) if self.unit == "rad" else d

    def far_levels(self, levels: Sequence[float]) -> tuple[float, ...]:
        """The farther half (⌈k/2⌉ of the k distinct OOD levels) of ``levels``, nearest first.

        In-distribution levels are left out; "farther" is by :meth:`level_distance`, so for light
        the smallest scales are the farthest.
        """
        ood = sorted({float(v) for v in levels if not self.is_in_distribution(v)}, key=self.level_distance)
        return tuple(ood[len(ood) // 2 :])

    # ------------------------------------------------------------------ poses and distances
    def apply(self, points: PathPoints, signed_level: float | np.ndarray) -> PathPoints:
        """Offset nominal camera states (n poses) by ``signed_level`` (scalar or (n,)) along this axis.

        lateral: ``position += lateral * level`` (m); vertical: ``position.y += level`` (m);
        yaw / pitch: ``yaw / pitch += level`` (rad). Only for ``kind == "offset"``.
        """
        if self.kind != "offset":
            raise ValueError(f"apply() is for offset families; {self.name!r} is kind {self.kind!r}")
        n = len(points.yaw)
        lv = np.broadcast_to(np.asarray(signed_level, dtype=float), (n,))
        if not np.all(np.isfinite(lv)):
            raise ValueError(f"{self.name} signed levels must be finite")
        pos, yaw, pitch = points.position.copy(), points.yaw.copy(), points.pitch.copy()
        if self.offset_axis == "lateral":
            pos += points.lateral * lv[:, None]
        elif self.offset_axis == "vertical":
            pos[:, 1] += lv
        elif self.offset_axis == "yaw":
            yaw += lv
        else:
            pitch += lv
        return PathPoints(pos, yaw, pitch, points.lateral)

    def distance(self, *, distance_m, distance_deg, light_scale, level=None) -> np.ndarray:
        """Per-frame distance (N,) along this axis, in :attr:`distance_unit`: ``distance_m`` (m),
        ``distance_deg`` (deg), ``|ln light_scale|`` or, for image families, :meth:`level_distance` of
        ``level`` (needed there); inputs are (N,) arrays or scalars."""
        if self.kind == "image":
            if level is None:
                raise ValueError(f"the distance along image family {self.name!r} needs the frames' level")
            return self.level_distance(level)
        if self.distance_unit == "m":
            return np.asarray(distance_m, dtype=float)
        if self.distance_unit == "deg":
            return np.asarray(distance_deg, dtype=float)
        s = np.asarray(light_scale, dtype=float)
        if np.any(~(s > 0)):
            raise ValueError("light_scale must be > 0 for the light distance |ln s|")
        return np.abs(np.log(s))


OOD_FAMILIES: dict[str, OODFamily] = {
    f.name: f
    for f in (
        OODFamily(
            "lateral",
            "offset",
            "m",
            "sideways offset from the mapped path (corridor: x; room: radial; hall: z), random sign",
            0.0,
            (0.0, 0.25, 0.5, 0.75, 1.0),
            "m",
            "lateral",
        ),
        OODFamily(
            "height", "offset", "m", "vertical offset, random sign", 0.0, (0.0, 0.2, 0.4, 0.6, 0.8), "m", "vertical"
        ),
        OODFamily(
            "yaw",
            "offset",
            "rad",
            "rotation about the vertical, random sign",
            0.0,
            (0.0, 0.1, 0.2, 0.4, 0.8),
            "deg",
            "yaw",
        ),
        OODFamily(
            "pitch", "offset", "rad", "up/down tilt, random sign", 0.0, (0.0, 0.1, 0.2, 0.3, 0.5), "deg", "pitch"
        ),
        OODFamily(
            "light",
            "light",
            "scale",
            "in-distribution poses rendered with every light intensity scaled",
            1.0,
            (1.0, 0.7, 0.5, 0.3, 0.15),
            "|ln s|",
        ),
        OODFamily(
            "unseen",
            "region",
            "m",
            "poses beyond the mapped extent by `level` metres (same structure, never mapped)",
            0.0,
            (0.0, 1.0, 2.0, 4.0, 8.0),
            "m",
        ),
        *(
            OODFamily(
                e.name, "image", e.unit, e.description, e.in_distribution_level, e.default_levels, e.unit, None, e.name
            )
            for e in IMAGE_EFFECTS.values()
        ),
    )
}
"""Registered OOD families, in order: lateral, height, yaw, pitch, light, unseen, then one per image
effect of :data:`~synth_scenes.image_ood.IMAGE_EFFECTS`."""


def get_ood_family(name: str) -> OODFamily:
    """The registered family ``name``; ``ValueError`` listing the registered names otherwise."""
    try:
        return OOD_FAMILIES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown OOD family {_one_line(name)}; choose from {list(OOD_FAMILIES)}") from None


def _one_line(value: object) -> str:
    """``repr(value)`` on one line (numpy prints long arrays on several), at most 80 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


def _family_index(ood_family: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Unique family names (K,) and the index (N,) of each frame's name."""
    names = np.asarray(ood_family, dtype=object).astype(str)
    if names.ndim != 1:
        raise ValueError(f"ood_family must be a 1-D sequence of names, got shape {names.shape}")
    uniq, inv = np.unique(names, return_inverse=True)
    for u in uniq:
        if u not in NOT_OOD:
            get_ood_family(str(u))  # raises for unknown names
    return uniq, inv


def ood_labels(ood_family: Sequence[str], level: Sequence[float]) -> np.ndarray:
    """(N,) bool: True where a frame belongs to a registered OOD family at a level that is not
    in distribution. ``"none"``, ``"test"``, ``"train"`` and ``""`` are never OOD; an unknown
    family name raises ``ValueError``."""
    uniq, inv = _family_index(ood_family)
    lv = np.asarray(level, dtype=float)
    if lv.shape != inv.shape:
        raise ValueError(f"ood_family and level must have the same length, got {inv.shape} and {lv.shape}")
    out = np.zeros(len(inv), dtype=bool)
    for k, name in enumerate(uniq):
        if name in NOT_OOD:
            continue
        sel = inv == k
        out[sel] = ~np.asarray(get_ood_family(name).is_in_distribution(lv[sel]), dtype=bool)
    return out


def axis_distance(ood_family: Sequence[str], distance_m, distance_deg, light_scale, level=None) -> np.ndarray:
    """(N,) float: each frame's distance along its own family's axis (:meth:`OODFamily.distance`),
    0 for frames outside any OOD set (``"none"``, ``"test"``, ``"train"``, ``""``).

    ``distance_m``, ``distance_deg``, ``light_scale``, ``level``: (N,) arrays (or scalars); ``level``
    is needed only where an image family is present."""
    uniq, inv = _family_index(ood_family)
    n = len(inv)
    d_m = np.broadcast_to(np.asarray(distance_m, dtype=float), (n,))
    d_deg = np.broadcast_to(np.asarray(distance_deg, dtype=float), (n,))
    ls = np.broadcast_to(np.asarray(light_scale, dtype=float), (n,))
    lv = None if level is None else np.broadcast_to(np.asarray(level, dtype=float), (n,))
    out = np.zeros(n)
    for k, name in enumerate(uniq):
        if name in NOT_OOD:
            continue
        sel = inv == k
        out[sel] = get_ood_family(name).distance(
            distance_m=d_m[sel], distance_deg=d_deg[sel], light_scale=ls[sel], level=None if lv is None else lv[sel]
        )
    return out
