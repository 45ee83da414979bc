"""The Gymnasium contract of CVAEReloc-v0 (tiny model for speed; the bundled one in test_off_map)."""

import gc
import math
import os
import warnings
import weakref

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401  (registers CVAEReloc-v0)
from envs.cvae_reloc import CVAERelocEnv
from envs.rendering import PANEL
from envs.starts import DEFAULT_START_FAMILIES
from reloc.checkpoint import CheckpointError
from synth_scenes import OOD_FAMILIES

# Gymnasium's checker warns about these, by design of this env (documented allow-list):
#  - none at present; keep the list explicit so that a new warning fails the test.
ALLOWED_WARNINGS: tuple[str, ...] = ()


def test_gymnasium_check_env_passes_without_warnings(tiny_kwargs):
    # the unwrapped env of gym.make, so that it has a spec (the checker re-creates it per render mode)
    env = gym.make("CVAEReloc-v0", include_image=True, render_mode="rgb_array", **tiny_kwargs).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=False)
    msgs = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    msgs = [m for m in msgs if "pkg_resources" not in m]  # third-party import noise
    assert not msgs, msgs
    env.close()
    env.close()  # idempotent


def test_continuous_variant_passes_check_env(tiny_kwargs):
    env = gym.make("CVAEReloc-v0", continuous=True, **tiny_kwargs).unwrapped
    check_env(env)
    assert env.action_space.shape == (4,)
    env.close()


def test_registration_is_versioned_deterministic_and_has_both_entry_points():
    spec = gym.spec("CVAEReloc-v0")
    assert spec.nondeterministic is False
    assert spec.max_episode_steps == 100
    assert spec.entry_point == "envs.cvae_reloc:CVAERelocEnv"
    assert spec.vector_entry_point == "envs.vector:CVAERelocVectorEnv"


def test_info_carries_ground_truth_and_obs_does_not(make_env):
    env = make_env()
    obs, info = env.reset(seed=0, options={"start": "mapped"})
    assert set(obs) == {"pose_samples", "uncertainty", "sample_spread"}
    assert env.observation_space.contains(obs)
    for key in (
        "world_from_cam",
        "t_err_m",
        "r_err_deg",
        "closest_t_err_m",
        "closest_r_err_deg",
        "distance_to_map_m",
        "distance_to_map_deg",
        "epistemic_score",
        "uncertainty",
        "uncertainty_raw",
        "light_scale",
        "collision",
        "success",
    ):
        assert key in info
    assert info["world_from_cam"].shape == (4, 4)
    assert info["closest_t_err_m"] <= info["t_err_m"] + 1e-9
    assert info["closest_r_err_deg"] <= info["r_err_deg"] + 1e-9
    assert info["distance_to_map_m"] < 0.5
    assert info["uncertainty_raw"] == pytest.approx(-info["epistemic_score"], rel=1e-6)
    u = info["uncertainty_raw"]
    assert info["uncertainty"] == pytest.approx(np.sign(u) * np.log1p(abs(u)), rel=1e-6)  # symlog
    assert obs["uncertainty"][0] == pytest.approx(info["uncertainty"], rel=1e-6)
    q = obs["pose_samples"][:, 3:]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)  # unit quaternions
    assert np.all(q[:, 0] >= 0)


def test_reset_options_place_the_camera(make_env):
    env = make_env()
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
    _, info = env.reset(seed=0, options={"ood_family": "unseen", "level": 2.0})
    assert info["distance_to_map_m"] > 1.0
    _, info = env.reset(seed=0, options={"start": "random"})
    assert env.scene.free_space_contains(info["world_from_cam"][:3, 3])


def test_default_start_draws_offset_families_of_synth_scenes(make_env):
    """The default OOD start uses synth_scenes' OOD families of kind offset that the actions can undo, at
    non-zero levels."""
    offsets = tuple(n for n, f in OOD_FAMILIES.items() if f.kind == "offset")
    assert DEFAULT_START_FAMILIES == tuple(n for n in offsets if n != "height")
    env = make_env()
    far = 0
    for seed in range(12):
        _, info = env.reset(seed=seed)
        far += info["distance_to_map_m"] > 0.15 or info["distance_to_map_deg"] > 4
    assert far >= 9  # every default level is off the map; jitter may bring a few close


def test_camera_never_leaves_free_space(make_env):
    env = make_env()
    env.reset(seed=0, options={"start": "mapped"})
    collisions = 0
    for action in [3] * 30 + [0] * 10 + [2] * 30:  # strafe into a wall, keep pushing
        _, _, _, _, info = env.step(action)
        assert env.scene.free_space_contains(info["world_from_cam"][:3, 3])
        collisions += info["collision"]
    assert collisions > 0


def test_actions_move_the_camera_as_documented(make_env):
    env = make_env(move_step=0.25, turn_step_deg=15.0, pitch_step_deg=10.0)
    _, info = env.reset(seed=0, options={"world_from_cam": np.array(_pose((0.0, 1.5, -6.0)))})
    T0 = info["world_from_cam"]
    _, _, _, _, info = env.step(0)  # forward: along the view direction -z (yaw 0)
    np.testing.assert_allclose(info["world_from_cam"][:3, 3] - T0[:3, 3], [0, 0, -0.25], atol=1e-9)
    _, _, _, _, info = env.step(4)  # turn left: +15 deg yaw, no translation
    forward = info["world_from_cam"][:3, :3] @ np.array([0.0, 0.0, -1.0])
    assert math.degrees(math.atan2(-forward[0], -forward[2])) == pytest.approx(15.0, abs=1e-6)
    _, _, _, _, info = env.step(6)  # look up: +10 deg pitch
    forward = info["world_from_cam"][:3, :3] @ np.array([0.0, 0.0, -1.0])
    assert math.degrees(math.asin(forward[1])) == pytest.approx(10.0, abs=1e-6)


def _pose(position):
    T = np.eye(4)
    T[:3, 3] = position
    return T


def test_rewards_follow_the_named_function(make_env):
    """confident_correct: gain * clip(U_prev - U) - cost (+ bonus on success); uncertainty: no bonus."""
    for reward in ("confident_correct", "uncertainty", "error"):
        env = make_env(reward=reward, uncertainty_gain=0.3, step_cost=0.05, success_bonus=2.0)
        _, info = env.reset(seed=1, options={"start": "mapped"})
        u_prev = info["uncertainty"]
        for a in (0, 1, 4, 5):
            _, r, term, trunc, info = env.step(a)
            u = info["uncertainty"]
            if reward == "error":
                want = -info["t_err_m"] - 0.05 + 2.0 * info["success"]
            else:
                want = 0.3 * float(np.clip(u_prev - u, -10, 10)) - 0.05
                want += 2.0 * info["success"] if reward == "confident_correct" else 0.0
            assert r == pytest.approx(want, abs=1e-9)
            assert term == (info["success"] and reward != "uncertainty")
            assert trunc is False
            u_prev = u
            if term:
                break


def test_bad_checkpoint_fails_at_construction(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt.pt"):
        CVAERelocEnv(checkpoint=bad)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        CVAERelocEnv(checkpoint=tmp_path / "missing.pt")


class _Evil:
    """Unpickling this would run code (create a file): a checkpoint holding it must be refused unrun."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_checkpoint_with_pickled_code_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "code_ran"
    path = tmp_path / "evil.pt"
    torch.save({"format": "cvae-reloc-checkpoint", "format_version": 1, "payload": _Evil(marker)}, path)
    with pytest.raises(
        CheckpointError, match="evil.pt is not a cvae-reloc checkpoint: it holds code or classes"
    ) as info:
        CVAERelocEnv(checkpoint=path)
    assert not marker.exists()
    assert "weights_only" not in str(info.value)  # no advice to retry the untrusted file unsafely


def test_render_after_close_says_so(make_env):
    env = make_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match=r"render\(\) after close\(\)"):
        env.render()


def test_render_rgb_array_layout(make_env):
    env = make_env(render_mode="rgb_array", include_image=True)
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (PANEL, 2 * PANEL, 3)
    assert frame[:, PANEL:].std() > 5  # the map is drawn
    # the left panel is the camera view, nearest-neighbour scaled
    scale = PANEL // obs["image"].shape[0]
    np.testing.assert_array_equal(frame[::scale, :PANEL:scale], obs["image"])


def test_registered_and_makeable_from_fresh_interpreter(tiny_checkpoint, run_py):
    code = (
        "import gymnasium as gym; "
        f"env = gym.make('envs:CVAEReloc-v0', checkpoint=r'{tiny_checkpoint}', n_samples=4, m_samples=4); "
        "obs, info = env.reset(seed=0); "
        "assert env.spec.max_episode_steps == 100; print('ok')"
    )
    out = run_py(code)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ok" in out.stdout


def test_importing_envs_changes_no_global_state(run_py):
    """Registration only: no torch import, no thread setting, no fork hooks."""
    code = (
        "import sys, os, torch; n = torch.get_num_threads(); import envs; "
        "assert torch.get_num_threads() == n; "
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    os._exit(0 if torch.get_num_threads() == n else 3)\n"
        "_, status = os.waitpid(pid, 0); assert os.waitstatus_to_exitcode(status) == 0, status\n"
        "print('ok')"
    )
    out = run_py(code, env_vars={"OMP_NUM_THREADS": "2"})
    assert out.returncode == 0, out.stderr[-2000:]
    out = run_py("import sys, envs; print('torch' in sys.modules)")
    assert out.stdout.strip() == "False", out.stderr[-2000:]


def test_no_leaks_over_many_make_reset_step_close_cycles(tiny_kwargs):
    """Closed envs are freed (no reference cycles keep them alive) and memory stays flat."""

    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    refs, sizes = [], []
    for cycle in range(24):
        env = gym.make("CVAEReloc-v0", **tiny_kwargs)
        env.reset(seed=cycle)
        for a in range(4):
            env.step(a)
        env.close()
        refs.append(weakref.ref(env.unwrapped))
        del env
        gc.collect()
        sizes.append(rss_mb())
    assert sum(r() is not None for r in refs) == 0
    growth = sizes[-1] - sizes[7]  # after warm-up (allocator pools, GL buffers)
    assert growth < 40, (sizes[7], sizes[-1])


def test_fused_backbone_is_the_default_and_matches_the_backbone_as_trained(tiny_kwargs):
    """fuse_backbone (the default) folds the frozen backbone's BatchNorm: the same observations as the
    backbone as trained, up to float rounding (features ~1e-6 relative; after scoring within 5e-3)."""
    fused, plain = CVAERelocEnv(**tiny_kwargs), CVAERelocEnv(fuse_backbone=False, **tiny_kwargs)
    assert fused.model.backbone_fused and not plain.model.backbone_fused
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.model.backbone.modules())
    oa, _ = fused.reset(seed=4)
    ob, _ = plain.reset(seed=4)
    for t in range(5):
        for key in oa:
            np.testing.assert_allclose(oa[key], ob[key], rtol=0, atol=5e-3, err_msg=f"step {t}: {key}")
        oa, *_ = fused.step(t % 8)
        ob, *_ = plain.step(t % 8)
    fused.close()
    plain.close()


def test_check_env_passes_on_a_headless_machine(tiny_kwargs, monkeypatch, caplog):
    """No screen and no SDL_VIDEODRIVER: check_env makes an env per declared render mode, "human"
    included, and resets it; its window is drawn with SDL's dummy driver (never the EGL "offscreen"
    one, which would break the views' renderer), and the views still render afterwards."""
    pygame = pytest.importorskip("pygame")
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    pygame.display.quit()  # as in a fresh process: SDL picks its driver at the next init
    env = gym.make("CVAEReloc-v0", render_mode="rgb_array", **tiny_kwargs).unwrapped
    assert "human" in env.metadata["render_modes"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=False)
    assert not [str(w.message) for w in caught if "pkg_resources" not in str(w.message)]
    human = gym.make("CVAEReloc-v0", render_mode="human", **tiny_kwargs)
    human.reset(seed=0)
    assert pygame.display.get_driver() == "dummy"
    assert "drawn with SDL's dummy video driver and not shown" in caplog.text
    assert "SDL_VIDEODRIVER" not in os.environ  # set only while SDL started
    human.close()
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (PANEL, 2 * PANEL, 3) and frame.std() > 0  # the renderer survived the window
    env.close()
