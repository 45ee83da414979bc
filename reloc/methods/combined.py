"""CVAE + HR-APR: combining uncertainty signals against numbing (beyond the paper).

The CVAE's likelihood stops growing far from the mapped trajectory (numbing); an HR-APR-like
similarity to the training images keeps growing in other places. Two registered combinations:

* ``"cvae+hrapr"`` (:class:`StandardizedSum`): each component's uncertainty robustly standardised on
  in-distribution calibration frames (median / IQR: the frames an evaluation marks in distribution, or
  held-out in-distribution frames given to ``calibrate``), summed with equal weights. No OOD labels.
* ``"cvae+hrapr-learned"`` (:class:`LearnedCombination`): a class-balanced L2 logistic regression on
  the standardised signals, trained to tell in-distribution frames from OOD frames, **leave one OOD
  axis out**: the frames of an OOD axis are scored by models that never saw that axis, and an
  in-distribution frame by models that did not train on it (``n_folds`` folds). Every score is out of
  sample, so the result measures whether a learned combination transfers to an unseen kind of OOD.
  It needs the evaluation's per-frame axis labels (an :class:`~reloc.methods.base.EvalContext`).

Poses (point, samples) are the CVAE's. The signal functions take per-frame arrays (n,) and return (n,)
arrays, higher = less certain.
"""

from __future__ import annotations

import numpy as np
import torch

from reloc.methods.base import CombinedMethod, EvalContext, Prediction
from reloc.registry import register_method

__all__ = [
    "StandardizedSum",
    "LearnedCombination",
    "robust_standardize",
    "standardized_sum",
    "fit_logistic",
    "cross_fitted_logistic",
]


def _signal(pred: Prediction) -> np.ndarray:
    u = pred.uncertainty.double().numpy()
    return np.nan_to_num(u, nan=1e9, posinf=1e9, neginf=-1e9)


@register_method
class StandardizedSum(CombinedMethod):
    """Equal-weight sum of the components' robustly standardised uncertainties (calibrated on training frames)."""

    name = "cvae+hrapr"
    components = ("cvae", "hrapr")

    def _calibration(self, preds: dict[str, Prediction], mask: np.ndarray | None = None) -> dict:
        stats = {}
        for name, pred in preds.items():
            u = _signal(pred) if mask is None else _signal(pred)[mask]
            if u.size < 2:
                raise ValueError(f"{self.name}: need at least 2 in-distribution calibration frames, got {u.size}")
            iqr = max(float(np.subtract(*np.percentile(u, [75, 25]))), 1e-6)
            stats[name] = {"median": float(np.median(u)), "iqr": iqr}
        return {"standardize": stats}

    def combine(self, predictions: dict[str, Prediction], context: EvalContext | None = None) -> Prediction:
        if context is not None:
            ind = np.asarray(context.in_distribution, dtype=bool)
            stats = self._calibration({c: predictions[c] for c in self.components}, ind)["standardize"]
        elif self.state:
            stats = self.state["standardize"]
        else:
            raise RuntimeError(f"{self.name}: calibrate(held-out in-distribution frames) first, or pass an EvalContext")
        total = sum((_signal(predictions[c]) - stats[c]["median"]) / stats[c]["iqr"] for c in self.components)
        return predictions[self.components[0]].with_uncertainty(torch.from_numpy(np.asarray(total)).float())


@register_method
class LearnedCombination(CombinedMethod):
    """Leave-one-OOD-axis-out, cross-fitted logistic combination (needs the frames' axis labels)."""

    name = "cvae+hrapr-learned"
    components = ("cvae", "hrapr")
    needs_ood_labels = True

    def __init__(self, *, n_folds: int = 2, l2: float = 1e-2, batch_size: int = 64) -> None:
        super().__init__(batch_size=batch_size)
        if n_folds < 2:
            raise ValueError(f"n_folds must be >= 2, got {n_folds}")
        if not l2 >= 0:
            raise ValueError(f"l2 must be >= 0, got {l2}")
        self.n_folds, self.l2 = n_folds, l2

    def combine(self, predictions: dict[str, Prediction], context: EvalContext | None = None) -> Prediction:
        if context is None:
            raise ValueError(f"{self.name} is fitted on the evaluation's OOD axes: pass an EvalContext")
        signals = [_signal(predictions[c]) for c in self.components]
        family = np.where(np.asarray(context.in_distribution, bool), "test", np.asarray(context.family).astype(str))
        u, w = cross_fitted_logistic(signals, family, n_folds=self.n_folds, seed=context.seed, l2=self.l2)
        weights = torch.from_numpy(np.broadcast_to(w, (len(u), len(w))).copy()).float()
        return predictions[self.components[0]].with_uncertainty(torch.from_numpy(u).float(), weights=weights)


def robust_standardize(u: np.ndarray, calibration: np.ndarray, squash: bool = False) -> np.ndarray:
    """(u - median) / IQR with statistics of ``u[calibration]`` (bool mask (n,)); ``squash`` applies
    arcsinh so that extreme values (e.g. decoder extrapolation, 1e3+) do not dominate a fit."""
    u = np.asarray(u, dtype=np.float64)
    cal = u[np.asarray(calibration, dtype=bool)]
    if cal.size < 2:
        raise ValueError(f"need at least 2 calibration frames, got {cal.size}")
    med = np.median(cal)
    iqr = max(float(np.subtract(*np.percentile(cal, [75, 25]))), 1e-6)
    z = (u - med) / iqr
    return np.arcsinh(z) if squash else z


def standardized_sum(signals: list[np.ndarray], calibration: np.ndarray) -> np.ndarray:
    """Equal-weight sum of the robustly standardised signals."""
    if not signals:
        raise ValueError("need at least one signal")
    return np.sum([robust_standardize(s, calibration) for s in signals], axis=0)


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2, iterations: int = 50) -> np.ndarray:
    """Class-balanced L2 logistic regression by Newton's method. X: (n, k), y: (n,) in {0, 1}.
    -> weights (k + 1,), the last one the bias (not penalised)."""
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise ValueError(f"need X (n, k) and y (n,), got {X.shape} and {y.shape}")
    if not np.isfinite(X).all():
        raise ValueError("X contains NaN or inf")
    n_pos, n_neg = y.sum(), (1 - y).sum()
    if n_pos == 0 or n_neg == 0:
        raise ValueError("need both classes to fit a logistic regression")
    sw = np.where(y > 0, 0.5 / n_pos, 0.5 / n_neg)  # each class weighs 1/2
    A = np.hstack([X, np.ones((X.shape[0], 1))])
    reg = np.full(A.shape[1], l2)
    reg[-1] = 0.0
    w = np.zeros(A.shape[1])
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-np.clip(A @ w, -30, 30)))
        grad = A.T @ (sw * (p - y)) + reg * w
        H = (A * (sw * p * (1 - p))[:, None]).T @ A + np.diag(reg) + 1e-9 * np.eye(A.shape[1])
        step = np.linalg.solve(H, grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def cross_fitted_logistic(
    signals: list[np.ndarray],
    family: np.ndarray,
    in_dist: str = "test",
    n_folds: int = 2,
    seed: int = 0,
    l2: float = 1e-2,
) -> tuple[np.ndarray, np.ndarray]:
    """Leave-one-OOD-axis-out, cross-fitted logistic combination of ``signals`` (each (n,)).

    family: (n,) labels; frames labelled ``in_dist`` are in-distribution (class 0), every other label
    is one OOD axis (class 1). Needs at least two OOD axes. -> (combined (n,) logit scores,
    mean weights (k + 1,) over the fitted models, on the standardised-and-arcsinh signals + bias).
    """
    family = np.asarray(family)
    n = family.shape[0]
    if any(np.shape(s) != (n,) for s in signals):
        raise ValueError(f"every signal must have shape ({n},)")
    ind = family == in_dist
    axes = [a for a in np.unique(family) if a != in_dist]
    if len(axes) < 2:
        raise ValueError(f"need at least two OOD axes besides {in_dist!r} for leave-one-axis-out, got {axes}")
    if ind.sum() < 2 * n_folds:
        raise ValueError(f"need at least {2 * n_folds} in-distribution frames, got {int(ind.sum())}")
    X = np.stack([robust_standardize(s, ind, squash=True) for s in signals], axis=1)
    fold = np.full(n, -1)
    idx = np.flatnonzero(ind)
    fold[idx[np.random.default_rng(seed).permutation(idx.size)]] = np.arange(idx.size) % n_folds
    A = np.hstack([X, np.ones((n, 1))])
    score_sum, score_cnt = np.zeros(n), np.zeros(n)
    weights = []
    for held in axes:
        for k in range(n_folds):
            train = (ind & (fold != k)) | (~ind & (family != held))
            w = fit_logistic(X[train], (~ind[train]).astype(float), l2=l2)
            weights.append(w)
            target = (ind & (fold == k)) | (family == held)
            score_sum[target] += A[target] @ w
            score_cnt[target] += 1
    return score_sum / score_cnt, np.mean(weights, axis=0)
