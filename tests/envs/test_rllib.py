"""RLlib: the env creator builds the registered env from its config dict; registered through Ray's env
registry, PPO with 2 env runners on a local Ray instance trains over the expected number of env steps with
finite returns (skipped where ray[rllib] is missing)."""

import math
import sys
import time

import gymnasium as gym
import pytest
from gymnasium.error import DependencyNotInstalled

from envs.cvae_reloc import CVAERelocEnv
from envs.registration import ENV_ID
from envs.rllib import make_rllib_env, register_rllib_env


def test_env_creator_builds_the_env_from_its_config(tiny_kwargs):
    env = make_rllib_env({**tiny_kwargs, "max_episode_steps": 3, "reward": "uncertainty"})
    assert isinstance(env, gym.wrappers.TimeLimit) and isinstance(env.unwrapped, CVAERelocEnv)
    assert env.unwrapped.config.reward == "uncertainty"
    assert env.unwrapped.config.torch_threads == 1  # one intra-op thread per env runner by default
    env.reset(seed=0)
    truncated = [env.step(0)[3] for _ in range(3)]
    assert truncated == [False, False, True]
    env.close()
    with pytest.raises(ValueError, match="max_episode_steps'\\] must be a positive integer"):
        make_rllib_env({**tiny_kwargs, "max_episode_steps": 0})
    with pytest.raises(TypeError, match="unknown arguments \\['speed'\\]"):
        make_rllib_env({**tiny_kwargs, "speed": 2})


def test_register_without_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray.tune.registry", None)  # import fails as if Ray were missing
    with pytest.raises(DependencyNotInstalled, match=r"cvae-reloc\[rllib\]"):
        register_rllib_env()


def test_ppo_with_two_env_runners_trains(tiny_kwargs):
    """2 iterations of 64 env steps (2 runners x 32), 8-step episodes: finite returns, 128 env steps."""
    pytest.importorskip("ray.rllib", reason="needs the rllib extra: pip install 'ray[rllib]'")
    import ray  # noqa: PLC0415  (optional extra, imported only after the skip)
    from ray.rllib.algorithms.ppo import PPOConfig  # noqa: PLC0415
    from ray.rllib.connectors.env_to_module import FlattenObservations  # noqa: PLC0415
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig  # noqa: PLC0415
    from ray.tune.registry import ENV_CREATOR, _global_registry  # noqa: PLC0415

    t0 = time.perf_counter()
    assert register_rllib_env() == ENV_ID
    assert _global_registry.contains(ENV_CREATOR, ENV_ID)
    ray.init(address="local", num_cpus=3, include_dashboard=False, log_to_driver=False)
    try:
        config = (
            PPOConfig()
            .environment(ENV_ID, env_config={**tiny_kwargs, "max_episode_steps": 8})
            .env_runners(
                num_env_runners=2,
                num_envs_per_env_runner=1,
                rollout_fragment_length=32,
                env_to_module_connector=lambda env, spaces=None, device=None: FlattenObservations(),
            )
            .training(train_batch_size_per_learner=64, minibatch_size=32, num_epochs=1)
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[16]))
            .debugging(seed=0)
        )
        algo = config.build_algo()
        results = [algo.train() for _ in range(2)]
        algo.stop()
    finally:
        ray.shutdown()
    runners = [r["env_runners"] for r in results]
    print(f"RLlib 2 runners, 2 iterations: {time.perf_counter() - t0:.1f} s")
    assert [r["num_env_steps_sampled_lifetime"] for r in runners] == [64, 128]
    assert runners[-1]["num_episodes_lifetime"] >= 128 // 8 - 2  # the runners' last episodes may be unfinished
    assert all(math.isfinite(r["episode_return_mean"]) for r in runners)
    assert all(math.isfinite(r["episode_len_mean"]) and 1 <= r["episode_len_mean"] <= 8 for r in runners)
