"""Cambridge Landmarks loader: world->camera quaternions become world_from_cam (reloc/datasets/cambridge.py),
VaPoR's camera-to-world exports with ``quaternion="world_from_cam"``, names kept inside the scene."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from reloc.datasets import UnsafePathError, load_pose_dataset
from reloc.datasets.cambridge import load_cambridge

HEADER = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n"
S = math.sqrt(0.5)


def test_world_to_camera_quaternion_gives_right_orientation(tmp_path):
    scene = tmp_path / "ShopFacade"
    (scene / "seq1").mkdir(parents=True)
    # Camera at (1, 2, 3) looking along world +x: R_world_from_cam = rotation of +90 deg about y,
    # so the world->camera rotation in the file is -90 deg about y: q = (cos 45, 0, -sin 45, 0).
    (scene / "dataset_test.txt").write_text(
        HEADER + f"seq1/frame00001.png 1 2 3 {S} 0 {-S} 0\nseq1/frame00002.png 0 0 0 1 0 0 0\n"
    )
    ds = load_cambridge(tmp_path, "ShopFacade", "test")
    assert ds.names == ("seq1/frame00001.png", "seq1/frame00002.png")
    T = ds.world_from_cam[0]
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])  # XYZ is the camera centre
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # optical axis (camera z) along world +x
    np.testing.assert_allclose(T[:3, 0], [0, 0, -1], atol=1e-12)
    # a point 5 m ahead of the camera has depth +5 in camera coordinates
    p_cam = np.linalg.inv(T) @ np.array([6.0, 2.0, 3.0, 1.0])
    np.testing.assert_allclose(p_cam[:3], [0, 0, 5], atol=1e-12)
    np.testing.assert_allclose(ds.world_from_cam[1], np.eye(4))
    assert ds.image_paths[0] == scene / "seq1" / "frame00001.png" and ds.camera_axes == "opencv"
    assert len(load_pose_dataset("cambridge", tmp_path, "ShopFacade", "test")) == 2


def test_vapor_export_with_camera_to_world_quaternions(tmp_path):
    """VaPoR's prepare_scene_for_caffe.py writes the ambiguous set's c2w quaternions in this format."""
    scene = tmp_path / "blue_chairs"
    scene.mkdir()
    line = f"train/seq00/rgb_matched/frame-color-0000.png 1 2 3 {S} 0 {S} 0\n"
    (scene / "dataset_train.txt").write_text("AmbiguousReloc dataset blue_chairs\n" + HEADER.split("\n", 1)[1] + line)
    c2w = load_cambridge(tmp_path, "blue_chairs", "train", quaternion="world_from_cam")
    np.testing.assert_allclose(c2w.world_from_cam[0, :3, 2], [1, 0, 0], atol=1e-12)  # R = R(q): +90 deg about y
    assert c2w.names == ("train/seq00/rgb_matched/frame-color-0000.png",)
    w2c = load_cambridge(tmp_path, "blue_chairs", "train")  # the default reads the same q as world->camera
    np.testing.assert_allclose(w2c.world_from_cam[0, :3, :3], c2w.world_from_cam[0, :3, :3].T, atol=1e-12)
    with pytest.raises(ValueError, match="quaternion must be one of"):
        load_cambridge(tmp_path, "blue_chairs", "train", quaternion="c2w")


@pytest.mark.parametrize("name", ["/etc/passwd", "../OldHospital/seq1/frame00001.png", "seq1/../../x.png", "C:\\x.png"])
def test_names_outside_the_scene_are_refused(tmp_path, name):
    scene = tmp_path / "KingsCollege"
    scene.mkdir()
    (scene / "dataset_test.txt").write_text(HEADER + "seq1/frame00001.png 0 0 0 1 0 0 0\n" + f"{name} 0 0 0 1 0 0 0\n")
    with pytest.raises(UnsafePathError, match=r"dataset_test.txt:5: refusing image name " + re.escape(repr(name))):
        load_cambridge(tmp_path, "KingsCollege", "test")


def test_errors_name_file_line_and_missing_paths(tmp_path):
    scene = tmp_path / "KingsCollege"
    scene.mkdir()
    (scene / "dataset_train.txt").write_text(HEADER + "seq1/frame00001.png 1 2 3 1 0 0\n")
    with pytest.raises(ValueError, match=r"dataset_train.txt:4: expected 8 fields"):
        load_cambridge(tmp_path, "KingsCollege", "train")
    with pytest.raises(FileNotFoundError, match=r"dataset_test.txt \(split files there: dataset_train.txt\)"):
        load_cambridge(tmp_path, "KingsCollege", "test")
    with pytest.raises(FileNotFoundError, match="GreatCourt"):
        load_cambridge(tmp_path, "GreatCourt", "test")
    (scene / "dataset_train.txt").write_text(HEADER)
    with pytest.raises(ValueError, match="no image lines"):
        load_cambridge(tmp_path, "KingsCollege", "train")
    (scene / "dataset_train.txt").write_bytes(b"\xef\xbb\xbf" + HEADER.encode())
    with pytest.raises(ValueError, match="dataset_train.txt:1: file starts with a UTF-8 byte-order mark"):
        load_cambridge(tmp_path, "KingsCollege", "train")
    (scene / "dataset_train.txt").write_bytes(HEADER.encode() + "seq1/främe.png 0 0 0 1 0 0 0\n".encode("latin-1"))
    with pytest.raises(ValueError, match="dataset_train.txt:4: not UTF-8"):
        load_cambridge(tmp_path, "KingsCollege", "train")
