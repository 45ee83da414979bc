"""RLlib: ``CVAEReloc-v0`` in Ray's env registry (optional: needs ``ray[rllib]``).

    from envs.rllib import register_rllib_env
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.connectors.env_to_module import FlattenObservations

    name = register_rllib_env()  # "CVAEReloc-v0" in ray.tune's registry
    config = (
        PPOConfig()
        .environment(name, env_config={"n_samples": 16, "m_samples": 16, "max_episode_steps": 50})
        .env_runners(num_env_runners=2, env_to_module_connector=lambda env, spaces, device: FlattenObservations())
    )
    algo = config.build_algo()
    result = algo.train()

Every env runner builds its envs with :func:`make_rllib_env` from the ``env_config`` dict: the single env
(:class:`envs.cvae_reloc.CVAERelocEnv`) with the dict's keyword arguments, under a ``TimeLimit`` of
``max_episode_steps`` (default 100, the registered value) and with one torch intra-op thread per runner
unless ``torch_threads`` says otherwise (runners share the machine's cores). The observation is the
env's ``Dict``: RLlib's default models need ``FlattenObservations`` in the env-to-module connector.
Importing this module does not import Ray; :func:`register_rllib_env` does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
from gymnasium.error import DependencyNotInstalled

from .cvae_reloc import CVAERelocEnv
from .registration import DEFAULT_MAX_EPISODE_STEPS, ENV_ID

__all__ = ["RLLIB_INSTALL", "make_rllib_env", "register_rllib_env"]

RLLIB_INSTALL = 'pip install "cvae-reloc[rllib]" (or: pip install "ray[rllib]")'


def make_rllib_env(config: Mapping[str, Any] | None = None) -> gym.Env:
    """The env of one RLlib env runner from its ``env_config`` (a dict or Ray's ``EnvContext``).

    ``max_episode_steps`` (positive int, default 100) is the ``TimeLimit``; every other key is a keyword
    argument of ``CVAEReloc-v0`` (``TypeError`` naming unknown ones, ``ValueError`` for bad values).
    """
    kwargs = dict(config or {})
    steps = kwargs.pop("max_episode_steps", DEFAULT_MAX_EPISODE_STEPS)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"env_config['max_episode_steps'] must be a positive integer, got {steps!r}")
    kwargs.setdefault("torch_threads", 1)  # several runners per machine: one intra-op thread each
    return gym.wrappers.TimeLimit(CVAERelocEnv(**kwargs), max_episode_steps=steps)


def register_rllib_env(name: str = ENV_ID) -> str:
    """Register :func:`make_rllib_env` as ``name`` with ``ray.tune.registry.register_env``. -> ``name``.

    ``DependencyNotInstalled`` with the install command where Ray (RLlib) is missing.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    try:
        # Deferred: Ray is an optional extra and takes seconds to import; `import envs` must stay light.
        from ray.tune.registry import register_env  # noqa: PLC0415
    except ImportError as e:
        raise DependencyNotInstalled(f"envs.rllib needs Ray with RLlib: {RLLIB_INSTALL}") from e
    register_env(name, make_rllib_env)
    return name
