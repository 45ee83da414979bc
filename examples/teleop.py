"""Drive the camera of CVAEReloc-v0 with the keyboard (``gymnasium.utils.play``; needs pygame).

    pip install "cvae-reloc[human]"       # pygame
    python examples/teleop.py [--discrete] [--fps 8]

Keys: W/S forward/back, A/D strafe, Q/E turn left/right, R/F look up/down; Esc quits. The window
shows the env's ``rgb_array`` frame: the camera view and the top-down map with the CVAE's pose
samples coloured by likelihood (cyan = most likely). The continuous variant (default) has a true
no-op (the zero motion) for the frames without a key; ``--discrete`` uses ``Discrete(8)``, whose
frames without a key repeat action 0 (forward), as ``play`` needs some action every frame.

Without a screen (Linux with DISPLAY and WAYLAND_DISPLAY unset, SDL_VIDEODRIVER unset) it refuses at
once, exit status 2, with the one line of :func:`envs.human.check_screen`: ``play`` would wait for keys
that nobody can press.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.play import play

import envs  # noqa: F401  (registers CVAEReloc-v0)
from envs.human import check_screen, import_pygame


def check_ready() -> None:
    """``DependencyNotInstalled`` without pygame, ``RuntimeError`` without a screen (one line each)."""
    import_pygame()
    check_screen()


def main(discrete: bool = False, fps: int = 8, seed: int = 0) -> None:
    check_ready()  # before the env is built: nothing to wait for
    env = gym.make("CVAEReloc-v0", render_mode="rgb_array", continuous=not discrete)
    keys = env.unwrapped.get_keys_to_action()
    noop = 0 if discrete else np.zeros(4, np.float32)
    play(env, keys_to_action=keys, noop=noop, fps=fps, seed=seed)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--discrete", action="store_true")
    ap.add_argument("--fps", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    try:
        check_ready()
    except (RuntimeError, DependencyNotInstalled) as e:
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    main(a.discrete, a.fps, a.seed)
