"""envs/observation.py: the observed uncertainty is a monotone transform of the raw one, inside its space."""

import numpy as np
import pytest

from envs.observation import NON_FINITE_UNCERTAINTY, UNCERTAINTY_BOUNDS, observed_uncertainty, symlog


def test_symlog_is_monotone_and_stays_inside_the_bounds():
    raw = np.concatenate([-np.logspace(308, -3, 400), [0.0], np.logspace(-3, 308, 400)])
    u = observed_uncertainty(raw)
    assert np.all(np.diff(u) > 0)  # strictly monotone: ranks (and Spearman) are the raw score's
    assert UNCERTAINTY_BOUNDS[0] < u.min() and u.max() < UNCERTAINTY_BOUNDS[1]  # no finite value at a bound
    np.testing.assert_allclose(symlog(np.array([-(np.e - 1), 0.0, 1e10])), [-1.0, 0.0, np.log1p(1e10)])
    odd = observed_uncertainty(np.array([np.nan, np.inf, -np.inf, np.finfo(np.float64).max]))
    assert odd[:3].tolist() == [NON_FINITE_UNCERTAINTY] * 3 and not np.isnan(odd).any()
    assert odd[3] < UNCERTAINTY_BOUNDS[1]


@pytest.mark.parametrize("source", ["score", "cycle", "gap", "exact"])
def test_every_source_observes_inside_the_space_and_reports_its_raw_value(make_env, source):
    env = make_env(uncertainty=source)
    for seed, options in enumerate([{"start": "mapped"}, {"ood_family": "yaw", "level": 0.8}, {}]):
        obs, info = env.reset(seed=seed, options=options)
        assert env.observation_space.contains(obs)
        assert obs["uncertainty"][0] == pytest.approx(symlog(info["uncertainty_raw"]), rel=1e-6)
        obs, *_, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(info["uncertainty_raw"])
    if source == "cycle":
        assert np.isnan(info["epistemic_score"]) and info["uncertainty_raw"] >= 0
    else:
        assert np.isfinite(info["epistemic_score"])
    if source == "score":
        assert info["uncertainty_raw"] == pytest.approx(-info["epistemic_score"], rel=1e-6)


def test_observe_change_is_the_step_difference_of_the_observed_uncertainty(make_env):
    """observe_change=True: uncertainty_change = U_t - U_(t-1), 0 at an episode's first view; inside its
    space; the other entries unchanged (the same seed gives the same U with and without it)."""
    env, plain = make_env(observe_change=True), make_env()
    assert (
        "uncertainty_change" in env.observation_space.spaces
        and "uncertainty_change" not in plain.observation_space.spaces
    )
    for seed in range(2):
        obs, _ = env.reset(seed=seed, options={"ood_family": "yaw", "level": 0.4})
        ref, _ = plain.reset(seed=seed, options={"ood_family": "yaw", "level": 0.4})
        assert obs["uncertainty_change"][0] == 0.0 and obs["uncertainty"] == ref["uncertainty"]
        previous = obs["uncertainty"][0]
        for action in (4, 4, 0, 5):
            obs, *_ = env.step(action)
            ref, *_ = plain.step(action)
            assert env.observation_space.contains(obs) and obs["uncertainty"] == ref["uncertainty"]
            assert obs["uncertainty_change"][0] == pytest.approx(obs["uncertainty"][0] - previous, abs=1e-5)
            previous = obs["uncertainty"][0]
