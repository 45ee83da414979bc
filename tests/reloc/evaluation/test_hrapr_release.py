"""End to end on the real HR-APR PoseNet release (reloc/evaluation/hrapr_release.py).

Skipped when the release is not next to the repository (``<repo>/../shared/data/hrapr_posenet``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import spearmanr

from reloc.evaluation.hrapr_release import evaluate_hrapr_release, release_scene_files
from reloc.evaluation.report import write_report

RELEASE = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "hrapr_posenet"
SCENES = [
    "chess",
    "fire",
    "heads",
    "office",
    "pumpkin",
    "redkitchen",
    "stairs",
    "KingsCollege",
    "OldHospital",
    "ShopFacade",
    "StMarysChurch",
]

pytestmark = pytest.mark.skipif(not RELEASE.is_dir(), reason=f"HR-APR release not found at {RELEASE}")


def read(path):
    rows = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        rows[parts[0]] = np.array(parts[1:], dtype=float)
    return rows


@pytest.fixture(scope="module")
def results():
    return evaluate_hrapr_release(RELEASE)


def test_all_scenes_in_paper_order(results):
    (per_scene,) = results.values()
    assert list(per_scene) == SCENES
    for files, fam in release_scene_files(RELEASE):
        n_lines = len(files.ground_truth.read_text().splitlines())
        assert per_scene[files.scene]["n"] == n_lines  # every test image matched by name
        assert per_scene[files.scene]["numbing_threshold_m"] == (0.5 if fam.kind == "7scenes" else 5.0)


@pytest.mark.parametrize("scene, family, radius", [("chess", "7Scenes", 20), ("ShopFacade", "Cambridge", 150)])
def test_matches_an_independent_computation(results, scene, family, radius):
    pred = read(RELEASE / family / f"{scene}_predict.txt")
    gt = read(RELEASE / family / f"{scene}_test_gt.txt")
    simi = read(RELEASE / "simi_ranking" / f"{scene}_simi_{radius}.txt")
    names = list(gt)
    t = np.array([np.linalg.norm(pred[k][:3] - gt[k][:3]) for k in names])
    q_pred = Rotation.from_quat([pred[k][[4, 5, 6, 3]] for k in names])
    q_gt = Rotation.from_quat([gt[k][[4, 5, 6, 3]] for k in names])
    r = np.degrees((q_pred.inv() * q_gt).magnitude())
    u = -np.array([simi[k][0] for k in names])
    m = next(iter(results.values()))[scene]
    assert m["median_translation_m"] == pytest.approx(np.median(t), rel=1e-6)
    assert m["median_rotation_deg"] == pytest.approx(np.median(r), rel=1e-5)
    assert m["spearman_translation"] == pytest.approx(spearmanr(u, t).statistic, abs=1e-9)
    assert m["spearman_rotation"] == pytest.approx(spearmanr(u, r).statistic, abs=1e-6)
    assert m["n_tied_uncertainty"] > 0  # similarity 0 saturates


def test_report(results, tmp_path):
    ((method, per_scene),) = results.items()
    out = write_report(results, tmp_path, figures=False)
    m = json.loads((out / "metrics.json").read_text())
    assert list(m["scenes"]) == SCENES and m["average"]["n_scenes"] == 11
    header = next(line for line in (out / "table.md").read_text().splitlines() if line.startswith("| Method"))
    assert header == "| Method | " + " | ".join(SCENES) + " | Average |"
    small = write_report({method: {"ShopFacade": per_scene["ShopFacade"]}}, tmp_path / "fig")
    assert (small / "figures" / "HR-APR_PoseNet" / "ShopFacade_trajectory.png").is_file()
