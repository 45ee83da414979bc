"""``reloc evaluate-predictions`` (reloc/commands/evaluate_predictions.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reloc.cli import main as cli_main
from reloc.datasets.pose_files import write_pose_file, write_uncertainty_file
from reloc.stages import evaluate_predictions as cmd

REQUIRED = ("n", "median_translation_m", "median_rotation_deg", "spearman_translation", "spearman_rotation")
RELEASE = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "hrapr_posenet"


def write_scene(folder: Path, scene: str, n: int = 15, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    names = [f"seq{i % 2}/frame{i:05d}.png" for i in range(n)]
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, 3] = rng.normal(size=(n, 3)) * 5
    est = gt.copy()
    err = rng.exponential(size=n)
    est[:, 1, 3] += err
    folder.mkdir(parents=True, exist_ok=True)
    write_pose_file(folder / f"{scene}_gt.txt", names, gt)
    write_pose_file(folder / f"{scene}_predict.txt", names[::-1], est[::-1])
    write_uncertainty_file(folder / f"{scene}_uncertainty.txt", names, err + rng.normal(size=n) * 0.1)


def test_single_scene_via_cli(tmp_path, capsys):
    write_scene(tmp_path, "shop")
    out = tmp_path / "out"
    rc = cli_main(
        [
            "evaluate-predictions",
            "--predictions",
            str(tmp_path / "shop_predict.txt"),
            "--ground-truth",
            str(tmp_path / "shop_gt.txt"),
            "--uncertainty",
            str(tmp_path / "shop_uncertainty.txt"),
            "--method",
            "CVAE",
            "--scene",
            "ShopFacade",
            "--numbing-threshold",
            "1.0",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert all(k in m for k in REQUIRED) and m["n"] == 15 and m["scene"] == "ShopFacade"
    assert m["spearman_translation"] > 0.8 and m["numbing_threshold_m"] == 1.0
    printed = capsys.readouterr().out
    assert "| Method | ShopFacade | Average |" in printed and "| CVAE |" in printed
    assert (out / "figures" / "CVAE" / "ShopFacade_trajectory.png").is_file()


def test_folder_of_scenes_gives_per_scene_and_average(tmp_path):
    for i, scene in enumerate(("a", "b")):
        write_scene(tmp_path / "rel", scene, seed=i)
    out = cmd.main(
        cmd.EvaluatePredictionsConfig(
            out=tmp_path / "out",
            predictions=str(tmp_path / "rel" / "*_predict.txt"),
            ground_truth=str(tmp_path / "rel" / "{scene}_gt.txt"),
            uncertainty=str(tmp_path / "rel" / "*_uncertainty.txt"),
            figures=False,
        )
    )
    m = json.loads((out / "metrics.json").read_text())
    assert list(m["scenes"]) == ["a", "b"] and m["average"]["n"] == 30
    assert all(k in m["scenes"]["a"] for k in REQUIRED)


def test_mismatched_image_names_fail_with_named_images(tmp_path, capsys):
    write_scene(tmp_path, "shop")
    u = tmp_path / "shop_uncertainty.txt"
    u.write_text(u.read_text().replace("seq0/frame00000.png", "seq0/frame99999.png"))
    args = [
        "evaluate-predictions",
        "-p",
        str(tmp_path / "shop_predict.txt"),
        "-g",
        str(tmp_path / "shop_gt.txt"),
        "-u",
        str(u),
        "--out",
        str(tmp_path / "out"),
        "--no-figures",
    ]
    assert cli_main(args) == 2
    err = capsys.readouterr().err
    assert "seq0/frame00000.png" in err and "seq0/frame99999.png" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_config_validation(tmp_path):
    with pytest.raises(ValueError, match="need --predictions"):
        cmd.EvaluatePredictionsConfig(out=tmp_path, predictions="p.txt")
    with pytest.raises(ValueError, match="cannot be combined"):
        cmd.EvaluatePredictionsConfig(out=tmp_path, hrapr_release=tmp_path, predictions="p.txt")
    with pytest.raises(ValueError, match="numbing"):
        cmd.EvaluatePredictionsConfig(out=tmp_path, hrapr_release=tmp_path, numbing_threshold_m=-1.0)


@pytest.mark.skipif(not RELEASE.is_dir(), reason=f"HR-APR release not found at {RELEASE}")
def test_hrapr_release_mode(tmp_path, capsys):
    assert (
        cli_main(["evaluate-predictions", "--hrapr-release", str(RELEASE), "--out", str(tmp_path), "--no-figures"]) == 0
    )
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert len(m["scenes"]) == 11 and m["method"] == "HR-APR (PoseNet)"
    assert "| HR-APR (PoseNet) |" in capsys.readouterr().out
