"""The Gymnasium contract of CVAEReloc-v0 (tiny model for speed; the bundled one in test_off_map)."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401  (registers CVAEReloc-v0)
from envs.cvae_reloc import CVAERelocEnv

# Gymnasium's checker warns about these, by design of this env (documented allow-list):
#  - none at present; keep the list explicit so that a new warning fails the test.
ALLOWED_WARNINGS: tuple[str, ...] = ()


def make(tiny_checkpoint, **kw):
    return CVAERelocEnv(checkpoint=tiny_checkpoint, n_samples=8, m_samples=8, **kw)


def test_gymnasium_check_env_passes_without_warnings(tiny_checkpoint):
    from gymnasium.utils.env_checker import check_env

    # the unwrapped env of gym.make, so that it has a spec (the checker re-creates it per render mode)
    env = gym.make(
        "CVAEReloc-v0",
        checkpoint=str(tiny_checkpoint),
        n_samples=8,
        m_samples=8,
        include_image=True,
        render_mode="rgb_array",
    ).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=False)
    msgs = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    msgs = [m for m in msgs if "pkg_resources" not in m]  # third-party import noise
    assert not msgs, msgs
    env.close()
    env.close()  # idempotent


def test_continuous_variant_passes_check_env(tiny_checkpoint):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("CVAEReloc-v0", checkpoint=str(tiny_checkpoint), n_samples=8, m_samples=8, continuous=True).unwrapped
    check_env(env)
    assert env.action_space.shape == (4,)


def test_sb3_check_env_and_ppo_learns(tiny_checkpoint):
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.wrappers.TimeLimit(make(tiny_checkpoint), max_episode_steps=20)
    # SB3 only *warns* that pose_samples is (N, 7) rather than flat; MultiInputPolicy flattens it.
    sb3_check(env, warn=True)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=192)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)


def _rollout(env, seed, n=6):
    obs, info = env.reset(seed=seed)
    out = [obs["pose_samples"].copy(), obs["uncertainty"].copy(), info["world_from_cam"].copy()]
    env.action_space.seed(seed)
    for _ in range(n):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out += [obs["pose_samples"].copy(), obs["uncertainty"].copy(), np.array([r])]
        if term:
            break
    return out


def test_same_seed_same_rollout_different_seed_differs(tiny_checkpoint):
    a = _rollout(make(tiny_checkpoint), 3)
    b = _rollout(make(tiny_checkpoint), 3)
    c = _rollout(make(tiny_checkpoint), 4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, c))


def test_info_carries_ground_truth_and_obs_does_not(tiny_checkpoint):
    env = make(tiny_checkpoint)
    obs, info = env.reset(seed=0, options={"start": "mapped"})
    assert set(obs) == {"pose_samples", "uncertainty", "sample_spread"}
    for key in (
        "world_from_cam",
        "t_err_m",
        "r_err_deg",
        "closest_t_err_m",
        "closest_r_err_deg",
        "distance_to_map_m",
        "distance_to_map_deg",
    ):
        assert key in info
    assert info["world_from_cam"].shape == (4, 4)
    assert info["closest_t_err_m"] <= info["t_err_m"] + 1e-9
    assert info["distance_to_map_m"] < 0.5


def test_reset_options_place_the_camera(tiny_checkpoint):
    env = make(tiny_checkpoint)
    T = np.eye(4)
    T[:3, 3] = (0.3, 1.4, -6.0)
    _, info = env.reset(seed=0, options={"world_from_cam": T})
    np.testing.assert_allclose(info["world_from_cam"], T, atol=1e-9)
    _, info = env.reset(seed=0, options={"ood_family": "yaw", "level": 1.0})
    assert info["distance_to_map_deg"] > 40
    _, info = env.reset(seed=0, options={"ood_family": "light", "level": 0.3})
    assert info["light_scale"] == pytest.approx(0.3)
    _, info = env.reset(seed=0, options={"start": "mapped", "light_scale": np.float32(0.5)})
    assert info["light_scale"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="light_scale"):
        env.reset(options={"light_scale": 0.0})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"teleport": 1})
    bad = T.copy()
    bad[0, 3] = 100.0
    with pytest.raises(ValueError, match="outside the free space"):
        env.reset(options={"world_from_cam": bad})


def test_camera_never_leaves_free_space(tiny_checkpoint):
    env = make(tiny_checkpoint)
    env.reset(seed=0, options={"start": "mapped"})
    collisions = 0
    for action in [3] * 30 + [0] * 10 + [2] * 30:  # strafe into a wall, keep pushing
        _, _, _, _, info = env.step(action)
        assert env.scene.free_space_contains(info["world_from_cam"][:3, 3])
        collisions += info["collision"]
    assert collisions > 0


@pytest.mark.parametrize("action", [8, -1, 2.5, np.nan, "left", None, True])
def test_bad_discrete_actions_raise(tiny_checkpoint, action):
    env = make(tiny_checkpoint)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize("action", [np.array([2.0, 0, 0, 0]), np.array([np.nan, 0, 0, 0]), np.zeros(3)])
def test_bad_continuous_actions_raise(tiny_checkpoint, action):
    env = make(tiny_checkpoint, continuous=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_bad_checkpoint_fails_at_construction(tmp_path):
    from reloc.checkpoint import CheckpointError

    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt.pt"):
        CVAERelocEnv(checkpoint=bad)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        CVAERelocEnv(checkpoint=tmp_path / "missing.pt")


def test_render_rgb_array(tiny_checkpoint):
    env = make(tiny_checkpoint, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (256, 512, 3)
    assert frame[:, 256:].std() > 5  # the map is drawn


def test_registered_and_makeable_from_fresh_interpreter(tiny_checkpoint):
    code = (
        "import gymnasium as gym, sys; "
        f"env = gym.make('envs:CVAEReloc-v0', checkpoint=r'{tiny_checkpoint}', n_samples=4, m_samples=4); "
        "obs, info = env.reset(seed=0); "
        "assert env.spec.max_episode_steps == 100; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ok" in out.stdout


def test_async_vector_env_with_two_workers(tiny_checkpoint):
    """make_vec(async) in a fresh interpreter (default 'fork' context) and with 'spawn'.

    A fresh process is needed: this test process already holds a GL context, and GL contexts do
    not survive fork() (synth_scenes then raises a clear error instead of hanging)."""
    code = f"""
import gymnasium as gym, numpy as np
import envs
for kw in ({{}}, {{"context": "spawn"}}):
    v = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="async", vector_kwargs=kw,
                     checkpoint=r"{tiny_checkpoint}", n_samples=4, m_samples=4)
    obs, info = v.reset(seed=[0, 1])
    assert obs["pose_samples"].shape == (2, 4, 7), obs["pose_samples"].shape
    obs, r, term, trunc, info = v.step(np.array([0, 4]))
    assert r.shape == (2,)
    v.close()
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ok" in out.stdout


def test_temporal_filtering_is_an_ema_of_the_uncertainty(tiny_checkpoint):
    env = make(tiny_checkpoint, uncertainty_ema=0.5)
    assert "uncertainty_smoothed" in env.observation_space.spaces
    obs, info = env.reset(seed=0)
    assert obs["uncertainty_smoothed"][0] == pytest.approx(obs["uncertainty"][0])
    s = info["uncertainty"]
    for a in (0, 4, 1):
        obs, _, term, _, info = env.step(a)
        s = 0.5 * s + 0.5 * info["uncertainty"]
        assert obs["uncertainty_smoothed"][0] == pytest.approx(s, rel=1e-5)
        assert env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="uncertainty_ema"):
        make(tiny_checkpoint, uncertainty_ema=1.0)


def test_sequence_uncertainty_scores_the_samples_carried_through_the_window(tiny_checkpoint):
    import torch

    env = CVAERelocEnv(checkpoint=tiny_checkpoint, n_samples=8, m_samples=512, uncertainty_window=3)
    assert "uncertainty_sequence" in env.observation_space.spaces
    obs, info = env.reset(seed=0, options={"start": "mapped"})
    # one frame: the window holds only this frame, so it is the plain score
    assert info["uncertainty_sequence"] == pytest.approx(info["uncertainty"], abs=1e-4)
    frames = [(env._last["samples"], info["world_from_cam"], env.model.features(env._last["image"][None]))]
    for a in (0, 4, 2):
        obs, _, _, _, info = env.step(a)
        assert env.observation_space.contains(obs)
        frames.append((env._last["samples"], info["world_from_cam"], env.model.features(env._last["image"][None])))
    assert len(env._history) == 2  # window 3 = this frame + the 2 before
    # recompute the last value by hand: carry the samples to the two earlier frames and score them there
    samples, T, _ = frames[-1]
    ll_now = env._last["log_lik"]
    g_terms = []
    for _s_tau, T_tau, f_tau in frames[-3:-1]:
        carried = torch.as_tensor(samples).float() @ torch.as_tensor(np.linalg.inv(T) @ T_tau).float()
        g_terms.append(
            env.model.log_likelihood(carried[None], m=512, features=f_tau, generator=torch.Generator().manual_seed(0))[
                0
            ]
            .double()
            .mean()
        )
    by_hand = -(float(np.mean(ll_now)) + sum(float(t) for t in g_terms)) / 3
    assert info["uncertainty_sequence"] == pytest.approx(by_hand, abs=0.05)
    obs, info = env.reset(seed=1)
    assert len(env._history) == 1 and info["uncertainty_sequence"] == pytest.approx(info["uncertainty"], abs=1e-4)
    for bad in (1, -2, 2.5, True):
        with pytest.raises(ValueError, match="uncertainty_window"):
            make(tiny_checkpoint, uncertainty_window=bad)
