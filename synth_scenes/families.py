"""``FAMILIES``: scene family name → :class:`~synth_scenes.scene.Scene` subclass."""

from __future__ import annotations

from .corridor import Corridor
from .hall import Hall
from .room import Room
from .scene import Scene

__all__ = ["FAMILIES"]

FAMILIES: dict[str, type[Scene]] = {"corridor": Corridor, "room": Room, "hall": Hall}
"""Scene family name → class (each class's ``family`` equals its key)."""
