"""Registration of ``CVAEReloc-v0`` with Gymnasium: the single env and its batched vector env.

Two ways register it, with the same id and settings:

* ``import envs`` (this package, under its public name): string entry points ``envs.cvae_reloc`` /
  ``envs.vector``;
* :func:`reloc.envs_registration.register_envs`, which loads this directory under a private module
  name and registers entry points in ``reloc.envs_registration``: it works when another package
  named ``envs`` shadows or has overwritten this one (see that module).

Every module of this package imports its siblings relatively, so the package works under either name.
"""

from __future__ import annotations

from gymnasium.envs.registration import EnvSpec, register, registry

__all__ = ["ENV_ID", "DEFAULT_MAX_EPISODE_STEPS", "DISTRIBUTION", "register_cvae_reloc"]

ENV_ID = "CVAEReloc-v0"
DEFAULT_MAX_EPISODE_STEPS = 100
DISTRIBUTION = "cvae-reloc"
"""The distribution this ``envs`` package belongs to (``reloc.envs_registration`` checks for this line)."""


def register_cvae_reloc(module_prefix: str = "envs", *, replace: bool = False) -> EnvSpec:
    """Register ``CVAEReloc-v0`` with entry points ``{module_prefix}:CVAERelocEnv`` style strings. -> its spec.

    ``module_prefix`` is where the classes are importable from: ``"envs"`` (``envs.cvae_reloc:CVAERelocEnv``,
    ``envs.vector:CVAERelocVectorEnv``) or a module exposing both names (``reloc.envs_registration``).
    An existing registration is kept unless ``replace``.
    """
    if ENV_ID in registry and not replace:
        return registry[ENV_ID]
    if module_prefix == "envs":
        entry_point, vector_entry_point = "envs.cvae_reloc:CVAERelocEnv", "envs.vector:CVAERelocVectorEnv"
    else:
        entry_point, vector_entry_point = f"{module_prefix}:CVAERelocEnv", f"{module_prefix}:CVAERelocVectorEnv"
    registry.pop(ENV_ID, None)
    register(
        id=ENV_ID,
        entry_point=entry_point,
        vector_entry_point=vector_entry_point,
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
        nondeterministic=False,  # same seed -> byte-identical rollouts (tests/envs/test_determinism.py)
    )
    return registry[ENV_ID]
