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
