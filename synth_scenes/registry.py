"""The scene-family registry (:data:`FAMILIES`) and :func:`make_scene`.

Import order (acyclic): ``families`` (the classes) ← ``config`` (validates against them) ←
``registry`` (builds a scene from a config).
"""

from __future__ import annotations

from typing import Any

from .config import SceneConfig
from .families import FAMILIES
from .scene import Scene

__all__ = ["FAMILIES", "make_scene"]


def make_scene(config: Any, seed: int | None = None, lighting: str | None = None, **params: Any) -> Scene:
    """Build a scene from a :class:`~synth_scenes.config.SceneConfig` (or its dict), or from
    ``make_scene(family, seed=0, lighting="default", **params)``."""
    if isinstance(config, SceneConfig):
        if seed is not None or lighting is not None or params:
            raise ValueError("make_scene(SceneConfig) takes no extra seed/lighting/params")
        cfg = config
    elif isinstance(config, dict):
        if seed is not None or lighting is not None or params:
            raise ValueError("make_scene(dict) takes no extra seed/lighting/params")
        cfg = SceneConfig.from_dict(config)
    elif isinstance(config, str):
        cfg = SceneConfig(config, params, 0 if seed is None else seed, lighting or "default")
    else:
        raise ValueError(f"make_scene needs a SceneConfig, a dict or a family name, got {type(config).__name__}")
    return FAMILIES[cfg.family](cfg)
