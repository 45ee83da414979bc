"""Figures of the evaluation protocol (docs/method.md §8), written as PNGs atomically.

* :func:`plot_uncertainty_vs_error`: scatter of error vs uncertainty, the uncertainty affinely
  rescaled onto the error (:func:`reloc.metrics.rescale_to_error`, 10th/90th percentiles), with the
  diagonal; pass ``keep`` (e.g. translation error < threshold) for the numbing view.
* :func:`plot_sparsification`: mean remaining error vs fraction removed, method and oracle.
* :func:`plot_trajectory`: top-down view; ground-truth camera centres as points, a segment from each
  prediction to its ground truth coloured cyan -> magenta by uncertainty, with a colour bar.
* :func:`plot_roc`: ROC curves of OOD detection by the uncertainty (:func:`roc_curve`), one per method,
  each labelled with its AUROC (:func:`reloc.metrics.auroc`, the area under that very curve).

Figures are built with the object-oriented API on an Agg canvas (no pyplot, no global backend).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from scipy.stats import rankdata

from reloc.io import atomic_path
from reloc.metrics import as_numpy, auroc, rescale_to_error, sparsification_curve

__all__ = [
    "save_figure",
    "plot_uncertainty_vs_error",
    "plot_sparsification",
    "plot_trajectory",
    "top_down_axes",
    "roc_curve",
    "plot_roc",
]

#: colour map of the trajectory plot: cyan (certain) -> magenta (uncertain)
UNCERTAINTY_CMAP = "cool"
_AXIS = "xyz"


def _figure(size: tuple[float, float] = (5.0, 4.0)) -> Figure:
    fig = Figure(figsize=size, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Save a figure as PNG via a temporary file and ``os.replace``. Returns ``path``."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return Path(path)


def plottable(uncertainty: np.ndarray) -> tuple[np.ndarray, bool]:
    """Uncertainties that matplotlib can scale: unchanged, or their ranks (and True) when their range
    overflows float64 arithmetic (e.g. +-1e308). Ranks keep the order, so every rank-based reading holds."""
    u = np.asarray(uncertainty, dtype=np.float64)
    if u.size == 0:
        return u, False
    with np.errstate(over="ignore", invalid="ignore"):
        spread = float(np.max(u) - np.min(u))
    if np.isfinite(spread) and np.all(np.abs(u) < 1e150):
        return u, False
    return rankdata(u), True


def plot_uncertainty_vs_error(
    uncertainty: Any,
    error: Any,
    path: str | os.PathLike,
    *,
    error_label: str = "translation error [m]",
    title: str = "",
    keep: Any | None = None,
) -> Path:
    """Scatter: error (x) vs uncertainty rescaled onto the error (y). (N,), (N,) -> PNG at ``path``.

    ``keep``: optional (N,) bool mask (the numbing view keeps translation error < threshold); the
    rescaling is fitted on the kept points.
    """
    u, e = as_numpy(uncertainty, "uncertainty"), as_numpy(error, "error")
    if keep is not None:
        keep = np.asarray(keep, dtype=bool)
        u, e = u[keep], e[keep]
    u, ranked = plottable(u)
    fig = _figure()
    ax = fig.add_subplot()
    if e.size:
        u_rescaled = rescale_to_error(u, e)
        ax.scatter(e, u_rescaled, s=6, alpha=0.5, color="tab:purple", edgecolors="none")
        lo = float(min(e.min(), u_rescaled.min()))
        hi = float(max(e.max(), u_rescaled.max()))
        ax.plot([lo, hi], [lo, hi], ls="--", lw=1, color="0.4", label="uncertainty = error")
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel(error_label)
    ax.set_ylabel("uncertainty rank (rescaled to error)" if ranked else "uncertainty (rescaled to error)")
    ax.set_title(f"{title} (n={e.size})" if title else f"n={e.size}", fontsize=9)
    return save_figure(fig, path)


def plot_sparsification(
    uncertainty: Any,
    error: Any,
    path: str | os.PathLike,
    *,
    error_label: str = "translation error [m]",
    title: str = "",
    n_bins: int = 20,
) -> Path:
    """Sparsification curve of the method and of the oracle. (N,), (N,) -> PNG at ``path``."""
    fractions, curve, oracle = sparsification_curve(uncertainty, error, n_bins)
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(fractions, curve, marker="o", ms=3, label="by uncertainty")
    ax.plot(fractions, oracle, marker="o", ms=3, color="0.3", ls="--", label="oracle (by error)")
    ax.set_xlabel("fraction of most uncertain images removed")
    ax.set_ylabel(f"mean remaining {error_label}")
    ax.set_xlim(0, 1)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def top_down_axes(gt_centre_world: np.ndarray) -> tuple[int, int]:
    """The two world axes of a top-down view: all but the one along which the ground-truth camera
    centres vary least (taken as vertical; datasets differ in which world axis is up)."""
    spread = np.ptp(np.asarray(gt_centre_world), axis=0) if len(gt_centre_world) else np.ones(3)
    up = int(np.argmin(spread))
    a, b = (i for i in range(3) if i != up)
    return a, b


def plot_trajectory(
    gt_centre_world: Any,
    est_centre_world: Any,
    uncertainty: Any,
    path: str | os.PathLike,
    *,
    plane: tuple[int, int] | None = None,
    title: str = "",
) -> Path:
    """Top-down trajectory plot. gt_centre_world, est_centre_world: (N, 3); uncertainty: (N,).

    Ground-truth centres are grey points; each prediction is joined to its ground truth by a
    segment coloured cyan -> magenta with the uncertainty (colour range: 2nd-98th percentile).
    ``plane``: the two world axes to show (default :func:`top_down_axes`).
    """
    gt = as_numpy(gt_centre_world, "gt_centre_world")
    est = as_numpy(est_centre_world, "est_centre_world")
    u = as_numpy(uncertainty, "uncertainty")
    if gt.ndim != 2 or gt.shape[1] != 3 or est.shape != gt.shape or u.shape != (gt.shape[0],):
        raise ValueError(f"need gt (N, 3), est (N, 3), uncertainty (N,); got {gt.shape}, {est.shape}, {u.shape}")
    u, ranked = plottable(u)
    a, b = plane if plane is not None else top_down_axes(gt)
    fig = _figure((6.0, 5.0))
    ax = fig.add_subplot()
    if u.size:
        lo, hi = np.percentile(u, [2, 98])
        norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1e-12, clip=True)
        segments = np.stack([est[:, [a, b]], gt[:, [a, b]]], axis=1)  # (N, 2 ends, 2 coords)
        order = np.argsort(u, kind="stable")  # draw the most uncertain on top
        lines = LineCollection(segments[order], cmap=UNCERTAINTY_CMAP, norm=norm, linewidths=0.8, alpha=0.8)
        lines.set_array(u[order])
        ax.add_collection(lines)
        ax.scatter(gt[:, a], gt[:, b], s=2, color="0.25", label="ground truth", zorder=3)
        fig.colorbar(lines, ax=ax, label=f"uncertainty{' rank' if ranked else ''} (higher = less certain)")
        ax.autoscale_view()
        ax.legend(loc="best", fontsize=8, markerscale=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"world {_AXIS[a]} [m]")
    ax.set_ylabel(f"world {_AXIS[b]} [m]")
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def roc_curve(scores: Any, is_positive: Any) -> tuple[np.ndarray, np.ndarray]:
    """ROC curve of flagging as positive (OOD) every image whose score (uncertainty) reaches a threshold.

    scores: (N,), higher = more likely positive; is_positive: (N,) bool, both classes present.
    -> (fpr, tpr), each (K + 1,) from (0, 0) to (1, 1), one point per distinct score (tied scores are one
    step, a diagonal segment), so its trapezoidal area is :func:`reloc.metrics.auroc`.
    """
    s = as_numpy(scores, "scores")
    pos = np.asarray(is_positive, dtype=bool)
    if pos.shape != s.shape:
        raise ValueError(f"is_positive must have shape {s.shape}, got {pos.shape}")
    n_pos = int(pos.sum())
    n_neg = pos.size - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError(f"roc_curve needs both classes, got {n_pos} positives and {n_neg} negatives")
    s, _ = plottable(s)
    order = np.argsort(-s, kind="stable")
    s, pos = s[order], pos[order]
    last = np.r_[np.flatnonzero(np.diff(s) != 0), s.size - 1]  # the last index of each distinct score
    tp = np.cumsum(pos)[last]
    fp = (last + 1) - tp
    return np.r_[0.0, fp / n_neg], np.r_[0.0, tp / n_pos]


def plot_roc(curves: Mapping[str, tuple[Any, Any]], path: str | os.PathLike, *, title: str = "") -> Path:
    """ROC curves of OOD detection, ``{label: (uncertainty (N,), is_ood (N,))}`` -> PNG at ``path``;
    each legend entry gives the AUROC, and the diagonal is chance."""
    if not curves:
        raise ValueError("plot_roc needs at least one curve")
    fig = _figure()
    ax = fig.add_subplot()
    for label, (uncertainty, is_ood) in curves.items():
        fpr, tpr = roc_curve(uncertainty, is_ood)
        ax.plot(fpr, tpr, lw=1.2, label=f"{label} (AUROC {auroc(uncertainty, np.asarray(is_ood, bool)):.3f})")
    ax.plot([0, 1], [0, 1], ls="--", lw=1, color="0.5", label="chance (0.5)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("false positive rate (in-distribution flagged)")
    ax.set_ylabel("true positive rate (OOD flagged)")
    ax.legend(loc="lower right", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)
