"""``SceneParams``: the frozen, validated parameter dataclass every scene family extends."""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

__all__ = ["SceneParams", "param"]


def param(default: Any, doc: str) -> Any:
    """A dataclass field with a default and a one-line ``doc`` (shown by ``synth-scenes list``)."""
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default=value, metadata={"doc": doc})
    return field(default=default, metadata={"doc": doc})


def _coerce(name: str, hint: Any, value: Any) -> Any:
    """Coerce a JSON value to the annotated type, or raise ValueError naming the parameter."""
    origin = typing.get_origin(hint)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"scene param {name!r} must be true/false, got {value!r}")
    if hint is int:
        if isinstance(value, bool):
            raise ValueError(f"scene param {name!r} must be an integer, got {value!r}")
        if isinstance(value, int):
            return int(value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ValueError(f"scene param {name!r} must be an integer, got {value!r}")
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"scene param {name!r} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"scene param {name!r} must be finite, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"scene param {name!r} must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"scene param {name!r} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(name, args[0], v) for v in value)
        if len(value) != len(args):
            raise ValueError(f"scene param {name!r} must have {len(args)} values, got {len(value)}")
        return tuple(_coerce(name, a, v) for a, v in zip(args, value))
    return value


@dataclass(frozen=True)
class SceneParams:
    """Parameters shared by every family (families subclass and add their own).

    Values are validated in ``__post_init__``; use :meth:`from_dict` for JSON/CLI input.
    """

    landmarks: int = param(0, "number of distinct asymmetric landmarks breaking the symmetry (0 = fully ambiguous)")
    camera_height: float = param(1.6, "nominal camera height above the floor (m)")
    jitter_lateral: float = param(0.05, "std of the sideways jitter of trajectory poses (m)")
    jitter_height: float = param(0.03, "std of the height jitter (m)")
    jitter_yaw: float = param(0.03, "std of the yaw jitter (rad)")
    jitter_pitch: float = param(0.02, "std of the pitch jitter (rad)")
    jitter_roll: float = param(0.01, "std of the roll jitter (rad)")
    clearance: float = param(0.25, "minimum distance from a camera to walls, floor, ceiling and obstacles (m)")
    color_noise: float = param(0.05, "std of the per-tile/panel colour noise (periodic with the scene symmetry)")
    znear: float = param(0.05, "near clipping plane (m)")
    zfar: float = param(30.0, "far clipping plane (m)")

    PRESETS: ClassVar[dict[str, dict[str, Any]]] = {}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _coerce(f.name, self._hints()[f.name], getattr(self, f.name)))
        if self.landmarks < 0:
            raise ValueError(f"landmarks must be >= 0, got {self.landmarks}")
        for name in ("jitter_lateral", "jitter_height", "jitter_yaw", "jitter_pitch", "jitter_roll", "color_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.clearance <= 0:
            raise ValueError(f"clearance must be > 0, got {self.clearance}")
        if self.camera_height <= 0:
            raise ValueError(f"camera_height must be > 0, got {self.camera_height}")
        if not 0 < self.znear < self.zfar:
            raise ValueError(f"need 0 < znear < zfar, got znear={self.znear}, zfar={self.zfar}")

    @classmethod
    def _hints(cls) -> dict[str, Any]:
        return typing.get_type_hints(cls)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None = None) -> SceneParams:
        """Build from a (JSON) mapping; unknown names raise ``ValueError`` listing the valid ones."""
        data = dict(data or {})
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} parameter(s) {unknown}; valid: {sorted(names)}")
        return cls(**data)

    @classmethod
    def preset(cls, name: str) -> SceneParams:
        """A named parameter preset of this family."""
        if name not in cls.PRESETS:
            raise ValueError(f"unknown {cls.__name__} preset {name!r}; choose from {sorted(cls.PRESETS)}")
        return cls.from_dict(cls.PRESETS[name])

    def to_dict(self) -> dict[str, Any]:
        """All values as JSON types (tuples → lists)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = [list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v, tuple) else v
        return out

    @classmethod
    def describe(cls) -> list[tuple[str, str, Any, str]]:
        """(name, type, default, doc) of every parameter, for help output."""
        hints = cls._hints()
        rows = []
        for f in dataclasses.fields(cls):
            t = hints[f.name]
            tname = getattr(t, "__name__", str(t)) if typing.get_origin(t) is None else str(t)
            rows.append((f.name, tname, f.default, f.metadata.get("doc", "")))
        return rows
