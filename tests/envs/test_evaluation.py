"""Evaluation on seeded starts: every agent gets the same starts, episodes end as documented, the episode
statistics add up, and the bootstrap intervals behave like intervals."""

import numpy as np
import pytest

from envs.agents import make_agent
from envs.evaluation import (
    FAMILY_SEED_STRIDE,
    EpisodeTracker,
    bootstrap_interval,
    evaluate_on_starts,
    paired_difference_interval,
    start_seed,
    summarize_episodes,
)
from envs.vector import CVAERelocVectorEnv


class Always:
    """A policy that plays one action everywhere (deterministic, observation-blind)."""

    def __init__(self, action: int) -> None:
        self.action = action

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.full(len(obs["uncertainty"]), self.action), None


def _infos(k, success=None, u=1.0):
    return {
        "success": np.zeros(k, bool) if success is None else np.asarray(success),
        "uncertainty": np.full(k, u),
        "t_err_m": np.full(k, 2.0),
        "r_err_deg": np.full(k, 3.0),
        "distance_to_map_m": np.full(k, 0.5),
    }


def test_tracker_sums_returns_counts_steps_and_remembers_success():
    tr = EpisodeTracker(2)
    assert tr.update([1.0, 0.5], [False, False], _infos(2, [False, True])) == []
    ended = tr.update([2.0, 0.5], [True, False], _infos(2, u=7.0))
    assert ended == [
        {
            "env": 0,
            "episode_return": 3.0,
            "length": 2,
            "success": False,
            "final_uncertainty": 7.0,
            "final_t_err_m": 2.0,
            "final_r_err_deg": 3.0,
            "final_distance_to_map_m": 0.5,
        }
    ]
    (ep,) = tr.update([0.0, 1.0], [True, True], _infos(2))[1:]
    assert ep["success"] and ep["length"] == 3 and ep["episode_return"] == 2.0  # success at its first step counts
    (ep,) = tr.update([4.0, 0.0], [True, False], _infos(2))
    assert ep["length"] == 1 and ep["episode_return"] == 4.0  # env 0 ended at step 3 too: a fresh one-step episode
    with pytest.raises(ValueError, match=r"infos lack \['r_err_deg'\]"):
        tr.update([0, 0], [0, 0], {k: v for k, v in _infos(2).items() if k != "r_err_deg"})
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        tr.update([0.0], [True], _infos(2))


def test_bootstrap_interval_brackets_the_mean_and_narrows_with_n():
    rng = np.random.default_rng(0)
    small, large = (rng.random(n) < 0.3 for n in (25, 400))
    lo_s, hi_s = bootstrap_interval(small)
    lo_l, hi_l = bootstrap_interval(large)
    assert lo_s <= small.mean() <= hi_s and lo_l <= large.mean() <= hi_l
    assert (hi_l - lo_l) < 0.6 * (hi_s - lo_s)  # sd ~ 1/sqrt(n): 4x narrower in theory
    assert 0.06 < hi_l - lo_l < 0.12  # 2 * 1.96 * sqrt(0.3 * 0.7 / 400) = 0.090
    assert bootstrap_interval([1.0] * 10) == (1.0, 1.0)
    assert bootstrap_interval(small, seed=3) == bootstrap_interval(small, seed=3)
    assert all(np.isnan(bootstrap_interval([])))
    assert paired_difference_interval([1, 0, 1], [1, 0, 1]) == (0.0, 0.0, 0.0)
    d, lo, hi = paired_difference_interval(large.astype(float), np.zeros(400))
    assert lo < d < hi and lo > 0.2
    with pytest.raises(ValueError, match="paired"):
        paired_difference_interval([1, 0], [1])
    with pytest.raises(ValueError, match="level must be in"):
        bootstrap_interval([1.0], level=95)


@pytest.fixture
def eval_venv(tiny_kwargs):
    venv = CVAERelocVectorEnv(3, max_episode_steps=4, **tiny_kwargs)
    yield venv
    venv.close()


def test_every_agent_gets_the_same_seeded_starts(eval_venv):
    families = ("yaw", "lateral")
    a = evaluate_on_starts(Always(0), eval_venv, families, 4, seed=7, name="forward")
    b = evaluate_on_starts(make_agent("random", eval_venv.single_action_space, 0), eval_venv, families, 4, seed=7)
    again = evaluate_on_starts(Always(0), eval_venv, families, 4, seed=7, name="forward")
    assert len(a) == len(b) == 8  # 4 starts per family; K = 3 pads the second batch, its extra episode dropped
    assert [(r.family, r.start, r.seed) for r in a] == [(r.family, r.start, r.seed) for r in b]
    assert [r.seed for r in a[:4]] == [start_seed(7, 0, j) for j in range(4)] == [7, 8, 9, 10]
    assert a[4].seed == 7 + FAMILY_SEED_STRIDE
    for x, y in zip(a, b):  # the same start: the same first observation
        assert x.start_uncertainty == pytest.approx(y.start_uncertainty, abs=5e-3)
        assert x.start_distance_to_map_m == y.start_distance_to_map_m
    assert a == again  # deterministic policy, same seeds: the same episodes
    yaw, lateral = a[:4], a[4:]
    assert min(r.start_distance_to_map_deg for r in yaw) > 4  # yaw starts are rotated off the map
    assert min(r.start_distance_to_map_m for r in lateral) > 0.15  # lateral starts are displaced
    assert all(1 <= r.length <= 4 for r in a + b)
    assert all(r.length == 4 or r.success for r in a + b)  # an episode ends at success or the time limit


def test_summary_counts_and_bounds(eval_venv):
    records = evaluate_on_starts(Always(4), eval_venv, ("pitch",), 3, name="turn")
    rows = summarize_episodes(records)
    assert [(r["agent"], r["family"], r["n"]) for r in rows] == [("turn", "pitch", 3), ("turn", "all", 3)]
    for row in rows:
        assert row["success_low"] <= row["success_rate"] <= row["success_high"]
        assert row["success_rate"] == np.mean([r.success for r in records])


def test_evaluation_refuses_what_it_cannot_score(tiny_kwargs, eval_venv):
    with pytest.raises(ValueError, match="time limit"):
        evaluate_on_starts(Always(0), CVAERelocVectorEnv(2, max_episode_steps=None, **tiny_kwargs), ["yaw"], 1)
    with pytest.raises(ValueError, match="NEXT_STEP"):
        evaluate_on_starts(Always(0), CVAERelocVectorEnv(2, autoreset_mode="SameStep", **tiny_kwargs), ["yaw"], 1)
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        evaluate_on_starts(Always(0), eval_venv, ["yaw"], 0)
    with pytest.raises(ValueError, match="unknown OOD family"):
        evaluate_on_starts(Always(0), eval_venv, ["sideways"], 1)
