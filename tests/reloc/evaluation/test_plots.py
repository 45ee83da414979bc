"""Figures are written as valid PNGs, atomically (reloc/evaluation/plots.py)."""

from __future__ import annotations

import numpy as np
import pytest

from reloc.evaluation import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_all_plots_write_png(tmp_path):
    rng = np.random.default_rng(0)
    gt = np.c_[rng.normal(size=(50, 2)) * 3, rng.normal(size=50) * 0.1]  # flat in z: z is "up"
    est = gt + rng.normal(size=(50, 3)) * 0.3
    e = np.linalg.norm(est - gt, axis=1)
    u = e + rng.normal(size=50) * 0.1
    u[:10] = 0.0  # ties
    paths = [
        plots.plot_uncertainty_vs_error(u, e, tmp_path / "scatter.png", title="t"),
        plots.plot_uncertainty_vs_error(u, e, tmp_path / "scatter_below.png", keep=e < 0.4),
        plots.plot_uncertainty_vs_error(u, e, tmp_path / "scatter_empty.png", keep=np.zeros(50, bool)),
        plots.plot_sparsification(u, e, tmp_path / "sparsification.png"),
        plots.plot_trajectory(gt, est, u, tmp_path / "trajectory.png"),
    ]
    for p in paths:
        assert p.read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)  # no temp files left
    assert plots.top_down_axes(gt) == (0, 1)


def test_roc_curve_area_is_the_auroc_ties_included():
    from reloc.metrics import auroc

    rng = np.random.default_rng(0)
    is_ood = rng.random(200) < 0.3
    for scores in (rng.normal(size=200) + is_ood, np.round(rng.normal(size=200) + is_ood, 1)):  # ties in the 2nd
        fpr, tpr = plots.roc_curve(scores, is_ood)
        assert (fpr[0], tpr[0], fpr[-1], tpr[-1]) == (0.0, 0.0, 1.0, 1.0)
        assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
        area = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2))
        assert abs(area - auroc(scores, is_ood)) < 1e-12
    fpr, tpr = plots.roc_curve([3.0, 2.0, 1.0], [True, True, False])  # perfect ranking: through (0, 1)
    assert list(zip(fpr, tpr)) == [(0.0, 0.0), (0.0, 0.5), (0.0, 1.0), (1.0, 1.0)]
    with pytest.raises(ValueError, match="both classes"):
        plots.roc_curve([1.0, 2.0], [True, True])


def test_plot_roc_writes_one_png_for_several_methods(tmp_path):
    rng = np.random.default_rng(1)
    is_ood = rng.random(50) < 0.5
    path = plots.plot_roc(
        {"cvae": (rng.random(50) + is_ood, is_ood), "bpn": (rng.random(50), is_ood)}, tmp_path / "r.png"
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _capture(monkeypatch):
    """Keep the figures instead of saving them (to read what was drawn)."""
    figs = []

    def keep(fig, path):
        figs.append(fig)
        return path

    monkeypatch.setattr(plots, "save_figure", keep)
    return figs


def _labels_overlap(fig, axis):
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
    return boxes, any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])


def test_an_off_scene_prediction_is_counted_and_drawn_at_the_box_edge(monkeypatch):
    rng = np.random.default_rng(2)
    gt = np.c_[rng.uniform(0, 4, 30), rng.uniform(0, 2, 30), np.zeros(30)]  # 4 m x 2 m, z up
    est = gt + rng.normal(size=(30, 3)) * 0.05
    est[7] = [90_000.0, gt[7, 1] + 1e3, 0.0]  # 90 km away, heading +x (and a little +y)
    view = plots.trajectory_view(gt, est)
    pad = 0.15 * np.ptp(gt[:, 0])  # the margin: 15 % of the ground truth's larger side (x, about 4 m)
    assert view.plane == (0, 1) and view.n_off == 1 and view.off[7]
    np.testing.assert_allclose(view.lo, gt[:, :2].min(0) - pad)
    np.testing.assert_allclose(view.hi, gt[:, :2].max(0) + pad)
    inside = ~view.off
    np.testing.assert_array_equal(view.end[inside], est[inside, :2])  # in the box: drawn where predicted
    tip = view.end[7]
    assert tip[0] == pytest.approx(view.hi[0], abs=1e-12) and view.lo[1] < tip[1] < view.hi[1]  # right edge ...
    (dx, dy), (px, py) = est[7, :2] - gt[7, :2], tip - gt[7, :2]
    assert abs(dx * py - dy * px) < 1e-6 * np.hypot(dx, dy) and px > 0  # ... on its segment, towards it

    figs = _capture(monkeypatch)
    plots.plot_trajectory(gt, est, rng.random(30), "unused.png")
    ax = figs[0].axes[0]
    np.testing.assert_allclose([*ax.get_xlim(), *ax.get_ylim()], [view.lo[0], view.hi[0], view.lo[1], view.hi[1]])
    (arrows,) = [c for c in ax.collections if c.__class__.__name__ == "Quiver"]
    np.testing.assert_allclose(np.c_[arrows.X + arrows.U, arrows.Y + arrows.V], [tip])  # its tip on the edge
    assert "1 of 30 predictions off-scene" in [t.get_text() for t in figs[0].legends[0].get_texts()][-1]
    plots.plot_trajectory(gt, gt + 0.01, rng.random(30), "unused.png")  # none off-scene: no arrows, no entry
    assert not [c for c in figs[1].axes[0].collections if c.__class__.__name__ == "Quiver"]
    assert "off-scene" not in " ".join(t.get_text() for t in figs[1].legends[0].get_texts())


def test_errors_over_decades_get_log_axes_with_readable_ticks(monkeypatch):
    rng = np.random.default_rng(3)
    e = 10.0 ** rng.uniform(-2, 5, 300)  # 1 cm to 100 km
    u = np.log(e) + rng.normal(size=300)
    figs = _capture(monkeypatch)
    plots.plot_uncertainty_vs_error(u, e, "unused.png")
    plots.plot_sparsification(u, e, "unused.png")
    scatter, spars = (f.axes[0] for f in figs)
    assert scatter.get_xscale() in ("log", "symlog") and scatter.get_yscale() == scatter.get_xscale()
    assert spars.get_yscale() == "log"
    for fig, axis in ((figs[0], scatter.xaxis), (figs[0], scatter.yaxis), (figs[1], spars.yaxis)):
        boxes, overlap = _labels_overlap(fig, axis)
        assert 2 <= len(boxes) <= 8 and not overlap
    # a narrow range stays linear; zeros and negatives over decades get symlog
    fig = plots._figure()
    ax = fig.add_subplot()
    assert plots.scale_axis(ax.xaxis, [0.2, 0.3, 0.5]) == "linear"
    assert plots.scale_axis(ax.yaxis, [0.0, 1e-2, 3e4, -5.0]) == "symlog"
    ax.set_ylim(-5, 3e4)
    boxes, overlap = _labels_overlap(fig, ax.yaxis)
    assert len(boxes) >= 3 and not overlap


def test_level_quantiles_per_axis_with_the_test_frames_at_distance_zero():
    family = np.array(["test"] * 4 + ["yaw"] * 4 + ["light"] * 4)
    level = np.array([0, 0, 0, 0, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0, 0.25, 0.25])
    values = np.arange(12, dtype=float)
    q = plots.level_quantiles(values, family, level)
    assert list(q) == ["yaw", "light"]  # synth_scenes' order
    np.testing.assert_allclose(q["yaw"]["distance"], [0.0, np.rad2deg(0.5), np.rad2deg(1.0)])
    np.testing.assert_allclose(q["yaw"]["median"], [1.5, 4.5, 6.5])
    np.testing.assert_array_equal(q["yaw"]["n"], [4, 2, 2])
    # light at scale 1 is in distribution: distance 0 with the test frames; 0.25 -> |ln 0.25|
    np.testing.assert_allclose(q["light"]["distance"], [0.0, np.log(4)])
    np.testing.assert_allclose(q["light"]["median"], [np.median([0, 1, 2, 3, 8, 9]), 10.5])
    np.testing.assert_allclose(q["light"]["q25"][1], 10.25)


def test_uncertainty_by_level_writes_a_png(tmp_path):
    rng = np.random.default_rng(4)
    family = np.repeat(["test", "yaw", "lateral"], 20)
    level = np.r_[np.zeros(20), np.repeat([0.5, 1.5], 10), np.repeat([0.2, 0.6], 10)]
    t = 10.0 ** rng.uniform(-2, 5, 60)
    path = plots.plot_uncertainty_by_level(
        rng.random(60), t, family, level, tmp_path / "l.png", numbing_threshold_m=0.5
    )
    assert path.read_bytes()[:8] == PNG_MAGIC
    with pytest.raises(ValueError, match="OOD family"):
        plots.plot_uncertainty_by_level(np.ones(3), np.ones(3), ["test"] * 3, np.zeros(3), tmp_path / "x.png")
