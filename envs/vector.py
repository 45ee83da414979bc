"""The batched vector env of ``CVAEReloc-v0``: K cameras stepped in one process, one batch per step.

    vec = gym.make_vec("CVAEReloc-v0", num_envs=32, vectorization_mode="vector_entry_point", n_samples=32)
    obs, info = vec.reset(seed=0)                    # env i seeded with 0 + i, as SyncVectorEnv does
    obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())

A step renders the K views (one shared renderer), runs the backbone once on the (K, 3, H, W) batch
and the CVAE's sampling and scoring once on the K images (:class:`envs.core.RelocCore`), where a
``SyncVectorEnv`` of the single env runs K batches of one. Spaces, seeding, infos and autoreset
follow Gymnasium 1.x (``AutoresetMode.NEXT_STEP`` by default; ``SAME_STEP`` and ``DISABLED`` on
request), and env i equals a single env seeded the same way up to the rounding of batched kernels
(``tests/envs/test_vector.py`` states the tolerance). Episodes are truncated after
``max_episode_steps`` (100, the registered value, when made by ``gym.make_vec``).

On CPU, ``inference_threads=<cores>`` runs chunks of the batch in parallel threads with one intra-op
thread each, and ``inference_processes=<cores>`` runs them in worker processes with their own renderer
(:mod:`envs.core`); ``examples/bench_env.py`` measures both on this machine.

For Stable-Baselines3, wrap it with :class:`envs.sb3.SB3VecEnv` (``AutoresetMode.SAME_STEP``).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .actions import check_actions, short_repr
from .core import RelocCore
from .cvae_reloc import CVAERelocEnv, check_seed, make_config, one_env
from .registration import DEFAULT_MAX_EPISODE_STEPS
from .starts import parse_reset_options

logger = logging.getLogger(__name__)

__all__ = ["CVAERelocVectorEnv", "MAX_NUM_ENVS"]

MAX_NUM_ENVS = 65536
"""The most cameras one vector env batches (a bound: ``num_envs=10**12`` is refused, not looped over)."""


def _batched_info(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """Gymnasium's vector info layout: every key with its ``_key`` mask of the envs that report it."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = value
        out[f"_{key}"] = mask.copy()
    return out


class CVAERelocVectorEnv(VectorEnv):
    """``num_envs`` cameras of ``CVAEReloc-v0`` in one batch (see the module docstring).

    Arguments: ``num_envs``; ``max_episode_steps`` (None: never truncate); ``autoreset_mode``
    (``AutoresetMode`` or its value); ``render_mode`` (``"rgb_array"``: ``render()`` returns a tuple of
    the K frames); every other keyword is an argument of :class:`envs.cvae_reloc.CVAERelocEnv`.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": CVAERelocEnv.metadata["render_fps"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int,
        *,
        max_episode_steps: int | None = DEFAULT_MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {short_repr(num_envs)}")
        if num_envs > MAX_NUM_ENVS:
            raise ValueError(f"num_envs must be at most {MAX_NUM_ENVS}, got {num_envs}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be a positive integer or None, got {short_repr(max_episode_steps)}"
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {short_repr(autoreset_mode)}"
            ) from None
        if render_mode is not None and (
            not isinstance(render_mode, str) or render_mode not in self.metadata["render_modes"]
        ):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {short_repr(render_mode)}"
            )
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.config = make_config(type(self).__name__, kwargs)
        self.num_envs = K = int(num_envs)
        self._core = RelocCore(self.config, num_envs=K)
        self.single_observation_space = self._core.observation_space
        self.single_action_space = self._core.action_space
        self.observation_space = batch_space(self.single_observation_space, K)
        self.action_space = batch_space(self.single_action_space, K)
        self._np_randoms: list[np.random.Generator | None] = [None] * K
        self._np_seeds: list[int | None] = [None] * K
        self._elapsed = np.zeros(K, dtype=np.int64)
        self._autoreset = np.zeros(K, dtype=bool)
        self._started = np.zeros(K, dtype=bool)
        self._obs: dict[str, np.ndarray] | None = None  # the last batch of observations
        self._closed = False

    # ------------------------------------------------------------------------------------------
    # what the env runs

    @property
    def core(self) -> RelocCore:
        return self._core

    @property
    def scene(self):
        return self._core.scene

    @property
    def model(self):
        return self._core.model

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The per-env generators (seeded lazily from OS entropy, as ``gym.Env.np_random`` is)."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        return tuple(self._np_seeds)

    def _rng(self, i: int) -> np.random.Generator:
        if self._np_randoms[i] is None:
            self._np_randoms[i], self._np_seeds[i] = seeding.np_random()
        return self._np_randoms[i]

    # ------------------------------------------------------------------------------------------
    # Gymnasium vector API

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all envs (or those of ``options["reset_mask"]``); ``seed``: None, an int (env i gets
        ``seed + i``) or one seed per env. The other ``options`` (see :mod:`envs.starts`) apply to every
        env reset. -> (observations, infos) of the K envs (only the reset ones' infos are masked in)."""
        if self._closed:
            raise RuntimeError("reset() called on a closed CVAERelocVectorEnv")
        K = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(K, dtype=bool)
        elif not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (K,) or not mask.any():
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({K},) with a True, got {short_repr(mask)}"
            )
        if seed is None:
            seeds: list[int | None] = [None] * K
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seeds = [check_seed(seed) + i for i in range(K)]
        else:
            if (
                isinstance(seed, (str, bytes, Mapping))
                or not isinstance(seed, Iterable)
                or (isinstance(seed, np.ndarray) and seed.ndim != 1)
            ):
                raise ValueError(f"seed must be None, an int or a list of {K} seeds, got {short_repr(seed)}")
            seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
            if len(seeds) != K:
                raise ValueError(f"seed must be None, an int or a list of {K} seeds, got {len(seeds)} seeds")
        spec = parse_reset_options(options or None, self._core.scene, self.config.start, self.config.start_families)
        idx = np.flatnonzero(mask)
        for i in idx:
            if seeds[i] is not None:
                self._np_randoms[i], self._np_seeds[i] = seeding.np_random(seeds[i])
            self._started[i] = False
            self._core.start(int(i), spec, self._rng(int(i)))
        obs, info = self._core.observe(idx)
        info["collision"] = np.zeros(len(idx), dtype=bool)
        self._core.begin_episode(idx, info)
        self._elapsed[idx] = 0
        self._autoreset[idx] = False
        self._started[idx] = True
        return self._scatter_obs(idx, obs), _batched_info(self._scatter_info(idx, info), mask)

    def step(self, actions):
        if self._closed:
            raise RuntimeError("step() called on a closed CVAERelocVectorEnv")
        if not self._started.all():
            raise RuntimeError(f"call reset() before step() (envs {np.flatnonzero(~self._started).tolist()} not reset)")
        K = self.num_envs
        motions = check_actions(actions, self.config.continuous, K)
        resetting = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(K, bool)
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(
                f"envs {np.flatnonzero(self._autoreset).tolist()} ended: reset them (options={{'reset_mask': ...}}) "
                "before stepping (autoreset_mode=DISABLED)"
            )
        stepping = ~resetting
        step_idx, reset_idx = np.flatnonzero(stepping), np.flatnonzero(resetting)
        no_options = parse_reset_options(None, self._core.scene, self.config.start, self.config.start_families)
        for i in reset_idx:
            self._core.start(int(i), no_options, self._rng(int(i)))
        collision = np.zeros(K, dtype=bool)
        collision[step_idx] = self._core.move(step_idx, motions[step_idx])
        obs, info = self._core.observe(np.arange(K))
        info["collision"] = collision
        reward, terminated = np.zeros(K), np.zeros(K, dtype=bool)
        if len(step_idx):
            sub = {key: value[step_idx] for key, value in info.items()}
            reward[step_idx], terminated[step_idx] = self._core.reward(step_idx, sub)
        if len(reset_idx):
            self._core.begin_episode(reset_idx, {key: value[reset_idx] for key, value in info.items()})
        self._elapsed[step_idx] += 1
        self._elapsed[reset_idx] = 0
        truncated = np.zeros(K, dtype=bool)
        if self.max_episode_steps is not None:
            truncated[step_idx] = self._elapsed[step_idx] >= self.max_episode_steps
        done = terminated | truncated
        infos = _batched_info(info, np.ones(K, dtype=bool))
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            obs, infos = self._reset_done_same_step(np.flatnonzero(done), obs, info)
        self._autoreset = done
        self._obs = obs
        return {key: value.copy() for key, value in obs.items()}, reward, terminated, truncated, infos

    def _reset_done_same_step(self, done_idx: np.ndarray, obs: dict, info: dict) -> tuple[dict, dict]:
        """SAME_STEP: the final observation / info go to ``final_obs`` / ``final_info``; the ended envs
        are reset at once and their reset observation replaces the final one."""
        K = self.num_envs
        mask = np.zeros(K, dtype=bool)
        mask[done_idx] = True
        final_obs = np.full(K, None, dtype=object)
        for i in done_idx:
            final_obs[i] = copy.deepcopy(one_env(obs, int(i)))
        final_info = _batched_info(  # as Gymnasium lays it out: zeros where an env did not end
            {key: np.where(mask.reshape(-1, *[1] * (v.ndim - 1)), v, np.zeros_like(v)) for key, v in info.items()},
            mask,
        )
        no_options = parse_reset_options(None, self._core.scene, self.config.start, self.config.start_families)
        for i in done_idx:
            self._core.start(int(i), no_options, self._rng(int(i)))
        r_obs, r_info = self._core.observe(done_idx)
        r_info["collision"] = np.zeros(len(done_idx), dtype=bool)
        self._core.begin_episode(done_idx, r_info)
        self._elapsed[done_idx] = 0
        for key in obs:
            obs[key][done_idx] = r_obs[key]
        for key in info:
            info[key][done_idx] = r_info[key]
        infos = _batched_info(info, np.ones(K, dtype=bool))
        infos.update({"final_obs": final_obs, "_final_obs": mask, "final_info": final_info, "_final_info": mask})
        return obs, infos

    def _scatter_obs(self, idx: np.ndarray, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Observations of envs ``idx`` into the batch of all K (the others keep their last one). -> a copy."""
        if self._obs is None or len(idx) == self.num_envs:
            full = {key: np.zeros((self.num_envs, *v.shape[1:]), v.dtype) for key, v in obs.items()}
        else:
            full = self._obs
        for key, value in obs.items():
            full[key][idx] = value
        self._obs = full
        return {key: value.copy() for key, value in full.items()}

    def _scatter_info(self, idx: np.ndarray, info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {}
        for key, value in info.items():
            full = np.zeros((self.num_envs, *value.shape[1:]), dtype=value.dtype)
            full[idx] = value
            out[key] = full
        return out

    def render(self) -> tuple[np.ndarray, ...] | None:
        """``rgb_array``: the K frames (see :class:`envs.cvae_reloc.CVAERelocEnv`), as ``SyncVectorEnv`` gives them."""
        if self.render_mode is None:
            return None
        return tuple(self._core.frame(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        core = getattr(self, "_core", None)  # absent when __init__ refused its arguments
        if core is not None:
            core.close()
        self._closed = True
