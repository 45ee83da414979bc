"""Temporal filtering wrappers: the EMA of the uncertainty, restarted at every (auto)reset."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from envs.cvae_reloc import CVAERelocEnv
from envs.vector import CVAERelocVectorEnv
from envs.wrappers import SMOOTHED_KEY, UncertaintyEMA, VectorUncertaintyEMA, ema


def test_ema_recursion():
    np.testing.assert_allclose(ema([1.0, 3.0, 3.0], 0.5), [1.0, 2.0, 2.5])
    np.testing.assert_allclose(ema([4.0, -2.0], 0.0), [4.0, -2.0])  # alpha 0: the raw values
    for bad in (1.0, -0.1, float("nan"), True):
        with pytest.raises(ValueError, match=r"alpha must be a number in \[0, 1\)"):
            ema([1.0], bad)


def test_wrapper_is_an_ema_of_the_uncertainty_restarted_at_reset(tiny_kwargs):
    env = UncertaintyEMA(CVAERelocEnv(**tiny_kwargs), alpha=0.5)
    assert SMOOTHED_KEY in env.observation_space.spaces
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        assert obs[SMOOTHED_KEY][0] == pytest.approx(obs["uncertainty"][0])  # restarts
        raw = [float(obs["uncertainty"][0])]
        for a in (0, 4, 1, 5):
            obs, _, term, _, info = env.step(a)
            raw.append(float(obs["uncertainty"][0]))
            assert obs[SMOOTHED_KEY][0] == pytest.approx(ema(raw, 0.5)[-1], rel=1e-5)
            assert env.observation_space.contains(obs)
            if term:
                break
    with pytest.raises(ValueError, match="wrapped twice"):
        UncertaintyEMA(env)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_wrapper_equals_per_env_wrappers_across_autoresets(tiny_kwargs, mode):
    K, T = 2, 3
    vec = VectorUncertaintyEMA(CVAERelocVectorEnv(K, max_episode_steps=T, autoreset_mode=mode, **tiny_kwargs), 0.6)
    sync = gym.vector.SyncVectorEnv(
        [
            lambda: UncertaintyEMA(gym.wrappers.TimeLimit(CVAERelocEnv(**tiny_kwargs), max_episode_steps=T), 0.6)
            for _ in range(K)
        ],
        autoreset_mode=mode,
    )
    assert vec.single_observation_space == sync.single_observation_space
    oa, _ = vec.reset(seed=3)
    ob, _ = sync.reset(seed=3)
    np.testing.assert_allclose(oa[SMOOTHED_KEY], ob[SMOOTHED_KEY], atol=5e-3)
    for t in range(2 * T + 1):
        actions = np.array([t % 8, (t + 2) % 8])
        ra, rb = vec.step(actions), sync.step(actions)
        np.testing.assert_allclose(ra[0][SMOOTHED_KEY], rb[0][SMOOTHED_KEY], atol=5e-3, err_msg=f"step {t}")
        np.testing.assert_array_equal(ra[2] | ra[3], rb[2] | rb[3])
        if mode == AutoresetMode.SAME_STEP:
            for i in np.flatnonzero(ra[2] | ra[3]):
                fa, fb = ra[4]["final_obs"][i], rb[4]["final_obs"][i]
                np.testing.assert_allclose(fa[SMOOTHED_KEY], fb[SMOOTHED_KEY], atol=5e-3)
    vec.close()
    sync.close()
