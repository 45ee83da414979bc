"""``start_families``: the OOD families a default start draws from, at resets and at autoresets."""

import numpy as np
import pytest

from envs.starts import DEFAULT_START_FAMILIES, check_start_families, draw_start, parse_reset_options
from envs.vector import CVAERelocVectorEnv
from synth_scenes import make_scene


def _is_yaw(info) -> np.ndarray:
    """Yaw starts: on the path's line, turned; lateral starts: displaced, not turned (jitter aside)."""
    return (np.asarray(info["distance_to_map_deg"]) > 4) & (np.asarray(info["distance_to_map_m"]) < 0.15)


def test_start_families_restrict_resets_and_autoresets(tiny_kwargs):
    for family, expected in (("yaw", True), ("lateral", False)):
        venv = CVAERelocVectorEnv(4, max_episode_steps=1, start_families=(family,), **tiny_kwargs)
        _, info = venv.reset(seed=0)
        seen = [_is_yaw(info)]
        for _ in range(3):  # max_episode_steps=1: every other step is an autoreset (NEXT_STEP)
            _, _, _, _, info = venv.step(np.zeros(4, dtype=np.int64))
            _, _, _, _, info = venv.step(np.zeros(4, dtype=np.int64))  # the autoreset's first observation
            seen.append(_is_yaw(info))
        venv.close()
        assert (np.concatenate(seen) == expected).mean() >= 0.9, (family, seen)


def test_default_start_families_and_single_env(make_env):
    env = make_env(start_families=["pitch"])
    assert env.config.start_families == ("pitch",)
    for seed in range(4):
        _, info = env.reset(seed=seed)
        assert info["distance_to_map_deg"] > 4 and info["distance_to_map_m"] < 0.15
    assert make_env().config.start_families is None  # None: DEFAULT_START_FAMILIES
    assert check_start_families(DEFAULT_START_FAMILIES) == ("lateral", "yaw", "pitch")  # no vertical action


@pytest.mark.parametrize("bad", [(), "yaw", ("yaw", "yaw"), ("sideways",), (3,), {"yaw": 1}, None])
def test_bad_start_families(bad):
    with pytest.raises(ValueError, match="start_families must be a non-empty sequence of distinct names of"):
        check_start_families(bad)


def test_image_family_starts_carry_their_effect():
    """An image family's start is a mapped-like pose with the effect at the level and a seed from the rng;
    the other families' starts draw exactly as before (no extra draw) and carry no effect."""
    scene = make_scene("corridor", seed=0, landmarks=0)
    ref = scene.reference_trajectory()
    spec = parse_reset_options({"ood_family": "blur", "level": 2.0}, scene)
    a = draw_start(spec, scene, ref, np.random.default_rng(3))
    b = draw_start(spec, scene, ref, np.random.default_rng(3))
    assert (a.conditions.effect, a.conditions.level, a.light_scale) == ("blur", 2.0, 1.0)
    assert a.conditions == b.conditions and np.array_equal(a.position, b.position)
    lit = draw_start(
        parse_reset_options({"ood_family": "noise", "light_scale": 0.5}, scene), scene, ref, np.random.default_rng(0)
    )
    assert lit.conditions.effect == "noise" and lit.conditions.light_scale == 0.5 and lit.conditions.level > 0
    yaw = draw_start(parse_reset_options({"ood_family": "yaw"}, scene), scene, ref, np.random.default_rng(3))
    assert yaw.conditions.effect == "none"
    with pytest.raises(ValueError, match=r"^occlusion level must be a finite number in \[0, 1\]"):
        parse_reset_options({"ood_family": "occlusion", "level": 1.5}, scene)


def test_env_renders_an_image_family_start(make_env):
    """``reset(options={"ood_family": "occlusion", "level": ...})``: the observed view is the clean view of
    the same pose with the occluder in it."""
    env = make_env(include_image=True)
    obs, info = env.reset(seed=0, options={"ood_family": "occlusion", "level": 0.5})
    core = env.unwrapped._core
    T = np.asarray(info["world_from_cam"]).reshape(4, 4)
    clean = core.renderer.render(core.scene, T)
    covered = np.abs(obs["image"].astype(int) - clean).sum(-1) > 0
    assert 0.3 < covered.mean() <= 0.5
    _, info = env.reset(seed=0, options={"ood_family": "occlusion", "level": 0.0})
    assert np.array_equal(
        env.unwrapped._core._last_images[0],
        core.renderer.render(core.scene, np.asarray(info["world_from_cam"]).reshape(4, 4)),
    )
    env.close()
