"""Combination of uncertainty signals: standardisation, the logistic fit, leave-one-axis-out scoring."""

import numpy as np
import pytest

from reloc.methods.combined import cross_fitted_logistic, fit_logistic, robust_standardize, standardized_sum
from reloc.metrics import auroc


def test_robust_standardize_uses_the_calibration_frames():
    u = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 100.0])
    cal = np.array([True, True, True, True, True, False])
    z = robust_standardize(u, cal)
    assert z[2] == pytest.approx(0.0) and z[3] - z[2] == pytest.approx(0.5)  # IQR of 1..5 is 2
    assert robust_standardize(u, cal, squash=True)[-1] == pytest.approx(np.arcsinh(z[-1]))
    with pytest.raises(ValueError, match="at least 2 calibration"):
        robust_standardize(u, np.eye(6, dtype=bool)[0])
    assert np.allclose(standardized_sum([u, 2 * u], cal), 2 * z)  # scale-free


def test_fit_logistic_recovers_a_separating_direction_and_checks_inputs():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 2))
    y = (X[:, 0] + 0.1 * rng.normal(size=400) > 0.5).astype(float)  # imbalanced, along axis 0
    w = fit_logistic(X, y, l2=1e-3)
    assert w[0] > 5 * abs(w[1]) and w[0] > 1
    with pytest.raises(ValueError, match="both classes"):
        fit_logistic(X, np.zeros(400))
    with pytest.raises(ValueError, match="NaN"):
        fit_logistic(np.full((4, 2), np.nan), np.array([0, 1, 0, 1.0]))


def test_cross_fitted_logistic_picks_the_signal_that_generalises():
    """Signal a detects every OOD axis, signal b only axis 'x' (and is noise elsewhere): the learned
    combination, scored on held-out axes, keeps a's detection on axis 'y' and beats b there."""
    rng = np.random.default_rng(1)
    fam = np.array(["test"] * 60 + ["x"] * 30 + ["y"] * 30 + ["z"] * 30)
    a = rng.normal(size=fam.size) + 2.0 * (fam != "test")
    b = rng.normal(size=fam.size) + 3.0 * (fam == "x")
    comb, w = cross_fitted_logistic([a, b], fam, seed=0)
    assert comb.shape == fam.shape and np.isfinite(comb).all()
    assert w[0] > w[1] > -0.5  # a weighs more; b's weight stays small
    sel = np.isin(fam, ["test", "y"])
    lab = (fam[sel] == "y").astype(float)
    assert auroc(comb[sel], lab) > 0.85 > auroc(b[sel], lab) + 0.2
    with pytest.raises(ValueError, match="two OOD axes"):
        cross_fitted_logistic([a[:90]], fam[:90])
    with pytest.raises(ValueError, match="every signal"):
        cross_fitted_logistic([a, b[:10]], fam)


def test_cross_fitting_never_scores_an_axis_with_a_model_trained_on_it():
    """Signal b detects only axis 'y', signal a only 'x' and 'z'. A fit that saw 'y' would separate
    it perfectly; scored leave-one-axis-out, 'y' frames get the weights learned on x and z, which
    ignore b, so 'y' stays near chance, while an in-sample fit on every axis would not."""
    rng = np.random.default_rng(2)
    fam = np.array(["test"] * 60 + ["x"] * 30 + ["y"] * 30 + ["z"] * 30)
    a = rng.normal(size=fam.size) + 3.0 * np.isin(fam, ["x", "z"])
    b = rng.normal(size=fam.size) + 3.0 * (fam == "y")
    comb, _ = cross_fitted_logistic([a, b], fam, seed=0)
    sel = np.isin(fam, ["test", "y"])
    lab = (fam[sel] == "y").astype(float)
    held_out = auroc(comb[sel], lab)
    assert held_out < 0.75
    X = np.stack([robust_standardize(s, fam == "test", squash=True) for s in (a, b)], 1)
    w = fit_logistic(X, (fam != "test").astype(float))
    assert auroc((X @ w[:2])[sel], lab) > held_out + 0.15  # what a leak would have shown
