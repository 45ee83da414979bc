"""Seeing the env: render_mode="human" (pygame), gymnasium.utils.play teleoperation, RecordVideo (moviepy).

pygame and moviepy are optional (extras ``human`` / ``video``); tests that need them are skipped
without them. SDL_VIDEODRIVER=dummy (tests/envs/conftest.py): windows without a screen.
"""

import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from envs.cvae_reloc import CVAERelocEnv
from envs.human import check_screen
from envs.rendering import PANEL


def test_without_pygame_human_mode_names_the_extra(tiny_kwargs, monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame -> ImportError
    env = CVAERelocEnv(render_mode="human", **tiny_kwargs)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "cvae-reloc\[human\]"'):
        env.reset(seed=0)
    env.close()


def test_without_a_screen_human_mode_says_so(monkeypatch):
    for var in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="needs a screen.*SDL_VIDEODRIVER=dummy"):
            check_screen()


def test_human_mode_shows_the_rgb_frame_in_a_window(tiny_kwargs):
    pygame = pytest.importorskip("pygame")
    env = CVAERelocEnv(render_mode="human", **tiny_kwargs)
    twin = CVAERelocEnv(render_mode="rgb_array", **tiny_kwargs)
    env.reset(seed=0)
    twin.reset(seed=0)
    env.step(0)
    twin.step(0)
    surface = pygame.display.get_surface()
    assert surface is not None and surface.get_size() == (2 * PANEL, PANEL)
    shown = pygame.surfarray.array3d(surface).transpose(1, 0, 2)
    np.testing.assert_array_equal(shown, twin.render())  # the same frame as rgb_array
    assert env.render() is None
    env.close()
    twin.close()


def test_keyboard_teleoperation_with_gymnasium_play(tiny_kwargs):
    pygame = pytest.importorskip("pygame")
    from gymnasium.utils.play import play  # noqa: PLC0415  (imports pygame, optional: skipped above without it)

    env = gym.make("CVAEReloc-v0", render_mode="rgb_array", continuous=True, **tiny_kwargs)
    keys = env.unwrapped.get_keys_to_action()
    assert set(keys) == set("wsadqerf") and all(env.action_space.contains(a) for a in keys.values())
    seen = []

    def callback(obs_t, obs_tp1, action, reward, terminated, truncated, info):
        seen.append((np.asarray(action).copy(), info["world_from_cam"]))
        if len(seen) >= 3:
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    noop = np.zeros(4, np.float32)
    play(env, keys_to_action=keys, noop=noop, fps=60, callback=callback, seed=0)
    assert len(seen) >= 3
    assert all(np.array_equal(a, noop) for a, _ in seen)  # no key pressed: the camera stays put
    np.testing.assert_allclose(seen[0][1], seen[-1][1])


def test_record_video_writes_an_mp4(tiny_kwargs, tmp_path):
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        gym.make("CVAEReloc-v0", render_mode="rgb_array", **tiny_kwargs),
        video_folder=str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    for a in range(6):
        env.step(a)
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000, videos
