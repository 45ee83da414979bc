"""reloc/evaluation/axes.py: per-axis metrics from per-frame labels whose semantics live in synth_scenes."""

import numpy as np
import pytest
import torch

from reloc.evaluation.axes import FrameLabels, evaluate_axes, finite_uncertainty, frame_errors
from reloc.geometry import make_pose, so3_exp


def _labels():
    fam = ["test"] * 6 + ["yaw"] * 6 + ["light"] * 6
    lvl = [0.0] * 6 + [0.1, 0.1, 0.4, 0.4, 0.8, 0.8] + [1.0, 1.0, 0.5, 0.5, 0.15, 0.15]
    dist = [0.0] * 6 + [5.0, 6, 20, 22, 45, 46] + [0.0, 0.0, 0.69, 0.69, 1.9, 1.9]
    return FrameLabels.build(fam, lvl, dist)


def _poses(n, g):
    return make_pose(
        so3_exp(0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64)),
        torch.randn(n, 3, generator=g, dtype=torch.float64),
    ).numpy()


def test_in_distribution_levels_and_far_halves_follow_the_families():
    lab = _labels()
    assert lab.in_distribution.tolist() == [True] * 6 + [False] * 6 + [True, True] + [False] * 4
    assert lab.axes() == ["yaw", "light"]
    assert np.flatnonzero(lab.far("yaw")).tolist() == [8, 9, 10, 11]  # 0.4, 0.8 rad: the farther ceil(3/2) levels
    assert np.flatnonzero(lab.far("light")).tolist() == [16, 17]  # scale 0.15: darkest is farthest
    with pytest.raises(ValueError, match="unknown OOD famil"):
        FrameLabels.build(["roll"], [1.0], [1.0])
    with pytest.raises(ValueError, match=r"level must have shape \(2,\)"):
        FrameLabels(np.array(["test", "yaw"]), np.zeros(3), np.zeros(2), np.ones(2, bool))


def test_an_uncertainty_equal_to_the_distance_is_perfect_on_every_axis():
    lab = _labels()
    g = torch.Generator().manual_seed(0)
    gt = _poses(18, g)
    u = lab.distance + 0.001 * np.arange(18)  # ties broken, order kept
    m = evaluate_axes(gt, gt, u, lab)
    assert m["overall"]["auroc_ood"] == pytest.approx(1.0)
    for axis in ("yaw", "light"):
        assert m["axes"][axis]["auroc_ood_far"] == pytest.approx(1.0)
        assert m["axes"][axis]["spearman_distance"] > 0.8  # < 1 only through ties in the distance
    assert m["axes"]["light"]["distance_unit"] == "|ln s|" and m["axes"]["yaw"]["distance_unit"] == "deg"
    m_rev = evaluate_axes(gt, gt, -u, lab)
    assert m_rev["overall"]["auroc_ood"] == pytest.approx(0.0)


def test_non_finite_uncertainties_are_counted_and_ranked_as_uncertain():
    u, bad = finite_uncertainty(np.array([1.0, np.nan, np.inf, -np.inf]))
    assert bad == 3 and u.tolist() == [1.0, 1e9, 1e9, -1e9]
    g = torch.Generator().manual_seed(1)
    gt = _poses(4, g)
    samples = np.repeat(gt[:, None], 5, 1)
    t, r, rule = frame_errors(samples, gt)
    assert rule == "closest_10%_of_5_samples" and np.allclose(t, 0) and np.allclose(r, 0, atol=1e-5)
    with pytest.raises(ValueError, match="no in-distribution test frames"):
        evaluate_axes(gt[:2], gt[:2], [0.0, 1.0], FrameLabels.build(["yaw", "yaw"], [0.4, 0.8], [1.0, 2.0]))
