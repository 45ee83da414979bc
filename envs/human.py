"""``render_mode="human"``: the env's ``rgb_array`` frame in a pygame window.

pygame is optional (the ``human`` extra: ``pip install "cvae-reloc[human]"``); without it the first
``render()`` raises :class:`gymnasium.error.DependencyNotInstalled` with that command. Keyboard
teleoperation uses ``gymnasium.utils.play`` (also pygame): see ``examples/teleop.py``.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

__all__ = ["HumanViewer", "import_pygame", "INSTALL_HUMAN"]

INSTALL_HUMAN = 'pip install "cvae-reloc[human]"  (or: pip install pygame)'


def import_pygame() -> Any:
    """Import pygame, or raise ``DependencyNotInstalled`` with the install command."""
    try:
        import pygame  # noqa: PLC0415  (optional dependency: only render_mode="human" and play need it)
    except ImportError as e:
        raise DependencyNotInstalled(f'render_mode="human" needs pygame: {INSTALL_HUMAN}') from e
    return pygame


def check_screen() -> None:
    """``RuntimeError`` when Linux has no screen and ``SDL_VIDEODRIVER`` is unset.

    SDL would then fall back to its ``offscreen`` driver, which uses EGL and terminates the process's
    EGL display on quit, breaking the renderer that draws the env's views.
    """
    if os.environ.get("SDL_VIDEODRIVER") or not sys.platform.startswith("linux"):
        return
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError(
            'render_mode="human" needs a screen, but DISPLAY and WAYLAND_DISPLAY are unset (SDL\'s EGL fallback '
            'would break the renderer); use render_mode="rgb_array", or SDL_VIDEODRIVER=dummy for tests'
        )


class HumanViewer:
    """A window showing (H, W, 3) uint8 frames at most ``fps`` per second."""

    def __init__(self, fps: int, caption: str = "CVAEReloc-v0") -> None:
        self.pygame = import_pygame()
        check_screen()
        self.fps = int(fps)
        self.caption = caption
        self.window = None
        self.clock = None

    def show(self, frame: np.ndarray) -> None:
        pg = self.pygame
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frame must be uint8 (H, W, 3), got {frame.dtype} {frame.shape}")
        size = (frame.shape[1], frame.shape[0])
        if self.window is None or self.window.get_size() != size:
            pg.display.init()
            pg.display.set_caption(self.caption)
            self.window = pg.display.set_mode(size)
            self.clock = pg.time.Clock()
        surface = pg.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2)))
        self.window.blit(surface, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self.clock.tick(self.fps)

    def close(self) -> None:
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None
