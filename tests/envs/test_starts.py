"""``start_families``: the OOD families a default start draws from, at resets and at autoresets."""

import numpy as np
import pytest

from envs.starts import DEFAULT_START_FAMILIES, check_start_families
from envs.vector import CVAERelocVectorEnv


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
    assert check_start_families(DEFAULT_START_FAMILIES) == ("lateral", "height", "yaw", "pitch")


@pytest.mark.parametrize("bad", [(), "yaw", ("yaw", "yaw"), ("sideways",), (3,), {"yaw": 1}, None])
def test_bad_start_families(bad):
    with pytest.raises(ValueError, match="start_families must be a non-empty sequence of distinct names of"):
        check_start_families(bad)
