"""Same seed -> byte-identical rollouts: across env instances, across processes, and by Gymnasium's
``check_environments_match`` (the registration says ``nondeterministic=False``).

The rollouts include the rendered image (``include_image=True``), so these tests also assert that
rendering is bit-exact across scene objects and processes.
"""

import hashlib

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_match import check_environments_match

import envs  # noqa: F401  (registers CVAEReloc-v0)
from envs.cvae_reloc import CVAERelocEnv
from envs.vector import CVAERelocVectorEnv

STEPS = 6


def rollout(env, seed: int, steps: int = STEPS) -> list[np.ndarray]:
    """Every observation, reward and info value of a rollout with seeded actions, as arrays."""
    out = []

    def add(obs, info):
        out.extend(np.asarray(obs[k]).copy() for k in sorted(obs))
        out.extend(np.asarray(info[k]).copy() for k in sorted(info))

    obs, info = env.reset(seed=seed)
    add(obs, info)
    env.action_space.seed(seed)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        add(obs, info)
        out.append(np.array([reward, terminated, truncated], dtype=np.float64))
        if terminated or truncated:
            obs, info = env.reset()
            add(obs, info)
    return out


def digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def test_registration_declares_the_env_deterministic():
    assert gym.spec("CVAEReloc-v0").nondeterministic is False


def test_two_env_instances_same_seed_byte_identical(tiny_kwargs):
    a = CVAERelocEnv(include_image=True, **tiny_kwargs)
    b = CVAERelocEnv(include_image=True, **tiny_kwargs)
    ra, rb = rollout(a, 3), rollout(b, 3)
    assert len(ra) == len(rb)
    for i, (x, y) in enumerate(zip(ra, rb)):
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f"entry {i} differs"
    rc = rollout(CVAERelocEnv(include_image=True, **tiny_kwargs), 4)
    assert digest(rc) != digest(ra)


def test_gymnasium_check_environments_match(tiny_kwargs):
    a = gym.make("CVAEReloc-v0", include_image=True, render_mode="rgb_array", **tiny_kwargs)
    b = gym.make("CVAEReloc-v0", include_image=True, render_mode="rgb_array", **tiny_kwargs)
    check_environments_match(a, b, num_steps=STEPS, seed=7, skip_render=False, info_comparison="equivalence")
    a.close()
    b.close()


def test_two_processes_same_seed_byte_identical(tiny_kwargs, run_py):
    code = f"""
import sys
sys.path.insert(0, {str(__file__.rsplit("/", 1)[0])!r})
from test_determinism import digest, rollout
from envs.cvae_reloc import CVAERelocEnv
env = CVAERelocEnv(include_image=True, **{tiny_kwargs!r})
print(digest(rollout(env, 3)))
"""
    digests = []
    for _ in range(2):
        out = run_py(code)
        assert out.returncode == 0, out.stderr[-3000:]
        digests.append(out.stdout.strip().splitlines()[-1])
    here = digest(rollout(CVAERelocEnv(include_image=True, **tiny_kwargs), 3))
    assert digests[0] == digests[1] == here


def test_two_vector_env_instances_same_seeds_byte_identical(tiny_kwargs):
    out = []
    for _ in range(2):
        vec = CVAERelocVectorEnv(3, include_image=True, max_episode_steps=3, **tiny_kwargs)
        arrays = []
        obs, info = vec.reset(seed=[1, 2, 3])
        arrays += [obs[k] for k in sorted(obs)] + [np.asarray(info[k]) for k in sorted(info)]
        for t in range(5):
            obs, r, te, tr, info = vec.step(np.array([t % 8, (t + 3) % 8, (t + 5) % 8]))
            arrays += [obs[k] for k in sorted(obs)] + [np.asarray(info[k]) for k in sorted(info)] + [r, te, tr]
        vec.close()
        out.append(digest(arrays))
    assert out[0] == out[1]
