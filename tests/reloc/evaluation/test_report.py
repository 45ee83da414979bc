"""Report folder and metrics.json shapes (reloc/evaluation/report.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reloc.evaluation.protocol import evaluate_predictions
from reloc.evaluation.report import write_report


def scene_metrics(seed, n=30, name="s"):
    rng = np.random.default_rng(seed)
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, 3] = rng.normal(size=(n, 3))
    est = gt.copy()
    est[:, :3, 3] += rng.normal(size=(n, 3)) * 0.2
    return evaluate_predictions(
        est, gt, rng.random(n), scene_name=name, names=[f"im{i}" for i in range(n)], numbing_threshold_m=0.3
    )


def test_single_scene_report(tmp_path):
    out = write_report({"CVAE": {"chess": scene_metrics(0)}}, tmp_path / "rep")
    m = json.loads((out / "metrics.json").read_text())
    for key in ("n", "median_translation_m", "median_rotation_deg", "spearman_translation", "spearman_rotation"):
        assert key in m
    assert m["method"] == "CVAE" and m["scene"] == "chess" and "per_image" not in m
    assert (out / "table.md").read_text().startswith("**Spearman")
    assert (out / "table.csv").exists()
    assert (out / "per_image" / "CVAE" / "chess.csv").read_text().splitlines()[1].startswith("im0,")
    figs = sorted(p.name for p in (out / "figures" / "CVAE").iterdir())
    assert "chess_trajectory.png" in figs and "chess_scatter_translation_below_threshold.png" in figs
    assert len(figs) == 7


def test_multi_scene_and_multi_method_shapes(tmp_path):
    per_scene = {"a": scene_metrics(1, name="a"), "b": scene_metrics(2, name="b")}
    m = json.loads((write_report({"X": per_scene}, tmp_path / "one", figures=False) / "metrics.json").read_text())
    assert set(m) == {"method", "scenes", "average"} and set(m["scenes"]) == {"a", "b"}
    assert m["average"]["n"] == 60
    const = dict(per_scene["a"], spearman_rotation=float("nan"))
    m = json.loads(
        (
            write_report({"X": per_scene, "Y": {"a": const}}, tmp_path / "two", figures=False) / "metrics.json"
        ).read_text()
    )
    assert set(m["methods"]) == {"X", "Y"}
    assert m["methods"]["Y"]["scenes"]["a"]["spearman_rotation"] is None  # NaN -> null
    assert not (tmp_path / "two" / "figures").exists()
    with pytest.raises(ValueError, match="no results"):
        write_report({}, tmp_path / "none")


def test_html_page_embeds_the_tables_and_figures(tmp_path):
    out = write_report({"CVAE": {"chess": scene_metrics(3)}}, tmp_path / "rep")
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<table>" in page
    assert page.count("data:image/png;base64,") == 7 and "CVAE – chess" in page


def test_a_failing_figure_leaves_no_partial_report(tmp_path, monkeypatch):
    from reloc.evaluation import plots

    def boom(*args, **kwargs):
        raise RuntimeError("cannot draw")

    monkeypatch.setattr(plots, "plot_trajectory", boom)
    with pytest.raises(RuntimeError, match="cannot draw"):
        write_report({"CVAE": {"chess": scene_metrics(4)}}, tmp_path / "rep")
    assert list((tmp_path / "rep").iterdir()) == []  # nothing written, the staging folder removed


def test_huge_uncertainties_are_plotted_by_rank(tmp_path):
    m = scene_metrics(5)
    u = np.where(np.arange(m["n"]) % 2, 1e308, -1e308)
    rng = np.random.default_rng(5)
    gt = np.repeat(np.eye(4)[None], m["n"], axis=0)
    gt[:, :3, 3] = rng.normal(size=(m["n"], 3))
    huge = evaluate_predictions(gt + 0.0, gt, u, scene_name="s")
    out = write_report({"X": {"s": huge}}, tmp_path / "rep")
    assert (out / "figures" / "X" / "s_trajectory.png").stat().st_size > 1000


def _ood_metrics(seed, n=40, separable=True):
    rng = np.random.default_rng(seed)
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, 3] = rng.normal(size=(n, 3))
    is_ood = np.arange(n) >= n // 2
    u = rng.random(n) + (2.0 * is_ood if separable else 0.0)
    return evaluate_predictions(gt.copy(), gt, u, scene_name="yaw", is_ood=is_ood)


def test_report_page_has_the_auroc_table_and_a_roc_figure_per_scene(tmp_path):
    """The page's structure: the AUROC of each method per scene with labels (a dash where undefined),
    and one ROC figure per such scene, comparing the methods."""
    results = {"cvae": {"yaw": _ood_metrics(0)}, "bpn": {"yaw": _ood_metrics(1, separable=False)}}
    results["cvae"]["chess"] = scene_metrics(2)  # no OOD labels: no AUROC column, no ROC figure
    out = write_report(results, tmp_path / "rep")
    page = (out / "report.html").read_text()
    assert "<h2>OOD detection: AUROC of the uncertainty" in page
    table = page.split("OOD detection: AUROC")[1].split("</table>")[0]
    assert "<th>yaw</th>" in table and "chess" not in table
    auroc_cvae = results["cvae"]["yaw"]["auroc_ood"]
    assert auroc_cvae == 1.0 and f"<td>cvae</td><td>{auroc_cvae:.3f}</td>" in table
    assert f"<td>bpn</td><td>{results['bpn']['yaw']['auroc_ood']:.3f}</td>" in table
    assert (out / "figures" / "roc" / "yaw.png").is_file() and not (out / "figures" / "roc" / "chess.png").exists()
    assert "<h2>OOD detection – yaw</h2>" in page and page.count("alt='yaw'") == 1


def _with_ood_levels(seed, n=36):
    """A pooled-like scene: test frames and two OOD axes, with the per-frame family and level."""
    rng = np.random.default_rng(seed)
    family = np.repeat(["test", "yaw", "light"], n // 3)
    level = np.r_[np.zeros(n // 3), np.repeat([0.0, 1.0], n // 6), np.repeat([1.0, 0.15], n // 6)]
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, 3] = rng.normal(size=(n, 3))
    est = gt.copy()
    est[:, :3, 3] += rng.normal(size=(n, 3)) * 0.1
    est[3, :3, 3] += 9e4  # one prediction 90 km away
    is_ood = (family == "yaw") & (level > 0) | (family == "light") & (level < 1)
    m = evaluate_predictions(est, gt, rng.random(n) + is_ood, scene_name="pooled", is_ood=is_ood)
    m["per_image"].update(ood_family=family, ood_level=level)
    return m


def test_page_structure_ood_levels_off_scene_count_and_labels(tmp_path):
    """Figures are written and embedded with their captions (the off-scene count, the OOD-level
    figure), the AUROC table is there, and labels replace the file-derived keys where a person reads."""
    results = {"method": {"ground_truth": _with_ood_levels(0)}}
    out = write_report(
        results, tmp_path / "rep", method_labels={"method": "CVAE"}, scene_labels={"ground_truth": "corridor"}
    )
    figs = out / "figures" / "method"  # files keep the keys
    assert (figs / "ground_truth_ood_levels.png").is_file() and (figs / "ground_truth_trajectory.png").is_file()
    assert (out / "figures" / "roc" / "ground_truth.png").is_file()
    page = (out / "report.html").read_text()
    n_png = len(list((out / "figures").rglob("*.png")))
    assert page.count("data:image/png;base64,") == n_png == 7  # 4 scatter/sparsification, trajectory, levels, ROC
    for stem in ("ground_truth_ood_levels", "ground_truth_trajectory", "ground_truth"):
        assert f"alt='{stem}'" in page
    assert "<figcaption>ground_truth_trajectory: 1 of 36 predictions off-scene</figcaption>" in page
    assert "ground_truth_ood_levels: uncertainty and error by OOD level" in page
    assert "<h2>CVAE – corridor</h2>" in page and "<h2>OOD detection – corridor</h2>" in page
    table = page.split("OOD detection: AUROC")[1].split("</table>")[0]
    assert (
        "<th>corridor</th>" in table
        and f"<td>CVAE</td><td>{results['method']['ground_truth']['auroc_ood']:.3f}" in table
    )
    for key_shown in ("method –", "<td>method</td>", "– ground_truth", "<th>ground_truth</th>"):
        assert key_shown not in page
    assert "| CVAE |" in (out / "table.md").read_text()
    assert json.loads((out / "metrics.json").read_text())["method"] == "method"  # machine outputs keep keys
    rows = (out / "per_image" / "method" / "ground_truth.csv").read_text().splitlines()
    assert rows[0] == "image,t_err_m,r_err_deg,uncertainty,is_ood,ood_level,ood_family" and rows[-1].endswith(",light")


def test_labels_are_checked(tmp_path):
    results = {"a": {"s": scene_metrics(6)}, "b": {"s": scene_metrics(7)}}
    with pytest.raises(ValueError, match="unknown methods"):
        write_report(results, tmp_path / "x", figures=False, method_labels={"c": "C"})
    with pytest.raises(ValueError, match="distinct"):
        write_report(results, tmp_path / "y", figures=False, method_labels={"a": "b"})
    assert not (tmp_path / "y").exists() or not any((tmp_path / "y").iterdir())
