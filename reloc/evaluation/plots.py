"""Figures of the evaluation protocol (docs/method.md §8), written as PNGs atomically.

* :func:`plot_uncertainty_vs_error`: scatter of error vs uncertainty, the uncertainty affinely
  rescaled onto the error (:func:`reloc.metrics.rescale_to_error`, 10th/90th percentiles), with the
  diagonal; pass ``keep`` (e.g. translation error < threshold) for the numbing view.
* :func:`plot_sparsification`: mean remaining error vs fraction removed, method and oracle.
* :func:`plot_trajectory`: top-down view of the scene box (:func:`trajectory_view`: the ground-truth
  centres' extent plus a margin); ground-truth camera centres as points, a segment from each prediction
  to its ground truth coloured cyan -> magenta by uncertainty, with a colour bar. A prediction outside
  the box is drawn as an arrowhead where its segment leaves the box, and the legend counts them.
* :func:`plot_uncertainty_by_level`: per OOD axis (family), the median and interquartile band of the
  uncertainty (top) and of the translation error (bottom, with the numbing threshold) against the
  nominal distance of each OOD level (:func:`level_quantiles`).
* :func:`plot_roc`: ROC curves of OOD detection by the uncertainty (:func:`roc_curve`), one per method,
  each labelled with its AUROC (:func:`reloc.metrics.auroc`, the area under that very curve).

Errors and uncertainties that span more than two decades are drawn on log axes (symlog where some are
<= 0), with at most about six labelled decades (:func:`scale_axis`). Figures are built with the
object-oriented API on an Agg canvas (no pyplot, no global backend).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm, Normalize, SymLogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import LogLocator, MaxNLocator, SymmetricalLogLocator
from scipy.stats import rankdata

from reloc.io import atomic_path
from reloc.metrics import as_numpy, auroc, rescale_to_error, sparsification_curve
from synth_scenes import OOD_FAMILIES

__all__ = [
    "save_figure",
    "plot_uncertainty_vs_error",
    "plot_sparsification",
    "plot_trajectory",
    "top_down_axes",
    "TrajectoryView",
    "trajectory_view",
    "scale_axis",
    "level_quantiles",
    "plot_uncertainty_by_level",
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


#: data whose nonzero magnitudes span more than this ratio (95th / 5th percentile; or the largest is
#: 10x this above the median) get a log axis
LOG_SPAN = 100.0
_MAX_DECADE_TICKS = 6


def _log_params(values: np.ndarray) -> tuple[str, float | None]:
    """("linear", None), ("log", None) or ("symlog", linthresh) for finite ``values``."""
    v = values[np.isfinite(values)]
    mag = np.abs(v[v != 0])
    if mag.size == 0:
        return "linear", None
    q5, q50, q95 = np.percentile(mag, [5, 50, 95])
    # decades: outliers far above the median, or (values > 0 only) a bulk spanning them (5th-95th
    # percentile); values spread linearly across 0, some of them near 0, are neither
    bulk = bool(np.all(v > 0)) and q95 / q5 > LOG_SPAN
    if not (bulk or mag.max() / q50 > 10 * LOG_SPAN):
        return "linear", None
    if np.all(v > 0):
        return "log", None
    # linear region: below the 5th percentile of the nonzero magnitudes, at most 6 decades under the top
    linthresh = max(float(np.percentile(mag, 5)), float(mag.max()) * 1e-6)
    return "symlog", 10.0 ** np.floor(np.log10(linthresh))


def scale_axis(axis: Axis, values: Any) -> str:
    """Scale one axis (``ax.xaxis`` / ``ax.yaxis``) for ``values``: linear unless their nonzero magnitudes
    span decades (:data:`LOG_SPAN`), else log (all > 0) or symlog (linear around 0 below the 5th
    percentile of the magnitudes). Log axes get major ticks at decades, at most about six labelled
    (every k-th decade where there are more), so the labels do not overlap. Returns the scale's name."""
    kind, linthresh = _log_params(np.asarray(values, dtype=np.float64).ravel())
    ax = axis.axes
    set_scale = ax.set_xscale if axis is ax.xaxis else ax.set_yscale
    if kind == "linear":
        set_scale("linear")
        axis.set_major_locator(MaxNLocator(nbins=6))
    elif kind == "log":
        set_scale("log")
        axis.set_major_locator(LogLocator(base=10, numticks=_MAX_DECADE_TICKS))
        axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10), numticks=12))
    else:
        set_scale("symlog", linthresh=linthresh, linscale=1.0)
        locator = SymmetricalLogLocator(linthresh=linthresh, base=10)
        locator.set_params(numticks=_MAX_DECADE_TICKS)
        axis.set_major_locator(locator)
    return kind


def _colour_norm(u: np.ndarray) -> Normalize:
    """Colour scale of uncertainties: their 2nd-98th percentile, logarithmic where it spans > LOG_SPAN."""
    lo, hi = (float(x) for x in np.percentile(u, [2, 98]))
    if not hi > lo:
        return Normalize(vmin=lo, vmax=lo + 1e-12, clip=True)
    kind, linthresh = _log_params(np.clip(u, lo, hi))
    if kind == "log":
        return LogNorm(vmin=lo, vmax=hi, clip=True)
    if kind == "symlog":
        return SymLogNorm(linthresh=linthresh, vmin=lo, vmax=hi, clip=True)
    return Normalize(vmin=lo, vmax=hi, clip=True)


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
    rescaling is fitted on the kept points. Errors spanning more than two decades are drawn on log axes,
    and the uncertainty is then rescaled onto log10 of the error (10th/90th percentiles, errors of 0 at
    the smallest positive one; outliers at most 3 decades beyond the errors), so that the diagonal still
    reads uncertainty = error; both axes share one scale (:func:`scale_axis`).
    """
    u, e = as_numpy(uncertainty, "uncertainty"), as_numpy(error, "error")
    if keep is not None:
        keep = np.asarray(keep, dtype=bool)
        u, e = u[keep], e[keep]
    u, ranked = plottable(u)
    fig = _figure()
    ax = fig.add_subplot()
    log = False
    if e.size:
        log = _log_params(e)[0] != "linear" and bool(np.all(e >= 0))
        if log:
            floor = float(e[e > 0].min())
            e_shown = np.maximum(e, floor)
            log_e = np.log10(e_shown)
            # outliers of the uncertainty: at most 3 decades beyond the errors (no overflow)
            u_rescaled = 10.0 ** np.clip(rescale_to_error(u, log_e), log_e.min() - 3, log_e.max() + 3)
        else:
            e_shown, u_rescaled = e, rescale_to_error(u, e)
        both = np.sort(np.r_[e_shown, u_rescaled])
        ax.scatter(e_shown, u_rescaled, s=6, alpha=0.5, color="tab:purple", edgecolors="none")
        ax.plot(both, both, ls="--", lw=1, color="0.4", label="uncertainty = error")
        ax.legend(loc="upper left", fontsize=8)
        scale_axis(ax.xaxis, both)
        scale_axis(ax.yaxis, both)
    ax.set_xlabel(error_label)
    what = "uncertainty rank" if ranked else "uncertainty"
    ax.set_ylabel(f"{what} (rescaled to {'log ' if log else ''}error)")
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
    """Sparsification curve of the method and of the oracle. (N,), (N,) -> PNG at ``path``; the error
    axis is logarithmic where the curves span decades (:func:`scale_axis`)."""
    fractions, curve, oracle = sparsification_curve(uncertainty, error, n_bins)
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(fractions, curve, marker="o", ms=3, label="by uncertainty")
    ax.plot(fractions, oracle, marker="o", ms=3, color="0.3", ls="--", label="oracle (by error)")
    ax.set_xlabel("fraction of most uncertain images removed")
    ax.set_ylabel(f"mean remaining {error_label}")
    ax.set_xlim(0, 1)
    if scale_axis(ax.yaxis, np.r_[curve, oracle]) == "linear":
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


@dataclass(frozen=True)
class TrajectoryView:
    """What a top-down trajectory plot shows: the world axes ``plane`` (a, b), the scene box
    ``lo``/``hi`` (2,) in those axes, per prediction the point ``end`` (N, 2) its segment from the
    ground truth is drawn to (the prediction, or where the segment leaves the box) and ``off`` (N,)
    bool, True for a prediction outside the box."""

    plane: tuple[int, int]
    lo: np.ndarray
    hi: np.ndarray
    end: np.ndarray
    off: np.ndarray

    @property
    def n_off(self) -> int:
        """How many predictions are off-scene."""
        return int(self.off.sum())


def trajectory_view(
    gt_centre_world: Any,
    est_centre_world: Any,
    *,
    plane: tuple[int, int] | None = None,
    margin: float = 0.15,
    min_aspect: float = 0.4,
) -> TrajectoryView:
    """The scene box of a trajectory plot and where each prediction is drawn. (N, 3), (N, 3) ->
    :class:`TrajectoryView`.

    The box is the ground-truth centres' extent in ``plane`` (default :func:`top_down_axes`, longer side
    first), padded on every side by ``margin`` times its larger side (1 m for a single point), its
    shorter side widened to at least ``min_aspect`` times the longer one (a corridor is not drawn as
    a line). A prediction outside it is
    moved to where the segment from its ground truth (inside the box) towards it crosses the box edge
    (Liang-Barsky clipping of the segment).
    """
    gt = as_numpy(gt_centre_world, "gt_centre_world")
    est = as_numpy(est_centre_world, "est_centre_world")
    if gt.ndim != 2 or gt.shape[1] != 3 or est.shape != gt.shape or gt.shape[0] == 0:
        raise ValueError(f"need gt and est centres of one shape (N >= 1, 3), got {gt.shape} and {est.shape}")
    if not margin >= 0 or not 0 <= min_aspect <= 1:
        raise ValueError(f"need margin >= 0 and min_aspect in [0, 1], got {margin} and {min_aspect}")
    if plane is None:
        a, b = top_down_axes(gt)
        if np.ptp(gt[:, b]) > np.ptp(gt[:, a]):  # the longer side horizontal
            a, b = b, a
    else:
        a, b = plane
    g, p = gt[:, [a, b]], est[:, [a, b]]
    lo, hi = g.min(axis=0), g.max(axis=0)
    side = float(np.max(hi - lo))
    pad = margin * side if side > 0 else 1.0
    lo, hi = lo - pad, hi + pad
    widen = np.maximum(min_aspect * float(np.max(hi - lo)) - (hi - lo), 0.0) / 2
    lo, hi = lo - widen, hi + widen
    p = np.where(np.isfinite(p), p, g)  # a non-finite prediction: drawn at its ground truth, counted off
    d = p - g  # (N, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        # parameter along g + t d where each coordinate reaches the side it heads for
        t_side = np.where(d > 0, (hi - g) / d, np.where(d < 0, (lo - g) / d, np.inf))
    t_exit = np.minimum(1.0, t_side.min(axis=1))
    end = np.clip(g + t_exit[:, None] * d, lo, hi)  # clip: rounding only
    off = np.any((p < lo) | (p > hi), axis=1) | ~np.all(np.isfinite(est[:, [a, b]]), axis=1)
    return TrajectoryView((a, b), lo, hi, end, off)


def plot_trajectory(
    gt_centre_world: Any,
    est_centre_world: Any,
    uncertainty: Any,
    path: str | os.PathLike,
    *,
    plane: tuple[int, int] | None = None,
    title: str = "",
) -> Path:
    """Top-down trajectory plot of the scene box. gt_centre_world, est_centre_world: (N, 3); uncertainty: (N,).

    The view is the scene box of :func:`trajectory_view` (the ground truth's extent plus a margin), so a
    prediction kilometres away does not shrink the scene to a dot. Ground-truth centres are grey points;
    each prediction is joined to its ground truth by a segment coloured cyan -> magenta with the
    uncertainty (colour range: 2nd-98th percentile, logarithmic where it spans decades); a prediction
    outside the box ends in an arrowhead on the box edge, and the legend counts them. ``plane``: the two
    world axes to show (default :func:`top_down_axes`).
    """
    gt = as_numpy(gt_centre_world, "gt_centre_world")
    est = as_numpy(est_centre_world, "est_centre_world")
    u = as_numpy(uncertainty, "uncertainty")
    if gt.ndim != 2 or gt.shape[1] != 3 or est.shape != gt.shape or u.shape != (gt.shape[0],):
        raise ValueError(f"need gt (N, 3), est (N, 3), uncertainty (N,); got {gt.shape}, {est.shape}, {u.shape}")
    u, ranked = plottable(u)
    view = trajectory_view(gt, est, plane=plane) if u.size else None
    aspect = float(np.divide(*(view.hi - view.lo)[::-1])) if view is not None else 1.0  # height / width
    fig = _figure((6.4, float(np.clip(1.9 + 4.2 * aspect, 3.4, 7.0))))
    ax = fig.add_subplot()
    a, b = plane if plane is not None else top_down_axes(gt) if len(gt) else (0, 1)
    if view is not None:
        a, b = view.plane
        norm = _colour_norm(u)
        g = gt[:, [a, b]]
        segments = np.stack([view.end, g], axis=1)  # (N, 2 ends, 2 coords)
        order = np.argsort(u, kind="stable")  # draw the most uncertain on top
        lines = LineCollection(segments[order], cmap=UNCERTAINTY_CMAP, norm=norm, linewidths=0.8, alpha=0.8)
        lines.set_array(u[order])
        ax.add_collection(lines)
        ax.scatter(g[:, 0], g[:, 1], s=2, color="0.25", label="ground truth", zorder=3)
        handles, _ = ax.get_legend_handles_labels()
        if view.n_off:
            off = np.flatnonzero(view.off)
            d = view.end[off] - g[off]
            length = np.linalg.norm(d, axis=1, keepdims=True)
            unit = np.divide(d, length, out=np.zeros_like(d), where=length > 0)
            head = 0.04 * float(np.max(view.hi - view.lo))  # an arrow of 4 % of the box, tip on the edge
            tail = view.end[off] - head * unit
            arrows = ax.quiver(
                tail[:, 0],
                tail[:, 1],
                head * unit[:, 0],
                head * unit[:, 1],
                u[off],
                cmap=UNCERTAINTY_CMAP,
                norm=norm,
                angles="xy",
                scale_units="xy",
                scale=1.0,
                width=0.006,
                headwidth=3.5,
                headlength=4.0,
                headaxislength=3.5,
                zorder=4,
                clip_on=False,
            )
            arrows.set_in_layout(False)  # drawn inside the box; its extent is not known before drawing
            handles.append(
                Line2D(
                    [],
                    [],
                    ls="none",
                    marker=">",
                    color="tab:purple",
                    label=f"{view.n_off} of {len(g)} predictions off-scene (arrows at the edge)",
                )
            )
        fig.colorbar(lines, ax=ax, label=f"uncertainty{' rank' if ranked else ''} (higher = less certain)")
        ax.set_xlim(view.lo[0], view.hi[0])
        ax.set_ylim(view.lo[1], view.hi[1])
        fig.legend(handles=handles, loc="outside lower center", fontsize=7, markerscale=2, frameon=False)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"world {_AXIS[a]} [m]")
    ax.set_ylabel(f"world {_AXIS[b]} [m]")
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def _nominal_distance(family: str, level: np.ndarray) -> np.ndarray:
    """Distance of OOD levels from the training distribution, in the family's distance unit (0 for the
    in-distribution test frames; the level itself for a family not registered in synth_scenes)."""
    fam = OOD_FAMILIES.get(family)
    return np.zeros_like(level) if fam is None else np.asarray(fam.level_distance(level), dtype=np.float64)


def level_quantiles(
    values: Any, family: Any, level: Any, *, test_family: str = "test"
) -> dict[str, dict[str, np.ndarray]]:
    """Per OOD axis, the quartiles of ``values`` at each level. values, level: (N,) float; family: (N,) str.

    -> ``{axis: {"distance", "q25", "median", "q75", "n"}}``, each (K,), one entry per distinct nominal
    distance of the axis's levels (:meth:`synth_scenes.OODFamily.level_distance`, 0 = in distribution),
    nearest first. The in-distribution test frames (``family == test_family``) join every axis at
    distance 0. Axes in the order of ``synth_scenes.OOD_FAMILIES``, then unregistered ones by name.
    """
    v = as_numpy(values, "values")
    fam = np.asarray(family).astype(str)
    lv = as_numpy(level, "level")
    if fam.shape != v.shape or lv.shape != v.shape or v.ndim != 1:
        raise ValueError(f"need values, family, level of one shape (N,), got {v.shape}, {fam.shape}, {lv.shape}")
    test = fam == test_family
    present = set(fam[~test])
    axes = [a for a in OOD_FAMILIES if a in present] + sorted(present - set(OOD_FAMILIES))
    out: dict[str, dict[str, np.ndarray]] = {}
    for axis in axes:
        on = fam == axis
        dist = np.r_[np.zeros(int(test.sum())), _nominal_distance(axis, lv[on])]
        vals = np.r_[v[test], v[on]]
        keys = np.round(dist, 9)
        xs = np.unique(keys)
        q = np.array([np.percentile(vals[keys == x], [25, 50, 75]) for x in xs])
        out[axis] = {
            "distance": xs,
            "q25": q[:, 0],
            "median": q[:, 1],
            "q75": q[:, 2],
            "n": np.array([int((keys == x).sum()) for x in xs]),
        }
    return out


def plot_uncertainty_by_level(
    uncertainty: Any,
    t_err_m: Any,
    family: Any,
    level: Any,
    path: str | os.PathLike,
    *,
    title: str = "",
    numbing_threshold_m: float | None = None,
) -> Path:
    """Uncertainty and translation error against the OOD level, one column per axis (family).

    uncertainty, t_err_m, level: (N,); family: (N,) str ("test" = in-distribution test frame, drawn at
    distance 0 of every axis). Top row: median uncertainty with its interquartile band; bottom row: the
    same of the translation error, with the numbing threshold dashed. Where the error keeps growing
    while the uncertainty levels off, the uncertainty is numb. -> PNG at ``path``.
    """
    u, _ = plottable(as_numpy(uncertainty, "uncertainty"))
    u_by = level_quantiles(u, family, level)
    t_by = level_quantiles(t_err_m, family, level)
    if not u_by:
        raise ValueError("plot_uncertainty_by_level needs frames of at least one OOD family")
    k = len(u_by)
    fig = _figure((max(3.2 * k, 4.5), 5.2))
    grid = fig.subplots(2, k, squeeze=False, sharex="col")
    all_u = np.concatenate([np.r_[q["q25"], q["q75"]] for q in u_by.values()])
    all_t = np.concatenate([np.r_[q["q25"], q["q75"]] for q in t_by.values()])
    for j, axis in enumerate(u_by):
        fam = OOD_FAMILIES.get(axis)
        unit = fam.distance_unit if fam is not None else "level"
        for row, (q, colour) in enumerate(((u_by[axis], "tab:purple"), (t_by[axis], "tab:red"))):
            ax = grid[row, j]
            ax.fill_between(q["distance"], q["q25"], q["q75"], color=colour, alpha=0.2, lw=0, label="IQR")
            ax.plot(q["distance"], q["median"], marker="o", ms=3, color=colour, label="median")
            scale_axis(ax.yaxis, all_u if row == 0 else all_t)
            ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        grid[0, j].set_title(
            f"{axis} (n per level {int(u_by[axis]['n'].min())}-{int(u_by[axis]['n'].max())})", fontsize=9
        )
        grid[1, j].set_xlabel(f"distance from training data [{unit}]")
        if numbing_threshold_m is not None:
            grid[1, j].axhline(numbing_threshold_m, ls="--", lw=1, color="0.4", label="numbing threshold")
    grid[0, 0].set_ylabel("uncertainty")
    grid[1, 0].set_ylabel("translation error [m]")
    grid[1, 0].legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=9)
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
