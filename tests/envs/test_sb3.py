"""Stable-Baselines3: the env passes SB3's checker, the batched vector env adapts to SB3's VecEnv
semantics, and PPO measurably improves its return on a tiny setting."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

from envs.cvae_reloc import CVAERelocEnv
from envs.rewards import REWARDS, register_reward
from envs.vector import CVAERelocVectorEnv
from reloc.runtime import num_threads

sb3 = pytest.importorskip("stable_baselines3")  # optional (the test extra): the rest of the module needs it
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from envs.sb3 import (  # noqa: E402  (needs stable-baselines3)
    BOUNDED_KEYS,
    BoundedObservation,
    CVAERelocExtractor,
    SB3VecEnv,
    make_sb3_vec_env,
    symlog,
)

FLOAT_ATOL = 5e-3  # batched vs batch-of-one rounding (see test_vector.py)


def test_sb3_check_env_passes(tiny_kwargs):
    env = gym.wrappers.TimeLimit(CVAERelocEnv(**tiny_kwargs), max_episode_steps=20)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    # SB3 only *warns* that pose_samples is (N, 7) rather than flat; MultiInputPolicy flattens it.
    unexpected = [str(w.message) for w in caught if "pose_samples" not in str(w.message)]
    unexpected = [m for m in unexpected if "pkg_resources" not in m and "latent collapse" not in m]
    assert not unexpected, unexpected
    env.close()


def test_adapter_matches_dummy_vec_env_of_single_envs(tiny_kwargs):
    """SB3 semantics: same-step reset, terminal_observation, TimeLimit.truncated; same numbers as DummyVecEnv."""
    K, T = 3, 3
    ours = make_sb3_vec_env(K, max_episode_steps=T, bounded=False, **tiny_kwargs)
    dummy = DummyVecEnv(
        [lambda: gym.wrappers.TimeLimit(CVAERelocEnv(**tiny_kwargs), max_episode_steps=T) for _ in range(K)]
    )
    ours.seed(4)
    dummy.seed(4)
    oa, ob = ours.reset(), dummy.reset()
    for key in oa:
        np.testing.assert_allclose(oa[key], ob[key], atol=FLOAT_ATOL)
    ended = 0
    for t in range(2 * T):
        actions = np.array([(t + i) % 8 for i in range(K)])
        ours.step_async(actions)
        dummy.step_async(actions)
        (oa, ra, da, ia), (ob, rb, db, ib) = ours.step_wait(), dummy.step_wait()
        np.testing.assert_array_equal(da, db)
        ended += int(da.sum())
        np.testing.assert_allclose(ra, rb, atol=FLOAT_ATOL)
        for key in oa:
            np.testing.assert_allclose(oa[key], ob[key], atol=FLOAT_ATOL, err_msg=f"step {t} {key}")
        for a, b in zip(ia, ib):
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
            assert ("terminal_observation" in a) == ("terminal_observation" in b)
            if "terminal_observation" in a:
                for key in a["terminal_observation"]:
                    np.testing.assert_allclose(
                        a["terminal_observation"][key], b["terminal_observation"][key], atol=FLOAT_ATOL
                    )
            np.testing.assert_allclose(a["uncertainty"], b["uncertainty"], atol=FLOAT_ATOL)
    assert ended >= K  # every env ended at least one episode (time limit or success)
    ours.close()
    dummy.close()


def test_adapter_needs_same_step_autoreset(tiny_kwargs):
    with pytest.raises(ValueError, match="autoreset_mode=SAME_STEP"):
        SB3VecEnv(CVAERelocVectorEnv(2, **tiny_kwargs))


def test_extractor_features_are_of_order_one(tiny_kwargs):
    """Centres in [-1, 1] by the scene box, quaternions as they are, symlog of uncertainty and spread:
    every feature within a few units even at the observed value of a non-finite score (710)."""
    env = CVAERelocEnv(**tiny_kwargs)
    space = env.observation_space
    extractor = CVAERelocExtractor(space)
    n = space["pose_samples"].shape[0]
    assert extractor.features_dim == 7 * n + 10
    batch = {key: [] for key in space.spaces}
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for key in batch:
            batch[key].append(obs[key])
    batch["uncertainty"][0] = np.array([space["uncertainty"].high[0]], np.float32)  # 710: symlog -> 6.6
    tensors = {key: torch.as_tensor(np.stack(v)) for key, v in batch.items()}
    features = extractor(tensors)
    assert features.shape == (4, 7 * n + 10) and torch.isfinite(features).all()
    assert features[:, : 7 * n].abs().max() <= 1.0 + 1e-5  # centres and quaternions
    assert features.abs().max() < 7.0
    np.testing.assert_allclose(symlog(torch.tensor([-1.0, 0.0, np.e - 1])).numpy(), [-np.log(2), 0.0, 1.0], atol=1e-6)
    with pytest.raises(ValueError, match="no image"):
        CVAERelocExtractor(CVAERelocEnv(include_image=True, **tiny_kwargs).observation_space)
    env.close()


def test_the_default_policy_gets_bounded_observations(tiny_kwargs):
    """PPO("MultiInputPolicy", make_sb3_vec_env(...)) without policy_kwargs: SB3's default extractor only
    flattens, so the adapter's default observation is already of order one -- also the terminal
    observations SB3 bootstraps from, and at the non-finite score's observed value (710)."""
    K, T = 2, 2
    venv = make_sb3_vec_env(K, max_episode_steps=T, **tiny_kwargs)
    assert isinstance(venv, BoundedObservation) and set(venv.observation_space.spaces) == BOUNDED_KEYS
    model = PPO("MultiInputPolicy", venv, n_steps=4, batch_size=4, device="cpu", seed=0)
    assert model.observation_space == venv.observation_space  # what the network is fed
    for key, box in venv.observation_space.spaces.items():
        assert np.all(np.abs(box.low) <= 7.0) and np.all(np.abs(box.high) <= 7.0), key  # even at 710
    venv.seed(3)
    seen, finals = [venv.reset()], []
    for _ in range(T):
        venv.step_async(np.zeros(K, dtype=int))
        obs, _, dones, infos = venv.step_wait()
        seen.append(obs)
        finals += [i["terminal_observation"] for i in infos if "terminal_observation" in i]
    assert len(finals) == K
    for obs in [*seen, *({k: v[None] for k, v in f.items()} for f in finals)]:
        for key, value in obs.items():
            box = venv.observation_space[key]
            assert value.shape[1:] == box.shape and np.all(value >= box.low) and np.all(value <= box.high), key
    assert np.abs(seen[0]["centres"]).max() <= 1.0  # metres -> the scene box's [-1, 1]
    raw = make_sb3_vec_env(K, max_episode_steps=T, bounded=False, **tiny_kwargs)
    raw.seed(3)
    np.testing.assert_array_equal(venv.transform(raw.reset())["centres"], seen[0]["centres"])
    raw.close()
    venv.close()


def test_the_extractor_gives_the_same_features_on_either_observation(tiny_kwargs):
    env = CVAERelocEnv(**tiny_kwargs)
    raw_space = env.observation_space
    venv = make_sb3_vec_env(1, **tiny_kwargs)
    batch = {key: [] for key in raw_space.spaces}
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for key in batch:
            batch[key].append(obs[key])
    raw = {key: np.stack(v) for key, v in batch.items()}
    bounded = venv.transform(raw)
    on_raw = CVAERelocExtractor(raw_space)({k: torch.as_tensor(v) for k, v in raw.items()})
    on_bounded = CVAERelocExtractor(venv.observation_space)({k: torch.as_tensor(v) for k, v in bounded.items()})
    torch.testing.assert_close(on_bounded, on_raw, rtol=0, atol=0)  # a policy trained either way sees the same
    venv.close()
    env.close()


@pytest.fixture
def keep_heading_reward():
    """A tiny, learnable task: stay aligned with the mapped trajectory (turning or pitching costs)."""
    name = "test_keep_heading"

    def keep_heading(step, params):
        return -np.asarray(step.info["distance_to_map_deg"], dtype=float) / 30.0, np.zeros(step.size, dtype=bool)

    register_reward(name, keep_heading, replace=True)
    yield name
    REWARDS.pop(name, None)


def _mean_return(model, venv, seeds: int = 2) -> float:
    """Mean undiscounted return of ``seeds`` rounds of K fixed-seed episodes (stochastic policy)."""
    returns = []
    for s in range(seeds):
        venv.seed(1000 + 100 * s)
        torch.manual_seed(s)
        obs, total, done = venv.reset(), np.zeros(venv.num_envs), np.zeros(venv.num_envs, bool)
        while not done.all():
            action, _ = model.predict(obs, deterministic=False)
            obs, reward, dones, _ = venv.step(action)
            total += reward * ~done
            done |= dones
        returns += total.tolist()
    return float(np.mean(returns))


@pytest.mark.parametrize("seed", [0, 1])
def test_ppo_improves_the_return_over_its_initial_policy(tiny_kwargs, keep_heading_reward, seed):
    """PPO on the batched vector env (8 cameras, 12-step episodes from mapped starts, reward -rotation
    distance to the map / 30 deg): after 3072 env steps the policy's mean return beats its initial
    (near-uniform) policy's by a margin, for each of two training seeds, on the same fixed-seed evaluation
    episodes. Random turning costs about -7 per episode, never turning about -1. (With learning_rate=0
    the same test fails: the return does not move.)"""
    with num_threads(1):
        venv = make_sb3_vec_env(8, max_episode_steps=12, reward=keep_heading_reward, start="mapped", **tiny_kwargs)
        model = PPO(
            "MultiInputPolicy",
            venv,
            n_steps=48,
            batch_size=64,
            n_epochs=5,
            learning_rate=3e-3,
            gamma=0.9,
            seed=seed,
            device="cpu",
            verbose=0,
        )
        before = _mean_return(model, venv)
        model.learn(total_timesteps=3072)
        after = _mean_return(model, venv)
        venv.close()
    print(f"PPO seed {seed} mean return: initial policy {before:.2f}, after 3072 steps {after:.2f}")
    assert after > before + 1.5, (before, after)
    assert after > 0.6 * before, (before, after)  # returns are negative: at least 40 % of the cost gone


def test_the_extractor_takes_the_uncertainty_change(tiny_kwargs):
    """With observe_change=True the extractor adds one feature, the symlog of the change."""
    env = CVAERelocEnv(observe_change=True, **tiny_kwargs)
    extractor = CVAERelocExtractor(env.observation_space)
    n = env.observation_space["pose_samples"].shape[0]
    assert extractor.features_dim == 7 * n + 11
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(4)
    features = extractor({k: torch.as_tensor(v)[None] for k, v in obs.items()})
    assert features.shape == (1, 7 * n + 11)
    assert features[0, -1].item() == pytest.approx(symlog(torch.as_tensor(obs["uncertainty_change"])).item())
    env.close()
