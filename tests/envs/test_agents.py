"""Baseline agents: the random agent is uniform and seeded, the uncertainty-seeking agent hill-climbs on the
observed uncertainty alone (keeps, undoes, redirects as documented) and does better than random on a landscape."""

import numpy as np
import pytest
from gymnasium import spaces

from envs.actions import DISCRETE_MOTIONS
from envs.agents import (
    AGENTS,
    INVERSE_ACTION,
    OracleAgent,
    RandomAgent,
    UncertaintySeekingAgent,
    make_agent,
    steps_off_map,
)
from envs.vector import CVAERelocVectorEnv

DISCRETE = spaces.Discrete(8)
BOX = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)


def _obs(u, k=None, rng=None):
    """An observation (batched when ``k``) with uncertainty ``u``; other entries are noise."""
    rng = rng or np.random.default_rng(0)
    if k is None:
        return {"uncertainty": np.array([u], np.float32), "pose_samples": rng.normal(size=(4, 7)).astype(np.float32)}
    return {
        "uncertainty": np.asarray(u, np.float32).reshape(k, 1),
        "pose_samples": rng.normal(size=(k, 4, 7)).astype(np.float32),
    }


def test_inverse_action_undoes_the_motion_and_is_an_involution():
    np.testing.assert_array_equal(DISCRETE_MOTIONS[INVERSE_ACTION], -DISCRETE_MOTIONS)
    np.testing.assert_array_equal(INVERSE_ACTION[INVERSE_ACTION], np.arange(8))


def test_random_agent_is_seeded_uniform_and_in_the_space():
    a, b = RandomAgent(DISCRETE, seed=3), RandomAgent(DISCRETE, seed=3)
    draws = np.concatenate([a.predict(_obs(np.zeros(16), 16))[0] for _ in range(500)])
    again = np.concatenate([b.predict(_obs(np.zeros(16), 16))[0] for _ in range(500)])
    np.testing.assert_array_equal(draws, again)
    counts = np.bincount(draws, minlength=8)
    assert counts.sum() == 8000 and abs(counts - 1000).max() < 120  # binomial sd ~ 30
    single, _ = RandomAgent(DISCRETE, seed=0).predict(_obs(0.0))
    assert isinstance(single, int) and DISCRETE.contains(single)
    boxed, _ = RandomAgent(BOX, seed=0).predict(_obs(np.zeros(5), 5))
    assert boxed.shape == (5, 4) and all(BOX.contains(x) for x in boxed)


def test_uncertainty_seeking_keeps_undoes_then_redirects():
    agent = UncertaintySeekingAgent(DISCRETE, seed=0)
    first, _ = agent.predict(_obs(5.0))
    assert agent.predict(_obs(4.0))[0] == first  # fell: keep it
    assert agent.predict(_obs(4.0))[0] == first  # did not rise: keep it
    assert agent.predict(_obs(6.0))[0] == INVERSE_ACTION[first]  # rose: undo
    redirected = [agent.predict(_obs(5.0))[0]]  # after an undo: a new random action, kept while not rising
    assert agent.predict(_obs(4.5))[0] == redirected[0]


def test_uncertainty_seeking_reads_only_the_uncertainty_and_resets_per_env():
    u = np.array([[5.0, 5.0, 5.0], [4.0, 6.0, 4.0], [3.0, 7.0, 3.0]])
    a, b = UncertaintySeekingAgent(DISCRETE, seed=1), UncertaintySeekingAgent(DISCRETE, seed=1)
    for t in range(3):  # different pose samples, the same uncertainty: the same actions
        acts_a, _ = a.predict(_obs(u[t], 3, np.random.default_rng(t)))
        acts_b, _ = b.predict(_obs(u[t], 3, np.random.default_rng(100 + t)))
        np.testing.assert_array_equal(acts_a, acts_b)
    kept = a.action.copy()  # env 1 was undone at t=1 and redirected at t=2
    acts, _ = a.predict(_obs([2.0, 8.0, 2.0], 3), episode_start=[False, False, True])
    assert acts[0] == kept[0]  # env 0 still falling: unchanged
    assert acts[1] == INVERSE_ACTION[kept[1]]  # env 1 rose again: undo its new action
    restarted = a.action[2]  # env 2's new episode: a fresh action, its first uncertainty is the reference
    assert acts[2] == restarted
    acts, _ = a.predict(_obs([1.0, 9.0, 3.0], 3))
    assert acts[2] == INVERSE_ACTION[restarted]  # rose from its new episode's first value: undo
    with pytest.raises(ValueError, match="episode_start must have 3 entries"):
        a.predict(_obs([1.0, 1.0, 1.0], 3), episode_start=[True])


def _landscape_final(agent_name: str, seed: int, steps: int = 40) -> float:
    """Uncertainty = distance in motion space to a hidden target; -> the final distance after ``steps``."""
    rng = np.random.default_rng(seed)
    target, pos = rng.integers(-4, 5, size=4).astype(float), np.zeros(4)
    agent = make_agent(agent_name, DISCRETE, seed=seed)
    for _ in range(steps):
        action, _ = agent.predict(_obs(np.linalg.norm(pos - target)))
        pos += DISCRETE_MOTIONS[action]
    return float(np.linalg.norm(pos - target))


def test_uncertainty_seeking_descends_an_uncertainty_landscape_better_than_random():
    seeking = np.mean([_landscape_final("uncertainty_seeking", s) for s in range(20)])
    random = np.mean([_landscape_final("random", s) for s in range(20)])
    assert seeking < 0.5 * random, (seeking, random)


def test_bad_agent_arguments():
    assert set(AGENTS) == {"random", "uncertainty_seeking"}
    with pytest.raises(ValueError, match=r"agent must be one of \['random', 'uncertainty_seeking'\], got 'ppo'"):
        make_agent("ppo", DISCRETE)
    with pytest.raises(ValueError, match="needs CVAEReloc-v0's Discrete"):
        UncertaintySeekingAgent(spaces.Discrete(3))
    with pytest.raises(ValueError, match="Discrete or a 1-d Box"):
        RandomAgent(spaces.MultiBinary(3))
    with pytest.raises(ValueError, match=r"shape \(1,\) or \(K, 1\)"):
        RandomAgent(DISCRETE).predict({"uncertainty": np.zeros((2, 2))})


def _steps_off_map(core, idx):
    """Distance to the map in steps (the oracle's cost) of cameras ``idx``."""
    return steps_off_map(core.world_from_cam(idx), core.mapped_reference, core.steps)


@pytest.mark.parametrize("family", ["lateral", "yaw", "pitch"])
def test_oracle_returns_every_default_start_to_the_map(tiny_checkpoint, family):
    """From 8 seeded OOD starts of each undoable family, the oracle ends within the actions' resolution of
    the map: at most half a move step off in translation and half a turn step off in yaw and in pitch
    (0.5 + 0.71 steps in all); a random agent ends far further off."""
    venv = CVAERelocVectorEnv(8, checkpoint=tiny_checkpoint, n_samples=4, m_samples=4, reward="uncertainty")
    end = {}
    try:
        for name in ("oracle", "random"):
            obs, _ = venv.reset(seed=list(range(100, 108)), options={"ood_family": family})
            agent = OracleAgent(venv) if name == "oracle" else RandomAgent(DISCRETE, seed=0)
            start = _steps_off_map(venv.core, np.arange(8))
            starts = np.ones(8, bool)
            for _ in range(12):
                actions, _ = agent.predict(obs, episode_start=starts)
                obs, *_ = venv.step(actions)
                starts[:] = False
            end[name] = _steps_off_map(venv.core, np.arange(8))
    finally:
        venv.close()
    assert start.min() > 1.25 and end["oracle"].max() < 0.5 + 0.5 * np.sqrt(2), (start, end)
    assert np.median(end["random"]) > np.median(end["oracle"]) + 0.5, end


def test_oracle_needs_a_discrete_reloc_env(tiny_checkpoint):
    with pytest.raises(ValueError, match="OracleAgent needs a CVAEReloc-v0 env"):
        OracleAgent(object())
    venv = CVAERelocVectorEnv(2, checkpoint=tiny_checkpoint, n_samples=4, m_samples=4, continuous=True)
    try:
        with pytest.raises(ValueError, match="OracleAgent needs the discrete env"):
            OracleAgent(venv)
    finally:
        venv.close()
