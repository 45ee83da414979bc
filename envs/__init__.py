"""Gymnasium environments of cvae-reloc (distribution ``cvae-reloc``).

Importing ``envs`` registers ``CVAEReloc-v0`` (single env and batched vector env)::

    import gymnasium as gym
    import envs  # noqa: F401  (Gymnasium 1.x has no plugin auto-loading)
    env = gym.make("CVAEReloc-v0")
    vec = gym.make_vec("CVAEReloc-v0", num_envs=32, vectorization_mode="vector_entry_point")

Another package named ``envs`` (PyPI has one; many projects have a root ``envs/``) can shadow or
overwrite this one; then ``gym.make("CVAEReloc-v0")`` fails with ``NameNotFound``. The registration
that does not depend on the name ``envs``, and says what it found::

    from reloc.envs_registration import register_envs
    register_envs()
    # or, from a fresh interpreter:
    env = gym.make("reloc.envs_registration:CVAEReloc-v0")

Importing this package has no effect beyond the registration (no torch, no threads, no GL).
"""

from .registration import DEFAULT_MAX_EPISODE_STEPS, DISTRIBUTION, ENV_ID, register_cvae_reloc

__all__ = ["ENV_ID", "DEFAULT_MAX_EPISODE_STEPS", "DISTRIBUTION"]

register_cvae_reloc("envs")
