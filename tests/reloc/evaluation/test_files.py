"""File arguments -> per-scene evaluation (reloc/evaluation/files.py)."""

from __future__ import annotations

import numpy as np
import pytest

from reloc.datasets.pose_files import write_pose_file, write_uncertainty_file
from reloc.evaluation.files import evaluate_prediction_files, pair_scene_files, resolve_scene_files, scene_from_stem


def write_scene(folder, scene, n=12, seed=0, samples=1):
    rng = np.random.default_rng(seed)
    names = [f"seq-01/frame-{i:06d}.color.png" for i in range(n)]
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, 3] = rng.normal(size=(n, 3))
    offsets = rng.exponential(size=n)
    est = gt.copy()
    est[:, 0, 3] += offsets
    folder.mkdir(parents=True, exist_ok=True)
    write_pose_file(folder / f"{scene}_test_gt.txt", names, gt)
    order = rng.permutation(n)  # files list images in different orders
    pred = np.repeat(est[order], samples, axis=0)
    write_pose_file(folder / f"{scene}_predict.txt", [names[i] for i in order for _ in range(samples)], pred)
    write_uncertainty_file(folder / f"{scene}_simi_20.txt", [names[i] for i in order[::-1]], -offsets[order[::-1]])
    return names, offsets


def test_scene_from_stem():
    assert scene_from_stem("chess_predict") == "chess"
    assert scene_from_stem("KingsCollege_simi_150") == "KingsCollege"
    assert scene_from_stem("office_test_gt") == "office"


def test_resolve_pattern_dir_glob(tmp_path):
    write_scene(tmp_path / "r", "chess")
    write_scene(tmp_path / "r", "fire", seed=1)
    pat = resolve_scene_files(str(tmp_path / "r" / "{scene}_predict.txt"), "predictions")
    assert sorted(pat) == ["chess", "fire"]
    glob = resolve_scene_files(str(tmp_path / "r" / "*_simi_20.txt"), "uncertainty")
    assert sorted(glob) == ["chess", "fire"]
    single = resolve_scene_files(tmp_path / "r" / "chess_predict.txt")
    assert list(single) == [None]
    with pytest.raises(ValueError, match="both map to scene"):
        resolve_scene_files(tmp_path / "r", "files")  # chess_predict, chess_test_gt, ... -> same scene
    with pytest.raises(FileNotFoundError, match="nothing_here"):
        resolve_scene_files(tmp_path / "nothing_here.txt", "predictions")


def test_pair_and_evaluate_with_higher_is_certain(tmp_path):
    write_scene(tmp_path, "chess")
    write_scene(tmp_path, "fire", seed=1)
    (files,) = pair_scene_files(
        tmp_path / "{scene}_predict.txt",
        tmp_path / "{scene}_test_gt.txt",
        tmp_path / "{scene}_simi_20.txt",
        scene="fire",
    )
    m = evaluate_prediction_files(files, higher_is_certain=True)
    assert m["scene"] == "fire" and m["n"] == 12
    assert m["spearman_translation"] == pytest.approx(1.0)  # -similarity ranks exactly like the error
    (tmp_path / "fire_simi_20.txt").unlink()
    with pytest.raises(ValueError, match=r"uncertainty missing for scene\(s\) \['fire'\]"):
        pair_scene_files(
            tmp_path / "{scene}_predict.txt", tmp_path / "{scene}_test_gt.txt", tmp_path / "{scene}_simi_20.txt"
        )


def test_samples_file(tmp_path):
    write_scene(tmp_path, "chess", samples=3)
    (files,) = pair_scene_files(
        tmp_path / "chess_predict.txt", tmp_path / "chess_test_gt.txt", tmp_path / "chess_simi_20.txt"
    )
    m = evaluate_prediction_files(files, higher_is_certain=True)
    assert m["error_rule"] == "closest_10%_of_3_samples" and m["n"] == 12
