"""``render_mode="human"``: the env's ``rgb_array`` frame in a pygame window.

pygame is optional (the ``human`` extra: ``pip install "cvae-reloc[human]"``); without it the first
``render()`` raises :class:`gymnasium.error.DependencyNotInstalled` with that command. Keyboard
teleoperation uses ``gymnasium.utils.play`` (also pygame): see ``examples/teleop.py``.

As in Gymnasium's own envs, the window opens at the first render (in ``human`` mode: the first
``reset()``), and a machine without a screen does not refuse ``render_mode="human"``: Gymnasium's
``check_env`` makes an env for every declared render mode, screen or not. Where Linux has no screen and
``SDL_VIDEODRIVER`` is unset, SDL would pick its ``offscreen`` driver, which uses EGL and terminates the
process's EGL display on quit, breaking the renderer that draws the env's views; the window is then
drawn with SDL's ``dummy`` driver instead (nothing is shown; a warning says so). Interactive use needs a
screen: :func:`check_screen` refuses it in one line (``examples/teleop.py``).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

__all__ = ["HumanViewer", "import_pygame", "has_screen", "check_screen", "INSTALL_HUMAN", "NO_SCREEN"]

logger = logging.getLogger(__name__)

INSTALL_HUMAN = 'pip install "cvae-reloc[human]"  (or: pip install pygame)'
NO_SCREEN = (
    "a pygame window needs a screen, but DISPLAY and WAYLAND_DISPLAY are unset (SDL's EGL fallback would "
    'break the renderer); use render_mode="rgb_array", or SDL_VIDEODRIVER=dummy for tests'
)
"""What :func:`check_screen` says where no window can be shown."""


def import_pygame() -> Any:
    """Import pygame, or raise ``DependencyNotInstalled`` with the install command."""
    try:
        import pygame  # noqa: PLC0415  (optional dependency: only render_mode="human" and play need it)
    except ImportError as e:
        raise DependencyNotInstalled(f'render_mode="human" needs pygame: {INSTALL_HUMAN}') from e
    return pygame


def has_screen() -> bool:
    """Whether SDL may choose its video driver itself: ``SDL_VIDEODRIVER`` is set, the system is not
    Linux, or ``DISPLAY`` / ``WAYLAND_DISPLAY`` name a screen."""
    if os.environ.get("SDL_VIDEODRIVER") or not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_screen() -> None:
    """``RuntimeError`` (:data:`NO_SCREEN`, one line) where :func:`has_screen` is false: for interactive
    windows (keyboard teleoperation), which would wait for keys nobody can press."""
    if not has_screen():
        raise RuntimeError(NO_SCREEN)


@contextmanager
def _video_driver(name: str) -> Iterator[None]:
    """``SDL_VIDEODRIVER=name`` while SDL's video subsystem starts (it reads the variable only then)."""
    old = os.environ.get("SDL_VIDEODRIVER")
    os.environ["SDL_VIDEODRIVER"] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("SDL_VIDEODRIVER", None)
        else:
            os.environ["SDL_VIDEODRIVER"] = old


class HumanViewer:
    """A window showing (H, W, 3) uint8 frames at most ``fps`` per second."""

    def __init__(self, fps: int, caption: str = "CVAEReloc-v0") -> None:
        self.pygame = import_pygame()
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
            if pg.display.get_init() or has_screen():
                pg.display.init()
            else:
                with _video_driver("dummy"):  # not SDL's EGL "offscreen" fallback (see the module docstring)
                    pg.display.init()
                logger.warning(
                    'render_mode="human" without a screen (DISPLAY and WAYLAND_DISPLAY unset): the window is '
                    'drawn with SDL\'s dummy video driver and not shown; render_mode="rgb_array" returns the frames'
                )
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
