"""Stable-Baselines3 adapter of the batched vector env (optional: needs ``stable-baselines3``).

    from envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env(num_envs=16, n_samples=16, m_samples=16)   # an SB3 VecEnv, bounded observations
    model = PPO("MultiInputPolicy", venv, n_steps=64)

:class:`SB3VecEnv` wraps a Gymnasium vector env whose autoreset mode is ``SAME_STEP`` (SB3's own
semantics: an ended env is reset in the same step, its last observation in
``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` for time limits), converting
Gymnasium's dict-of-arrays infos to SB3's list of dicts.

The env's observation is not of order one (sample centres span tens of metres, the observed uncertainty
runs from -10 to 30, 710 for a non-finite score), and ``MultiInputPolicy``'s default features extractor
only flattens it. So :func:`make_sb3_vec_env` applies :class:`BoundedObservation` by default: the
features of :func:`bounded_observation` (centres scaled to [-1, 1] by the scene box, quaternions, symlog
of uncertainty and spread), so a policy made without ``policy_kwargs`` gets order-one inputs. A policy
trained so expects those observations: evaluate it on a venv made the same way (or transform a raw
observation with :meth:`BoundedObservation.transform`); ``bounded=False`` gives the env's own.

:class:`CVAERelocExtractor` is a features extractor for ``MultiInputPolicy`` computing the same features
from either observation (plus the mean centre and quaternion over the samples)::

    PPO("MultiInputPolicy", venv, policy_kwargs={"features_extractor_class": CVAERelocExtractor})
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled
from gymnasium.vector import AutoresetMode, VectorEnv

from .vector import CVAERelocVectorEnv

try:
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise DependencyNotInstalled(
        'envs.sb3 needs stable-baselines3: pip install "cvae-reloc[sb3]" (or: pip install stable-baselines3)'
    ) from e

__all__ = [
    "SB3VecEnv",
    "make_sb3_vec_env",
    "BoundedObservation",
    "bounded_observation",
    "CVAERelocExtractor",
    "symlog",
    "RAW_KEYS",
    "CHANGE_KEY",
    "BOUNDED_KEYS",
]

RAW_KEYS = frozenset({"pose_samples", "uncertainty", "sample_spread"})
CHANGE_KEY = "uncertainty_change"
"""The optional key of ``observe_change=True``, which :class:`CVAERelocExtractor` takes on the env's own
observations (``bounded=False``)."""
"""The env's observation keys (without ``image``)."""
BOUNDED_KEYS = frozenset({"centres", "quaternions", "uncertainty_symlog", "spread_symlog"})
"""The keys of :func:`bounded_observation` (without ``image``, passed through)."""


def _env_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env ``i``'s entries of a Gymnasium vector info (keys whose ``_key`` mask is set for it)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        v = value[i]
        out[key] = v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v
    return out


class SB3VecEnv(VecEnv):
    """A Gymnasium vector env (``AutoresetMode.SAME_STEP``) as an SB3 ``VecEnv``."""

    def __init__(self, venv: VectorEnv) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with autoreset_mode=SAME_STEP, got {mode!r}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.render_mode = venv.render_mode
        self._actions: np.ndarray | None = None

    def reset(self):
        groups: dict[str, list[int]] = {}
        for i, opts in enumerate(self._options):  # one vector reset per distinct options dict
            groups.setdefault(repr(sorted(opts.items())), []).append(i)
        obs = None
        for members in groups.values():
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[members] = True
            options = {**self._options[members[0]]}
            if len(members) < self.num_envs:
                options["reset_mask"] = mask
            obs, infos = self.venv.reset(seed=list(self._seeds), options=options or None)  # keeps the others' obs
            for i in members:
                self.reset_infos[i] = _env_info(infos, i)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        out = []
        for i in range(self.num_envs):
            if dones[i]:  # SB3: the final step's info; the reset's goes to reset_infos
                info = _env_info(infos["final_info"], i)
                info["terminal_observation"] = infos["final_obs"][i]
                self.reset_infos[i] = _env_info(infos, i)
            else:
                info = _env_info(infos, i)
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(
    num_envs: int, *, max_episode_steps: int | None = 100, bounded: bool = True, **env_kwargs: Any
) -> VecEnv:
    """The batched vector env (``SAME_STEP`` autoreset) wrapped for SB3; ``env_kwargs`` as for the single env.

    ``bounded`` (default): observations of order one (:class:`BoundedObservation`), what SB3's default
    ``MultiInputPolicy`` needs; ``False``: the env's own (an :class:`SB3VecEnv`)."""
    venv = CVAERelocVectorEnv(
        num_envs, max_episode_steps=max_episode_steps, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
    )
    return BoundedObservation(SB3VecEnv(venv)) if bounded else SB3VecEnv(venv)


def symlog(x: torch.Tensor) -> torch.Tensor:
    """sign(x) log(1 + |x|): monotone, about x near 0, about log|x| far out (any shape)."""
    return torch.sign(x) * torch.log1p(torch.abs(x))


def _check_raw_space(space: spaces.Space, who: str, image: bool, change: bool = False) -> None:
    keys = set(space.spaces) if isinstance(space, spaces.Dict) else None
    if change and keys is not None:
        keys = keys - {CHANGE_KEY}
    allowed = (keys == RAW_KEYS) or (image and keys == RAW_KEYS | {"image"})
    if not allowed:
        need = sorted(RAW_KEYS) if not image else f"{sorted(RAW_KEYS)} (and optionally 'image')"
        got = sorted(keys) if keys is not None else space
        raise ValueError(f"{who} needs the CVAEReloc-v0 observation keys {need}, got {got}")


def _centre_scale(pose_space: spaces.Box) -> tuple[torch.Tensor, torch.Tensor]:
    """Mid-point and half-width (3,) float32 of the scene box, from the pose samples' bounds."""
    lo, hi = pose_space.low[0, :3].astype(np.float64), pose_space.high[0, :3].astype(np.float64)
    mid = torch.as_tensor((lo + hi) / 2, dtype=torch.float32)
    return mid, torch.as_tensor(np.maximum((hi - lo) / 2, 1e-6), dtype=torch.float32)


def bounded_observation(
    observation: dict[str, torch.Tensor], centre_mid: torch.Tensor, centre_half: torch.Tensor
) -> dict[str, torch.Tensor]:
    """The env's observation (batched: ``pose_samples`` (B, N, 7), ``uncertainty`` (B, 1),
    ``sample_spread`` (B, 2)) as order-one features: ``centres`` (B, N, 3) = (centre - mid) / half, in
    [-1, 1] for the scene box; ``quaternions`` (B, N, 4) as they are (unit, qw >= 0);
    ``uncertainty_symlog`` (B, 1) and ``spread_symlog`` (B, 2): symlog of the two (the observed
    uncertainty is symlog(u) already; once more keeps the non-finite score's 710 at 6.6). float32."""
    samples = observation["pose_samples"]
    return {
        "centres": (samples[..., :3] - centre_mid) / centre_half,
        "quaternions": samples[..., 3:],
        "uncertainty_symlog": symlog(observation["uncertainty"]),
        "spread_symlog": symlog(observation["sample_spread"]),
    }


class BoundedObservation(VecEnvWrapper):
    """The observations (and ``terminal_observation``s) of a ``CVAEReloc-v0`` SB3 ``VecEnv`` as the
    order-one features of :func:`bounded_observation`; an ``image`` entry is passed through."""

    def __init__(self, venv: VecEnv) -> None:
        raw = venv.observation_space
        _check_raw_space(raw, "BoundedObservation", image=True)
        self.centre_mid, self.centre_half = _centre_scale(raw["pose_samples"])
        low = self._features({k: raw[k].low for k in RAW_KEYS})  # monotone: the bounds map to the bounds
        high = self._features({k: raw[k].high for k in RAW_KEYS})
        space = {k: spaces.Box(low[k], high[k], dtype=np.float32) for k in sorted(BOUNDED_KEYS)}
        if "image" in raw.spaces:
            space["image"] = raw["image"]
        super().__init__(venv, observation_space=spaces.Dict(space))

    def _features(self, one: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One observation (no batch axis) -> its features."""
        batch = {k: torch.as_tensor(np.asarray(one[k], np.float32))[None] for k in RAW_KEYS}
        return {k: v[0].numpy() for k, v in bounded_observation(batch, self.centre_mid, self.centre_half).items()}

    def transform(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """A batch of the env's observations (B, ...) -> the features this wrapper observes."""
        batch = {k: torch.as_tensor(np.asarray(observation[k], np.float32)) for k in RAW_KEYS}
        features = bounded_observation(batch, self.centre_mid, self.centre_half)
        out = {k: v.numpy().copy() for k, v in features.items()}  # never a view of the env's buffers
        if "image" in observation:
            out["image"] = observation["image"]
        return out

    def reset(self):
        return self.transform(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                final = {k: np.asarray(v)[None] for k, v in info["terminal_observation"].items()}
                info["terminal_observation"] = {k: v[0] for k, v in self.transform(final).items()}
        return self.transform(obs), rewards, dones, infos


class CVAERelocExtractor(BaseFeaturesExtractor):
    """Features of a ``CVAEReloc-v0`` observation, each of order one, for ``MultiInputPolicy``.

    The env's observation (``bounded=False``) is first mapped by :func:`bounded_observation`; that of
    :class:`BoundedObservation` (the default of :func:`make_sb3_vec_env`) is used as it is -- the same
    features either way. From the N centres (in [-1, 1] by the scene box) and N quaternions, flattened,
    plus the mean centre and mean quaternion over the samples (their order carries no meaning), and the
    symlog of uncertainty (B, 1) and of sample spread (B, 2), and with ``observe_change=True`` the symlog
    of ``uncertainty_change`` (B, 1). -> (B, 7 N + 7 + 3 [+ 1]). An observation with ``image``
    (``include_image=True``) is refused.
    """

    def __init__(self, observation_space: spaces.Dict) -> None:
        keys = set(observation_space.spaces) if isinstance(observation_space, spaces.Dict) else None
        self.bounded = keys == BOUNDED_KEYS
        if not self.bounded:
            if keys is not None and keys - RAW_KEYS - BOUNDED_KEYS == {"image"}:
                raise ValueError(f"CVAERelocExtractor needs the observation keys {sorted(RAW_KEYS)} (no image)")
            _check_raw_space(observation_space, "CVAERelocExtractor (no image)", image=False, change=True)
        self.change = keys is not None and CHANGE_KEY in keys
        n = observation_space["centres" if self.bounded else "pose_samples"].shape[0]
        super().__init__(observation_space, features_dim=7 * n + 7 + 3 + int(self.change))
        if self.bounded:
            mid, half = torch.zeros(3), torch.ones(3)
        else:
            mid, half = _centre_scale(observation_space["pose_samples"])
        self.register_buffer("centre_mid", mid)
        self.register_buffer("centre_half", half)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        f = observations if self.bounded else bounded_observation(observations, self.centre_mid, self.centre_half)
        centres, quats = f["centres"], f["quaternions"]  # (B, N, 3) in [-1, 1], (B, N, 4) with qw >= 0
        means = torch.cat([centres.mean(1), quats.mean(1)], 1)  # (B, 7)
        parts = [centres.flatten(1), quats.flatten(1), means, f["uncertainty_symlog"], f["spread_symlog"]]
        if self.change:
            parts.append(symlog(observations[CHANGE_KEY]))
        return torch.cat(parts, 1)
