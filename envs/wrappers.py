"""Temporal filtering of the epistemic uncertainty as Gymnasium wrappers [beyond the paper].

:class:`UncertaintyEMA` (single env) and :class:`VectorUncertaintyEMA` (vector envs, any autoreset
mode) add ``uncertainty_smoothed`` (1,) float32 to the observation: the exponential moving average
of ``uncertainty`` along the episode's trajectory, s_0 = u_0 and s_t = a s_{t-1} + (1 - a) u_t,
restarted at every reset::

    env = UncertaintyEMA(gym.make("CVAEReloc-v0"), alpha=0.8)

Measured with the bundled model (``docs/benchmark.md``, "Temporal filtering";
``examples/temporal_filtering.py --episodes 48``): on random walks an EMA with weight 0.8 raised the
on- vs off-map AUROC from 0.61 (raw) to 0.72 (paired bootstrap over episodes: +0.11 [+0.04, +0.19]);
it lags behind a camera that has just returned to the map.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from .observation import UNCERTAINTY_BOUNDS

__all__ = ["UncertaintyEMA", "VectorUncertaintyEMA", "ema", "SMOOTHED_KEY"]

SMOOTHED_KEY = "uncertainty_smoothed"


def _check_alpha(alpha: Any) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not (0.0 <= float(alpha) < 1.0):
        raise ValueError(f"alpha must be a number in [0, 1), got {alpha!r}")
    if not math.isfinite(float(alpha)):
        raise ValueError(f"alpha must be a number in [0, 1), got {alpha!r}")
    return float(alpha)


def _with_smoothed(space: spaces.Space) -> spaces.Dict:
    if not isinstance(space, spaces.Dict) or "uncertainty" not in space.spaces:
        raise ValueError(f"the env's observation space must be a Dict with 'uncertainty', got {space}")
    if SMOOTHED_KEY in space.spaces:
        raise ValueError(f"the observation already has {SMOOTHED_KEY!r} (wrapped twice?)")
    return spaces.Dict({**space.spaces, SMOOTHED_KEY: spaces.Box(*UNCERTAINTY_BOUNDS, shape=(1,), dtype=np.float32)})


def ema(values: np.ndarray, alpha: float) -> np.ndarray:
    """s_0 = u_0, s_t = a s_{t-1} + (1 - a) u_t of a sequence (T,) (what the wrappers compute)."""
    a = _check_alpha(alpha)
    out = np.empty(len(values), dtype=np.float64)
    for t, u in enumerate(np.asarray(values, dtype=np.float64)):
        out[t] = u if t == 0 else a * out[t - 1] + (1 - a) * u
    return out


class UncertaintyEMA(gym.ObservationWrapper):
    """Adds ``uncertainty_smoothed``: the EMA (weight ``alpha`` on the past) of ``uncertainty`` over the episode."""

    def __init__(self, env: gym.Env, alpha: float = 0.5) -> None:
        super().__init__(env)
        self.alpha = _check_alpha(alpha)
        self.observation_space = _with_smoothed(env.observation_space)
        self._smoothed: float | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._smoothed = None
        return super().reset(seed=seed, options=options)

    def observation(self, observation: dict) -> dict:
        u = float(np.asarray(observation["uncertainty"], dtype=np.float64).reshape(-1)[0])
        a = self.alpha
        self._smoothed = u if self._smoothed is None else a * self._smoothed + (1 - a) * u
        return {**observation, SMOOTHED_KEY: np.array([self._smoothed], dtype=np.float32)}


class VectorUncertaintyEMA(VectorWrapper):
    """:class:`UncertaintyEMA` for a vector env: one EMA per env, restarted where an env resets
    (``reset``, a ``reset_mask``, or the env's autoreset in any :class:`AutoresetMode`)."""

    def __init__(self, env: VectorEnv, alpha: float = 0.5) -> None:
        super().__init__(env)
        self.alpha = _check_alpha(alpha)
        self.single_observation_space = _with_smoothed(env.single_observation_space)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)
        self._mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self._smoothed = np.zeros(env.num_envs)
        self._ended = np.zeros(env.num_envs, dtype=bool)

    def _update(self, observations: dict, restart: np.ndarray) -> dict:
        u = np.asarray(observations["uncertainty"], dtype=np.float64).reshape(self.num_envs)
        a = self.alpha
        self._smoothed = np.where(restart, u, a * self._smoothed + (1 - a) * u)
        return {**observations, SMOOTHED_KEY: self._smoothed[:, None].astype(np.float32)}

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        mask = (options or {}).get("reset_mask")
        observations, infos = self.env.reset(seed=seed, options=options)
        restart = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self._ended[restart] = False
        return self._update(observations, restart), infos

    def step(self, actions):
        observations, rewards, terminated, truncated, infos = self.env.step(actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        if self._mode == AutoresetMode.SAME_STEP:
            # an ended env's final observation continues its EMA; the reset observation returned restarts it
            a = self.alpha
            for i in np.flatnonzero(done & np.asarray(infos.get("_final_obs", np.zeros(self.num_envs, bool)))):
                final = infos["final_obs"][i]
                u = float(np.asarray(final["uncertainty"], dtype=np.float64).reshape(-1)[0])
                s_final = a * self._smoothed[i] + (1 - a) * u
                infos["final_obs"][i] = {**final, SMOOTHED_KEY: np.array([s_final], dtype=np.float32)}
            restart = done
        else:  # NEXT_STEP: the envs that ended on the previous step were reset by this one (DISABLED: none)
            restart = self._ended.copy()
        out = self._update(observations, restart)
        self._ended = done
        return out, rewards, terminated, truncated, infos
