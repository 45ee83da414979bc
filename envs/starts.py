"""Starting states of ``CVAEReloc-v0``: the ``reset(options=)`` keys, checked, and the start they draw.

| option | value | start |
|---|---|---|
| ``"start"`` | ``"ood"`` (default: the env's ``start`` argument) | a random OOD family of the env's ``start_families`` (default: those of kind ``offset`` of ``synth_scenes.OOD_FAMILIES``) at a random OOD level |
| | ``"mapped"`` | a random pose of the mapped trajectory, jittered (``Scene.test_poses``) |
| | ``"random"`` | uniform in free space (``Scene.sample_free_positions``), random heading |
| ``"ood_family"`` (+ ``"level"``) | any name of ``synth_scenes.OOD_FAMILIES`` | that family, at ``level`` or a random OOD level of the scene |
| ``"world_from_cam"`` | (4, 4) rigid pose in free space | exactly there |
| ``"light_scale"`` | float in (0, 1] | dims the scene for the episode (a ``light`` family sets its own) |

A start's render conditions (:attr:`Start.conditions`, a ``synth_scenes.image_ood.RenderConditions``)
hold its light scale and, for an image family (``blur``, ``noise``, ...), the image effect at the
start's level with a seed drawn from the env's ``np_random`` (drawn only for image families, so the
other starts never change); the effect then holds for the whole episode (same seed every step).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from reloc.geometry import check_world_from_cam
from synth_scenes import OOD_FAMILIES, Scene, get_ood_family
from synth_scenes.image_ood import RenderConditions

from .actions import short_repr

__all__ = [
    "START_MODES",
    "RESET_OPTIONS",
    "DEFAULT_START_FAMILIES",
    "UNDOABLE_AXES",
    "check_start_families",
    "StartSpec",
    "parse_reset_options",
    "Start",
    "draw_start",
]

START_MODES = ("ood", "mapped", "random")
RESET_OPTIONS = ("start", "ood_family", "level", "world_from_cam", "light_scale")
UNDOABLE_AXES = ("lateral", "yaw", "pitch")
"""The offset axes the discrete actions can undo (strafe, turn, look); none moves the camera vertically,
so a ``height`` start cannot be undone, and no motion undoes a ``light`` start."""

DEFAULT_START_FAMILIES = tuple(
    name for name, family in OOD_FAMILIES.items() if family.kind == "offset" and family.offset_axis in UNDOABLE_AXES
)
"""The families a default (``"ood"``) start draws from: the registered OOD families of kind ``offset`` whose
axis the actions can undo (:data:`UNDOABLE_AXES`: lateral, yaw, pitch), so that the oracle
(:class:`envs.agents.OracleAgent`) can solve every default start. The env's ``start_families`` argument
replaces them (``height`` and ``light`` starts stay available, as tasks an agent cannot undo)."""


def check_start_families(value: Any) -> tuple[str, ...]:
    """``start_families``: a non-empty sequence of distinct registered OOD family names. -> a tuple."""
    ok = not isinstance(value, (str, bytes, Mapping)) and hasattr(value, "__iter__")
    names = tuple(value) if ok else ()
    ok = bool(names) and all(isinstance(n, str) and n in OOD_FAMILIES for n in names)
    if not ok or len(set(names)) != len(names):
        raise ValueError(
            f"start_families must be a non-empty sequence of distinct names of {list(OOD_FAMILIES)}, got {short_repr(value)}"
        )
    return names


@dataclass(frozen=True)
class StartSpec:
    """Checked reset options (shared by every camera a vector env resets with them)."""

    start: str = "ood"
    ood_family: str | None = None
    level: float | None = None
    world_from_cam: np.ndarray | None = None
    light_scale: float | None = None
    families: tuple[str, ...] = DEFAULT_START_FAMILIES
    """The families an ``"ood"`` start without ``ood_family`` draws from (uniformly)."""


@dataclass(frozen=True)
class Start:
    """One drawn start: camera centre (3,), yaw / pitch / roll (rad, R = Ry Rx Rz), light scale and the
    render ``conditions`` (default: the light scale alone, no image effect)."""

    position: np.ndarray
    yaw: float
    pitch: float
    roll: float
    light_scale: float
    conditions: RenderConditions | None = None

    def __post_init__(self) -> None:
        if self.conditions is None:
            object.__setattr__(self, "conditions", RenderConditions(light_scale=self.light_scale))
        elif self.conditions.light_scale != self.light_scale:
            raise ValueError("Start conditions' light scale must equal light_scale")


def _light_scale(value: Any) -> float:
    ok = (
        not isinstance(value, (bool, np.bool_))
        and isinstance(value, (numbers.Real, np.ndarray))
        and np.ndim(value) == 0
        and not np.iscomplexobj(value)
        and 0 < float(value) <= 1
    )
    if not ok:
        raise ValueError(f"options['light_scale'] must be a number in (0, 1], got {short_repr(value)}")
    return float(value)


def parse_reset_options(
    options: Mapping[str, Any] | None,
    scene: Scene,
    default_start: str = "ood",
    families: tuple[str, ...] | None = None,
) -> StartSpec:
    """Check ``reset(options=)``: unknown keys, start mode, family, level, pose, light. -> :class:`StartSpec`.

    ``default_start`` (the env's ``start`` argument) applies when ``options`` name no start (an
    ``"ood_family"`` implies ``"ood"``); autoresets use it too. ``families`` (the env's
    ``start_families``; ``None``: :data:`DEFAULT_START_FAMILIES`) are what an ``"ood"`` start without
    ``"ood_family"`` draws from.
    """
    families = DEFAULT_START_FAMILIES if families is None else check_start_families(families)
    if options is None:
        return StartSpec(start=default_start, families=families)
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset options {unknown}; allowed: {list(RESET_OPTIONS)}")
    start = options.get("start", "ood" if "ood_family" in options else default_start)
    if not isinstance(start, str) or start not in START_MODES:
        raise ValueError(f"options['start'] must be one of {START_MODES}, got {short_repr(start)}")
    family = options.get("ood_family")
    if family is not None:
        family = get_ood_family(family).name  # ValueError listing the registered families
        if start != "ood":
            raise ValueError(f"options['ood_family'] needs start 'ood', got start {short_repr(start)}")
    level = options.get("level")
    if level is not None:
        if family is None:
            raise ValueError("options['level'] needs options['ood_family'] (the family it is a level of)")
        level = get_ood_family(family).check_level(level)
        cap = scene.max_level(family)
        if cap is not None and level > cap + 1e-9:
            raise ValueError(
                f"options['level'] {level} exceeds the {scene.family} scene's maximum {cap:.3g} for {family}"
            )
    pose = options.get("world_from_cam")
    if pose is not None:
        if len(set(options) - {"world_from_cam", "light_scale"}):
            raise ValueError("options['world_from_cam'] combines only with 'light_scale'")
        if np.iscomplexobj(pose):
            raise ValueError("options['world_from_cam'] must be real-valued, got a complex array")
        T = check_world_from_cam(pose, "options['world_from_cam']", ndim=2).double().numpy()
        if not scene.free_space_contains(T[:3, 3]):
            raise ValueError(
                f"options['world_from_cam'] puts the camera at {T[:3, 3].round(3).tolist()}, outside the free space"
            )
        pose = T
    light = options.get("light_scale")
    light = None if light is None else _light_scale(light)
    return StartSpec(start, family, level, pose, light, families)


def _from_pose(world_from_cam: np.ndarray, light_scale: float, conditions: RenderConditions | None = None) -> Start:
    yaw, pitch, roll = Rotation.from_matrix(world_from_cam[:3, :3]).as_euler("YXZ")
    position = world_from_cam[:3, 3].astype(np.float64).copy()
    return Start(position, float(yaw), float(pitch), float(roll), light_scale, conditions)


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def draw_start(spec: StartSpec, scene: Scene, mapped_reference: np.ndarray, rng: np.random.Generator) -> Start:
    """Draw one start from ``spec`` with ``rng`` (the env's ``np_random``)."""
    light = 1.0 if spec.light_scale is None else spec.light_scale
    if spec.world_from_cam is not None:
        return _from_pose(spec.world_from_cam, light)
    if spec.start == "mapped":
        return _from_pose(scene.test_poses(1, rng)[0], light)
    if spec.start == "random":
        position = scene.sample_free_positions(1, rng)[0]
        ref = mapped_reference[int(rng.integers(len(mapped_reference)))]
        T = ref.copy()
        T[:3, 3] = position
        T[:3, :3] = _rot_y(float(rng.uniform(-math.pi, math.pi))) @ ref[:3, :3]
        return _from_pose(T, light)
    name = spec.ood_family or spec.families[int(rng.integers(len(spec.families)))]
    family = get_ood_family(name)
    if spec.level is not None:
        level = spec.level
    else:
        levels = [lv for lv in scene.default_levels(name) if not family.is_in_distribution(lv)]
        level = float(levels[int(rng.integers(len(levels)))])
    if family.kind == "light":
        light = scene.ood_light_scale(name, level)
    T = scene.ood_poses(name, level, 1, rng)[0]
    if family.kind != "image":
        return _from_pose(T, light)
    c = family.conditions(level, int(rng.integers(2**63)))
    return _from_pose(T, light, RenderConditions(light, c.effect, c.level, c.seed))
