"""The batched vector env: Gymnasium's vector contract, and env i == a single env seeded the same way.

Tolerance: the batched backbone and GEMMs round differently from batches of one, so floats are compared
as |a - b| <= atol + rtol * |b|; poses, flags and everything discrete exactly.
- The tiny checkpoint (measured: features differ by ~2.5e-5, observations and uncertainties by <= 2e-4
  after a dozen steps): atol = FLOAT_ATOL, rtol = 0.
- The bundled model (EfficientNet-Lite0, 128 px, N = M = 32): also rtol = FLOAT_RTOL. Its scores are
  means of log-likelihoods that reach -1e11 for far-off samples, so a rounding difference in a feature
  moves an uncertainty of 47 nats by up to 0.3 (measured, 7e-3 relative; the median view by 1e-6).
"""

import multiprocessing
import os
import re
import threading

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import envs  # noqa: F401  (registers CVAEReloc-v0)
import envs.core as core_module
from envs.cvae_reloc import CVAERelocEnv
from envs.setup import bundled_checkpoint_path
from envs.vector import CVAERelocVectorEnv

FLOAT_ATOL = 5e-3
FLOAT_RTOL = 2e-2
EXACT_KEYS = {"world_from_cam", "collision", "success", "light_scale", "distance_to_map_m", "distance_to_map_deg"}


def assert_batches_match(a, b, where: str, atol: float = FLOAT_ATOL, rtol: float = 0.0) -> None:
    """Two batched observations or infos agree: exactly for EXACT_KEYS, masks and non-floats; floats to
    ``atol + rtol * |b|`` (both 0: bit for bit)."""
    assert set(a) == set(b), (where, sorted(set(a) ^ set(b)))
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            assert_batches_match(x, y, f"{where}/{key}", atol, rtol)
        elif isinstance(x, np.ndarray) and x.dtype == object:
            for i, (u, v) in enumerate(zip(x, y)):
                if u is None or v is None:
                    assert u is None and v is None, (where, key, i)
                else:
                    assert_batches_match(u, v, f"{where}/{key}[{i}]", atol, rtol)
        else:
            x, y = np.asarray(x), np.asarray(y)
            assert x.shape == y.shape and x.dtype == y.dtype, (where, key, x.shape, y.shape, x.dtype, y.dtype)
            if key in EXACT_KEYS or key.startswith("_") or x.dtype.kind not in "f" or atol == rtol == 0:
                np.testing.assert_array_equal(x, y, err_msg=f"{where}: {key}")
            else:
                np.testing.assert_allclose(x, y, rtol=rtol, atol=atol, err_msg=f"{where}: {key}")


def _step_both(a, b, actions, where: str, atol: float = FLOAT_ATOL, rtol: float = 0.0) -> np.ndarray:
    """Step two vector envs with the same actions, check that they agree, return the ended envs."""
    ra, rb = a.step(actions), b.step(actions)
    assert_batches_match(ra[0], rb[0], f"{where} obs", atol, rtol)
    assert_batches_match(ra[4], rb[4], f"{where} info", atol, rtol)
    np.testing.assert_allclose(ra[1], rb[1], rtol=rtol, atol=atol, err_msg=f"{where} reward")
    np.testing.assert_array_equal(ra[2], rb[2], err_msg=f"{where} terminated")
    np.testing.assert_array_equal(ra[3], rb[3], err_msg=f"{where} truncated")
    return ra[2] | ra[3]


@pytest.fixture
def vec_kwargs(tiny_kwargs):
    return {**tiny_kwargs, "max_episode_steps": 4}


def test_make_vec_gives_the_batched_env_with_batched_spaces(vec_kwargs):
    vec = gym.make_vec("CVAEReloc-v0", num_envs=3, vectorization_mode="vector_entry_point", **vec_kwargs)
    assert isinstance(vec.unwrapped, CVAERelocVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = CVAERelocEnv(**{k: v for k, v in vec_kwargs.items() if k != "max_episode_steps"})
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert vec.observation_space == batch_space(single.observation_space, 3)
    assert vec.action_space == batch_space(single.action_space, 3)
    obs, info = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
    assert all(info[f"_{k}"].all() for k in info if not k.startswith("_"))
    for _ in range(3):
        obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())
        assert vec.observation_space.contains(obs)
        assert reward.shape == (3,) and reward.dtype == np.float64
        assert terminated.shape == truncated.shape == (3,) and terminated.dtype == truncated.dtype == np.bool_
        assert info["world_from_cam"].shape == (3, 4, 4)
    single.close()
    vec.close()
    vec.close()  # idempotent


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_env_i_equals_a_sync_vector_env_of_single_envs(vec_kwargs, mode):
    """Same seeds, same actions, episodes of 4 steps (autoreset included): the same numbers."""
    K = 3
    sync = gym.make_vec(
        "CVAEReloc-v0", num_envs=K, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **vec_kwargs
    )
    vec = gym.make_vec(
        "CVAEReloc-v0", num_envs=K, vectorization_mode="vector_entry_point", autoreset_mode=mode, **vec_kwargs
    )
    assert vec.metadata["autoreset_mode"] == mode
    oa, ia = sync.reset(seed=11)
    ob, ib = vec.reset(seed=11)
    assert_batches_match(oa, ob, "reset obs")
    assert_batches_match(ia, ib, "reset info")
    rng = np.random.default_rng(0)
    ended = sum(int(_step_both(sync, vec, rng.integers(0, 8, K), f"step {t}").sum()) for t in range(11))
    assert ended >= K  # episodes ended and were reset
    sync.close()
    vec.close()


@pytest.mark.skipif(not bundled_checkpoint_path().exists(), reason="bundled checkpoint missing")
def test_the_bundled_model_batched_equals_single_envs(gl):
    """The model and the settings that are benchmarked (the bundled EfficientNet-Lite0 model, 128 px,
    N = M = 32), at K = 6: the backbone's fused-activation kernel (from 4 images on) and its blocks of
    5 images with a remainder of 1, which the tiny checkpoint's 3 envs do not reach. Episodes of 5
    steps, so the autoreset is stepped too."""
    K, kw = 6, {"n_samples": 32, "m_samples": 32, "max_episode_steps": 5}
    sync = gym.make_vec("CVAEReloc-v0", num_envs=K, vectorization_mode="sync", **kw)
    vec = gym.make_vec("CVAEReloc-v0", num_envs=K, vectorization_mode="vector_entry_point", **kw)
    try:
        oa, ia = sync.reset(seed=3)
        ob, ib = vec.reset(seed=3)
        assert_batches_match(oa, ob, "reset obs", FLOAT_ATOL, FLOAT_RTOL)
        assert_batches_match(ia, ib, "reset info", FLOAT_ATOL, FLOAT_RTOL)
        rng = np.random.default_rng(0)
        ended = sum(
            int(_step_both(sync, vec, rng.integers(0, 8, K), f"step {t}", FLOAT_ATOL, FLOAT_RTOL).sum())
            for t in range(8)
        )
        assert ended >= K
    finally:
        sync.close()
        vec.close()


def test_disabled_autoreset_asks_for_a_masked_reset_and_then_equals_sync(vec_kwargs):
    """AutoresetMode.DISABLED: stepping an ended env is refused with the envs named; a reset with
    ``reset_mask`` restarts only those, and env i still equals Gymnasium's SyncVectorEnv in that mode."""
    K, mode = 3, AutoresetMode.DISABLED
    sync = gym.make_vec(
        "CVAEReloc-v0", num_envs=K, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **vec_kwargs
    )
    vec = gym.make_vec(
        "CVAEReloc-v0", num_envs=K, vectorization_mode="vector_entry_point", autoreset_mode=mode, **vec_kwargs
    )
    try:
        assert vec.metadata["autoreset_mode"] == mode
        oa, ia = sync.reset(seed=21)
        ob, ib = vec.reset(seed=21)
        assert_batches_match(oa, ob, "reset obs")
        rng = np.random.default_rng(1)

        def masked_reset(mask: np.ndarray, where: str) -> None:
            oa, ia = sync.reset(options={"reset_mask": mask.copy()})
            ob, ib = vec.reset(options={"reset_mask": mask.copy()})
            assert_batches_match(oa, ob, f"{where} obs")
            assert_batches_match(ia, ib, f"{where} info")
            np.testing.assert_array_equal(ib["_world_from_cam"], mask)

        partial = 0
        for t in range(10):
            if t == 1:  # env 0 restarts early, so the episodes end at different steps
                masked_reset(np.array([True, False, False]), "early reset")
            done = _step_both(sync, vec, rng.integers(0, 8, K), f"step {t}")
            if done.any():
                with pytest.raises(
                    RuntimeError, match=re.escape(f"envs {np.flatnonzero(done).tolist()} ended: reset them")
                ):
                    vec.step(rng.integers(0, 8, K))  # refused before anything moves
                masked_reset(done, f"masked reset {t}")
                partial += int(not done.all())
        assert partial >= 3  # envs ended apart from the others (4 when no episode terminates early)
    finally:
        sync.close()
        vec.close()


def test_inference_threads_split_the_batch_and_give_the_same_numbers(vec_kwargs):
    """inference_threads=3 on 5 cameras: chunks of 2, 1, 2, each rendered on its own (in order) and run in
    2 pool threads and the caller, each with one intra-op thread; the numbers equal one batch's (up to
    FLOAT_ATOL) and close stops the pool."""
    threads = torch.get_num_threads()
    try:
        a = CVAERelocVectorEnv(5, **vec_kwargs)
        b = CVAERelocVectorEnv(5, inference_threads=3, **vec_kwargs)
        assert torch.get_num_threads() == 1 and b.core.inference_threads == 3
        oa, ia = a.reset(seed=3)
        ob, ib = b.reset(seed=3)
        assert_batches_match(oa, ob, "reset obs")
        assert_batches_match(ia, ib, "reset info")
        pool = [t for t in threading.enumerate() if t.name.startswith("cvae-reloc-inference")]
        assert len(pool) == 2, pool
        b.core.timings = {}
        render_many, views = b.core.renderer.render_many, []
        b.core.renderer.render_many = lambda scene, T, **kw: views.append(len(T)) or render_many(scene, T, **kw)
        rng = np.random.default_rng(1)
        for t in range(6):
            actions = rng.integers(0, 8, 5)
            ra, rb = a.step(actions), b.step(actions)
            assert_batches_match(ra[0], rb[0], f"step {t} obs")
            assert_batches_match(ra[4], rb[4], f"step {t} info")
            np.testing.assert_allclose(ra[1], rb[1], rtol=0, atol=FLOAT_ATOL)
        assert views == [5, 2, 1, 2] * 6  # the renderer is shared: a's one call, then one per chunk of b
        assert set(b.core.timings) == {"render", "backbone", "scoring"}
        a.close()
        b.close()
        for thread in pool:
            thread.join(timeout=5)
        assert not any(thread.is_alive() for thread in pool)
    finally:
        torch.set_num_threads(threads)


def test_inference_processes_give_the_bits_of_inference_threads(vec_kwargs, process_ended):
    """inference_processes=3 on 5 cameras: chunks of 2, 1, 2, the first two rendered and run in 2 worker
    processes (their own renderer and model, one intra-op thread each) and the last in the caller. With the
    chunks of inference_threads=3 they run the same kernels on the same batch sizes, so every number is the
    same bit for bit, through SAME_STEP autoresets (the generators' states go to the workers and back)
    and a masked reset of 2 cameras (chunks of 1 and 1). close ends the workers."""
    threads = torch.get_num_threads()
    kw = {**vec_kwargs, "autoreset_mode": AutoresetMode.SAME_STEP}
    try:
        a = CVAERelocVectorEnv(5, inference_threads=3, **kw)
        b = CVAERelocVectorEnv(5, inference_processes=3, **kw)
        assert torch.get_num_threads() == 1 and b.core.worker_pids == ()  # the workers start at the first step
        ra, rb = a.reset(seed=3), b.reset(seed=3)
        assert_batches_match(ra[0], rb[0], "reset obs", atol=0)
        assert_batches_match(ra[1], rb[1], "reset info", atol=0)
        pids = b.core.worker_pids
        assert len(pids) == 2 and os.getpid() not in pids
        b.core.timings = {}
        rng = np.random.default_rng(1)
        ended = 0
        for t in range(9):
            actions = rng.integers(0, 8, 5)
            ra, rb = a.step(actions), b.step(actions)
            for x, y, what in zip(ra, rb, ("obs", "reward", "terminated", "truncated", "info")):
                if isinstance(x, dict):
                    assert_batches_match(x, y, f"step {t} {what}", atol=0)
                else:
                    np.testing.assert_array_equal(x, y, err_msg=f"step {t} {what}")
            ended += int((ra[2] | ra[3]).sum())
            if t == 4:
                mask = np.array([False, True, False, False, True])
                seeds = [None, 7, None, None, 8]
                ra = a.reset(seed=seeds, options={"reset_mask": mask})
                rb = b.reset(seed=seeds, options={"reset_mask": mask})
                assert_batches_match(ra[0], rb[0], "masked reset obs", atol=0)
                assert_batches_match(ra[1], rb[1], "masked reset info", atol=0)
        assert ended >= 5  # SAME_STEP autoresets happened
        assert set(b.core.timings) == {"render", "backbone", "scoring"}
        assert all(v > 0 for v in b.core.timings.values())
        assert b.core.worker_pids == pids  # the same workers throughout
        a.close()
        b.close()
        assert all(process_ended(pid) for pid in pids)
    finally:
        torch.set_num_threads(threads)


def test_inference_workers_that_loaded_other_weights_are_refused(vec_kwargs, monkeypatch):
    """The workers load the checkpoint themselves; the env checks that their weights are its own."""
    threads = torch.get_num_threads()
    monkeypatch.setattr(core_module, "backbone_fingerprint", lambda model: "not the workers' digest")
    try:
        vec = CVAERelocVectorEnv(2, inference_processes=2, **vec_kwargs)
        before = {p.pid for p in multiprocessing.active_children()}
        with pytest.raises(RuntimeError, match="inference worker 0 loaded other weights than this env from .*tiny"):
            vec.reset(seed=0)
        assert {p.pid for p in multiprocessing.active_children()} <= before  # the workers were ended
        vec.close()
    finally:
        torch.set_num_threads(threads)


def test_next_step_autoreset_semantics(vec_kwargs):
    vec = CVAERelocVectorEnv(2, **vec_kwargs)
    vec.reset(seed=0)
    for _ in range(4):
        _, _, terminated, truncated, _ = vec.step(np.array([0, 1]))
    assert (terminated | truncated).all()  # truncated at max_episode_steps = 4 (if not terminated first)
    obs, reward, terminated, truncated, info = vec.step(np.array([0, 1]))  # the reset step: actions ignored
    np.testing.assert_array_equal(reward, 0.0)
    assert not terminated.any() and not truncated.any()
    assert not info["collision"].any()
    vec.close()


def test_same_seed_same_numbers_and_int_seed_means_seed_plus_i(tiny_kwargs):
    a = CVAERelocVectorEnv(3, **tiny_kwargs)
    b = CVAERelocVectorEnv(3, **tiny_kwargs)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=[5, 6, 7])
    for key in oa:
        np.testing.assert_array_equal(oa[key], ob[key])
    oc, _ = a.reset(seed=6)
    assert not np.array_equal(oa["pose_samples"], oc["pose_samples"])
    np.testing.assert_allclose(oc["pose_samples"][0], oa["pose_samples"][1], atol=FLOAT_ATOL)  # env 0 seeded 6
    a.close()
    b.close()


def test_reset_mask_resets_only_the_masked_envs(tiny_kwargs):
    vec = CVAERelocVectorEnv(3, **tiny_kwargs)
    obs0, _ = vec.reset(seed=0)
    obs1, info1 = vec.reset(seed=[None, 42, None], options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs1["pose_samples"][[0, 2]], obs0["pose_samples"][[0, 2]])
    assert not np.array_equal(obs1["pose_samples"][1], obs0["pose_samples"][1])
    np.testing.assert_array_equal(info1["_world_from_cam"], [False, True, False])
    vec.close()


def test_render_returns_one_frame_per_env(tiny_kwargs):
    vec = CVAERelocVectorEnv(2, render_mode="rgb_array", **tiny_kwargs)
    vec.reset(seed=0)
    frames = vec.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.shape == (256, 512, 3) and f.dtype == np.uint8 for f in frames)
    vec.close()


def test_async_vector_envs_fork_and_spawn_close_with_no_children_left(tiny_checkpoint, run_py):
    """make_vec(async) in a fresh interpreter (default 'fork' context) and with 'spawn'; workers use one
    intra-op thread while the parent has two.

    A fresh process is needed: this test process already holds a GL context, and GL contexts do
    not survive fork() (synth_scenes then raises a clear error instead of hanging)."""
    code = f"""
import multiprocessing as mp
import gymnasium as gym, numpy as np, torch
import envs
torch.set_num_threads(2)
for kw in ({{}}, {{"context": "spawn"}}):
    v = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="async", vector_kwargs=kw,
                     checkpoint=r"{tiny_checkpoint}", n_samples=4, m_samples=4)
    obs, info = v.reset(seed=[0, 1])
    assert obs["pose_samples"].shape == (2, 4, 7), obs["pose_samples"].shape
    obs, r, term, trunc, info = v.step(np.array([0, 4]))
    assert r.shape == (2,)
    assert v.get_attr("torch_threads") == (1, 1), v.get_attr("torch_threads")
    v.close()
    assert mp.active_children() == [], mp.active_children()
assert torch.get_num_threads() == 2
print("ok")
"""
    out = run_py(code)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ok" in out.stdout


def test_device_auto_resolves_and_generators_stay_on_the_cpu(tiny_kwargs):
    env = CVAERelocEnv(device="auto", **tiny_kwargs)
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert env.setup.device.type == want and env.model.device.type == want
    env.reset(seed=0)
    assert env.core.generators[0].device.type == "cpu"  # the same draws on every device (reloc.rng)
    env.close()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_single_and_vector_env_run_on_cuda(tiny_kwargs):
    env = CVAERelocEnv(device="cuda", **tiny_kwargs)
    obs_gpu, _ = env.reset(seed=0)
    assert env.model.device.type == "cuda"
    cpu = CVAERelocEnv(device="cpu", **tiny_kwargs)
    obs_cpu, _ = cpu.reset(seed=0)
    np.testing.assert_allclose(obs_gpu["pose_samples"], obs_cpu["pose_samples"], atol=1e-2)
    vec = CVAERelocVectorEnv(4, device="cuda", **tiny_kwargs)
    vec.reset(seed=0)
    obs, *_ = vec.step(np.arange(4))
    assert obs["pose_samples"].shape == (4, 8, 7)
    for e in (env, cpu, vec):
        e.close()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_inference_threads_are_a_cpu_option(tiny_kwargs):
    threads = torch.get_num_threads()
    try:
        for name in ("inference_threads", "inference_processes"):
            with pytest.raises(ValueError, match=f"{name}=2 is a CPU option"):
                CVAERelocVectorEnv(2, device="cuda", **{name: 2}, **tiny_kwargs)
    finally:
        torch.set_num_threads(threads)
