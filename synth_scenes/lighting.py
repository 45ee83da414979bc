"""Lighting presets: ambient light plus up to four directional lights.

Only directional lights and ambient light are used: point lights would break the
translational periodicity of the ambiguous scenes (lamps are geometry, optionally emissive).
The default ring of four lights, 90° apart in azimuth, is invariant under the room's
180°/90° rotations and, being directional, under any translation. ``moved`` moves one light
and therefore breaks the rotational symmetry on purpose (a lighting OOD condition).

A continuous ``light_scale`` in (0, 1] multiplies every intensity (ambient, directional and
lamp emission) at render time; it is the graded lighting OOD axis (→ 0 is dark).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "DirectionalLightSpec",
    "LightingPreset",
    "LIGHTING_PRESETS",
    "MAX_DIRECTIONAL_LIGHTS",
    "check_light_scale",
    "light_direction",
]

MAX_DIRECTIONAL_LIGHTS = 4  # pyrender's per-type light limit in its shaders


def _rgb(value, name: str) -> tuple[float, float, float]:
    rgb = tuple(float(c) for c in value)
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise ValueError(f"{name} must be 3 values in [0, 1], got {value!r}")
    return rgb  # type: ignore[return-value]


def light_direction(azimuth_deg: float, elevation_deg: float) -> tuple[float, float, float]:
    """Unit direction (3,) in which light travels, coming from azimuth/elevation above the horizon.

    Azimuth 0 is a light placed towards world +z (travelling towards −z), 90° towards +x.
    Elevation 90° is straight overhead (travelling along −y).
    """
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    source = (math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az))
    return (-source[0], -source[1], -source[2])


@dataclass(frozen=True)
class DirectionalLightSpec:
    """One directional light: travel ``direction`` (3,) (normalised), ``color`` RGB, ``intensity``."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float).reshape(-1)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"light direction must be a finite non-zero 3-vector, got {self.direction!r}")
        object.__setattr__(self, "direction", tuple(float(v) for v in d / np.linalg.norm(d)))
        object.__setattr__(self, "color", _rgb(self.color, "light color"))
        if not (math.isfinite(self.intensity) and self.intensity >= 0.0):
            raise ValueError(f"light intensity must be finite and >= 0, got {self.intensity}")


@dataclass(frozen=True)
class LightingPreset:
    """A named lighting: ``ambient`` RGB, directional ``lights`` (≤ 4), lamp ``emission`` scale."""

    name: str
    ambient: tuple[float, float, float] = (0.3, 0.3, 0.3)
    lights: tuple[DirectionalLightSpec, ...] = field(default_factory=tuple)
    emission: float = 1.0

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("lighting preset needs a name")
        object.__setattr__(self, "ambient", _rgb(self.ambient, "ambient"))
        object.__setattr__(self, "lights", tuple(self.lights))
        if len(self.lights) > MAX_DIRECTIONAL_LIGHTS:
            raise ValueError(f"at most {MAX_DIRECTIONAL_LIGHTS} directional lights, got {len(self.lights)}")
        if not all(isinstance(li, DirectionalLightSpec) for li in self.lights):
            raise ValueError("lights must be DirectionalLightSpec instances")
        if not (math.isfinite(self.emission) and self.emission >= 0.0):
            raise ValueError(f"emission must be finite and >= 0, got {self.emission}")

    def scaled(self, factor: float, name: str | None = None) -> LightingPreset:
        """A copy with every intensity (ambient, lights, emission) multiplied by ``factor``."""
        amb = tuple(min(1.0, c * factor) for c in self.ambient)
        lights = tuple(replace(li, intensity=li.intensity * factor) for li in self.lights)
        return LightingPreset(name or self.name, amb, lights, self.emission * factor)


def _ring(intensity: float, color=(1.0, 1.0, 1.0), elevation: float = 55.0, azimuth0: float = 45.0):
    return tuple(
        DirectionalLightSpec(light_direction(azimuth0 + 90.0 * k, elevation), color, intensity) for k in range(4)
    )


_DEFAULT = LightingPreset("default", ambient=(0.35, 0.35, 0.35), lights=_ring(1.6), emission=1.0)
_moved_lights = list(_DEFAULT.lights)
_moved_lights[0] = DirectionalLightSpec(light_direction(100.0, 20.0), (1.0, 1.0, 1.0), 3.0)

LIGHTING_PRESETS: dict[str, LightingPreset] = {
    "default": _DEFAULT,
    "bright": _DEFAULT.scaled(1.4, "bright"),
    "dim": _DEFAULT.scaled(0.4, "dim"),
    "warm": LightingPreset(
        "warm", ambient=(0.40, 0.30, 0.20), lights=_ring(1.6, color=(1.0, 0.72, 0.45)), emission=1.0
    ),
    "cool": LightingPreset("cool", ambient=(0.22, 0.28, 0.38), lights=_ring(1.6, color=(0.6, 0.78, 1.0)), emission=1.0),
    "moved": LightingPreset("moved", ambient=_DEFAULT.ambient, lights=tuple(_moved_lights), emission=1.0),
}
"""Named lighting presets (all symmetric under 90° rotations and translations except ``moved``)."""


def check_light_scale(light_scale: float) -> float:
    """Validate a render-time light scale: a finite float in (0, 1]."""
    s = float(light_scale)
    if not (math.isfinite(s) and 0.0 < s <= 1.0):
        raise ValueError(f"light_scale must be in (0, 1], got {light_scale!r}")
    return s
