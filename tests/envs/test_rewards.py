"""The reward registry: named functions, their formulas, registration rules."""

import numpy as np
import pytest

from envs.rewards import REWARDS, RewardParams, StepOutcome, get_reward, register_reward


def outcome(u_prev, u, success, t_err):
    return StepOutcome(
        np.asarray(u, float),
        np.asarray(u_prev, float),
        np.asarray(success, bool),
        {"t_err_m": np.asarray(t_err, float)},
    )


P = RewardParams(uncertainty_gain=0.5, step_cost=0.1, success_bonus=2.0)


def test_builtin_rewards_are_registered_by_name():
    assert {"confident_correct", "uncertainty", "confident", "error"} <= set(REWARDS)
    with pytest.raises(ValueError, match=r"reward must be one of \[.*'confident_correct'.*\], got 'nope'"):
        get_reward("nope")


def test_confident_correct_rewards_certainty_gain_and_success():
    s = outcome([5.0, 5.0, 30.0], [3.0, 7.0, 5.0], [False, True, False], [1.0, 0.1, 1.0])
    r, term = get_reward("confident_correct")(s, P)
    np.testing.assert_allclose(r, [0.5 * 2 - 0.1, 0.5 * -2 - 0.1 + 2.0, 0.5 * 10 - 0.1])  # clipped at 10
    np.testing.assert_array_equal(term, [False, True, False])


def test_uncertainty_reward_never_terminates_and_ignores_ground_truth():
    s = outcome([5.0, 5.0], [3.0, 3.0], [False, True], [1.0, 0.0])
    r, term = get_reward("uncertainty")(s, P)
    np.testing.assert_allclose(r, [0.9, 0.9])
    assert not term.any()


def test_confident_reward_ends_when_confident_and_ignores_ground_truth():
    """confident: the uncertainty term, plus the bonus and the end where info["confident"]; success and the
    error play no part."""
    s = StepOutcome(
        np.array([3.0, 3.0, 3.0]),
        np.array([5.0, 5.0, 5.0]),
        np.array([True, False, False]),  # success is ignored
        {"confident": np.array([False, True, False]), "t_err_m": np.array([0.0, 99.0, 0.0])},
    )
    r, term = get_reward("confident")(s, P)
    np.testing.assert_allclose(r, [0.9, 0.9 + 2.0, 0.9])
    np.testing.assert_array_equal(term, [False, True, False])


def test_error_reward_is_minus_the_translation_error():
    s = outcome([0.0, 0.0], [0.0, 0.0], [False, True], [0.7, 0.2])
    r, term = get_reward("error")(s, P)
    np.testing.assert_allclose(r, [-0.8, -0.3 + 2.0])
    np.testing.assert_array_equal(term, [False, True])


def test_register_reward_rules():
    name = "test_constant"
    try:
        register_reward(name)(lambda step, p: (np.ones(step.size), np.zeros(step.size, bool)))
        assert get_reward(name)(outcome([0], [0], [False], [0]), P)[0][0] == 1.0
        with pytest.raises(ValueError, match="already registered"):
            register_reward(name, lambda step, p: None)
        register_reward(name, lambda step, p: (np.zeros(step.size), np.zeros(step.size, bool)), replace=True)
        with pytest.raises(ValueError, match="identifier"):
            register_reward("not a name", lambda step, p: None)
    finally:
        REWARDS.pop(name, None)


def test_a_registered_reward_drives_the_env(make_env):
    name = "test_minus_distance"
    register_reward(name, lambda step, p: (-step.info["distance_to_map_m"], np.zeros(step.size, bool)), replace=True)
    try:
        env = make_env(reward=name)
        env.reset(seed=0)
        _, r, term, _, info = env.step(0)
        assert r == pytest.approx(-info["distance_to_map_m"]) and term is False
    finally:
        REWARDS.pop(name, None)
