"""``SceneConfig``: a scene as data (family, parameters, seed, lighting), JSON-able."""

from __future__ import annotations

import hashlib
import json
import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .families import FAMILIES
from .lighting import LIGHTING_PRESETS

__all__ = ["SceneConfig", "SCENE_PRESETS", "canonical_json"]


def canonical_json(obj: Any) -> str:
    """Deterministic compact JSON (sorted keys) used for hashing configs."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _json_value(key: str, value: Any) -> Any:
    """Normalise one parameter value to plain JSON types (tuples → lists), or raise."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"scene param {key!r} must be finite, got {value!r}")
        return float(value)
    if hasattr(value, "item") and getattr(value, "shape", None) == ():  # numpy scalar
        return _json_value(key, value.item())
    if isinstance(value, (list, tuple)):
        return [_json_value(key, v) for v in value]
    raise ValueError(f"scene param {key!r} must be JSON-able (number, bool, str, list), got {type(value).__name__}")


@dataclass(frozen=True)
class SceneConfig:
    """A procedural scene: ``family`` name, family ``params`` (overrides of the defaults),
    ``seed`` for every random choice (colours, landmarks), and a ``lighting`` preset name.

    Validated on construction (unknown family/params/lighting raise ``ValueError``).
    Same config → same geometry → bit-identical images on the same machine.
    """

    family: str
    params: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0
    lighting: str = "default"

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"unknown scene family {self.family!r}; choose from {sorted(FAMILIES)}")
        if not isinstance(self.params, Mapping):
            raise ValueError(f"params must be a mapping, got {type(self.params).__name__}")
        params = {str(k): _json_value(str(k), v) for k, v in sorted(self.params.items())}
        object.__setattr__(self, "params", params)
        try:
            if isinstance(self.seed, bool):
                raise TypeError
            object.__setattr__(self, "seed", operator.index(self.seed))
        except TypeError:
            raise ValueError(f"seed must be an int, got {self.seed!r}") from None
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.lighting not in LIGHTING_PRESETS:
            raise ValueError(f"unknown lighting preset {self.lighting!r}; choose from {sorted(LIGHTING_PRESETS)}")
        FAMILIES[self.family].Params.from_dict(params)  # validates names and values

    def resolved_params(self) -> dict[str, Any]:
        """All family parameters, defaults filled in (JSON types)."""
        return FAMILIES[self.family].Params.from_dict(self.params).to_dict()

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (params as given, not resolved)."""
        return {"family": self.family, "params": dict(self.params), "seed": self.seed, "lighting": self.lighting}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SceneConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        unknown = set(data) - {"family", "params", "seed", "lighting"}
        if unknown:
            raise ValueError(f"unknown SceneConfig keys {sorted(unknown)}")
        if "family" not in data:
            raise ValueError("SceneConfig needs a 'family'")
        return cls(
            family=data["family"],
            params=dict(data.get("params", {})),
            seed=data.get("seed", 0),
            lighting=data.get("lighting", "default"),
        )

    def to_json(self) -> str:
        return canonical_json(self.to_dict())

    def digest(self) -> str:
        """SHA-256 of the resolved config (explicit defaults and omitted ones hash alike)."""
        resolved = {**self.to_dict(), "params": self.resolved_params()}
        return hashlib.sha256(canonical_json(resolved).encode()).hexdigest()

    def __hash__(self) -> int:  # params is a dict, so hash the canonical JSON
        return hash(self.to_json())

    @classmethod
    def preset(cls, name: str) -> SceneConfig:
        """A named scene from :data:`SCENE_PRESETS`."""
        if name in RENAMED_PRESETS:
            raise ValueError(
                f"scene preset {name!r} is now {RENAMED_PRESETS[name]!r} (one spelling with the benchmark)"
            )
        if name not in SCENE_PRESETS:
            raise ValueError(f"unknown scene preset {name!r}; choose from {sorted(SCENE_PRESETS)}")
        return cls.from_dict(SCENE_PRESETS[name])


SCENE_PRESETS: dict[str, dict[str, Any]] = {
    "corridor": {"family": "corridor", "params": {"landmarks": 0}},
    "corridor_landmarks": {"family": "corridor", "params": {"landmarks": 4}},
    "room": {"family": "room", "params": {"landmarks": 0}},
    "room90": {"family": "room", "params": {"symmetry": 90, "width": 7.0, "length": 7.0}},
    "room_landmarks": {"family": "room", "params": {"landmarks": 4}},
    "hall": {"family": "hall", "params": {"landmarks": 0}},
    "hall_landmarks": {"family": "hall", "params": {"landmarks": 6}},
}
"""Named scene configs (as dicts; :meth:`SceneConfig.preset` builds and validates them): the one namespace of
scene variants. The benchmark's families (``reloc.benchmark.config.FAMILY_SPECS``) are the ones named here.
Before the third wave the landmark variants were spelt with a hyphen and ``corridor-landmarks`` had 6
landmarks where the benchmark's ``corridor_landmarks`` had 4; the old spellings are refused, naming the new."""

RENAMED_PRESETS = {
    "corridor-landmarks": "corridor_landmarks",
    "room-landmarks": "room_landmarks",
    "hall-landmarks": "hall_landmarks",
}
