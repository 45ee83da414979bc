"""Your own data: a folder of images plus a pose file (reloc/datasets/posefile.py), and the HR-APR
release's pose files read as such (skipped when the release is not next to the repository,
``<repo>/../shared/data/hrapr_posenet``)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from reloc.datasets import UnsafePathError, load_pose_dataset, read_pose_file, write_pose_file

S = math.sqrt(0.5)
RELEASE = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "hrapr_posenet"
HRAPR = RELEASE if (RELEASE / "7Scenes").is_dir() else None


def test_split_folder_and_split_file_layouts(tmp_path):
    (tmp_path / "lab" / "train").mkdir(parents=True)
    (tmp_path / "lab" / "train" / "poses.txt").write_text(
        f"# mine\nimg/a.png 1 2 3 {S} 0 0 {S}\nimg/b.png 0 0 0 1 0 0 0\n"
    )
    ds = load_pose_dataset("posefile", tmp_path, "lab", "train")
    assert ds.names == ("img/a.png", "img/b.png") and ds.kind == "posefile" and ds.camera_axes == "unknown"
    assert ds.image_paths[0] == tmp_path / "lab" / "train" / "img" / "a.png"
    np.testing.assert_allclose(ds.world_from_cam[0, :3, 3], [1, 2, 3])
    np.testing.assert_allclose(ds.world_from_cam[0, :3, 0], [0, 1, 0], atol=1e-12)  # camera-to-world q
    (tmp_path / "lab" / "poses_test.txt").write_text("train/img/a.png 0 0 0 1 0 0 0\n")
    test = load_pose_dataset("posefile", tmp_path, "lab", "test", camera_axes="opengl")
    assert test.image_paths[0] == tmp_path / "lab" / "train" / "img" / "a.png" and test.camera_axes == "opengl"
    assert len(load_pose_dataset("posefile", tmp_path / "lab", None, "train")) == 2  # root is the scene
    with pytest.raises(FileNotFoundError, match=r"no pose file for split 'val'.*lab/val/poses.txt.*poses_val.txt"):
        load_pose_dataset("posefile", tmp_path, "lab", "val")
    with pytest.raises(ValueError, match="camera_axes must be one of"):
        load_pose_dataset("posefile", tmp_path, "lab", "train", camera_axes="y-up")


def test_intrinsics_file(tmp_path):
    (tmp_path / "s").mkdir()
    write_pose_file(tmp_path / "s" / "poses_train.txt", ["a.png"], np.eye(4)[None])
    (tmp_path / "s" / "intrinsics.txt").write_text("500 0 320\n0 500 240\n0 0 1\n")
    ds = load_pose_dataset("posefile", tmp_path, "s", "train")
    np.testing.assert_allclose(ds.intrinsics, [[500, 0, 320], [0, 500, 240], [0, 0, 1]])
    (tmp_path / "s" / "intrinsics.txt").write_text("500 0 320\n0 500 240\n")
    with pytest.raises(ValueError, match=r"intrinsics.txt: expected a 3x3 camera matrix \(9 numbers\), got 6"):
        load_pose_dataset("posefile", tmp_path, "s", "train")


@pytest.mark.parametrize(
    "line, error, message",
    [
        ("/tmp/x.png 0 0 0 1 0 0 0", UnsafePathError, "poses_train.txt:2: refusing image name '/tmp/x.png'"),
        ("../x.png 0 0 0 1 0 0 0", UnsafePathError, "poses_train.txt:2: refusing image name '../x.png'.*'..'"),
        ("a.png 0 0 0 1 0 0 0", ValueError, "poses_train.txt:2: image 'a.png' already listed on line 1"),
        ("b.png 0 0 0 1 0 0", ValueError, "poses_train.txt:2: expected 8 fields 'image x y z qw qx qy qz', got 7"),
        ("b.png 0 0 0 1 0 0 0 7", ValueError, "poses_train.txt:2: expected 8 fields"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path, line, error, message):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "poses_train.txt").write_text("a.png 0 0 0 1 0 0 0\n" + line + "\n")
    with pytest.raises(error, match=message):
        load_pose_dataset("posefile", tmp_path, "s", "train")


@pytest.mark.skipif(HRAPR is None, reason="HR-APR release not found next to the repository")
@pytest.mark.parametrize("scene", ["chess", "heads"])
def test_hrapr_release_files_load_as_posefile(tmp_path, scene):
    """The release's ground-truth files are posefile pose files; names are 7-Scenes names."""
    for split in ("train", "test"):
        shutil.copy(HRAPR / "7Scenes" / f"{scene}_{split}_gt.txt", tmp_path / f"poses_{split}.txt")
        ds = load_pose_dataset("posefile", tmp_path, None, split)
        names, poses = read_pose_file(HRAPR / "7Scenes" / f"{scene}_{split}_gt.txt")
        assert ds.names == tuple(names) and all(n.startswith("seq-") and n.endswith(".color.png") for n in names)
        np.testing.assert_allclose(ds.world_from_cam, poses)
    assert len(load_pose_dataset("posefile", tmp_path, None, "test")) == len(names)


def convergence_depths(world_from_cam: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Depth, along each camera's ``forward`` axis, of the point closest to all optical axes (least squares)."""
    d = world_from_cam[:, :3, :3] @ forward  # (N, 3) viewing directions in the world
    c = world_from_cam[:, :3, 3]
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    p = np.linalg.solve(P.sum(0), np.einsum("nij,nj->i", P, c))
    return np.einsum("ni,ni->n", p - c, d)


@pytest.mark.skipif(HRAPR is None, reason="HR-APR release not found next to the repository")
@pytest.mark.parametrize(
    "scene",
    ["7Scenes/chess", "7Scenes/fire", "7Scenes/pumpkin", "7Scenes/redkitchen"]
    + ["Cambridge/KingsCollege", "Cambridge/OldHospital", "Cambridge/ShopFacade", "Cambridge/StMarysChurch"],
)
def test_hrapr_release_cameras_look_along_minus_z(scene):
    """Measured property of the release (docs/datasets.md): with its quaternions read as camera-to-world,
    the point the optical axes meet lies in front of nearly every camera when the camera looks along -z
    (OpenGL axes) and behind it when it looks along +z (OpenCV axes). (heads, office and stairs are left
    out: their optical axes do not meet in one region, the test says nothing there.)"""
    _, world_from_cam = read_pose_file(HRAPR / f"{scene}_train_gt.txt")
    # the same lines either way, so looking along +z puts the point behind the other fraction of cameras
    assert np.mean(convergence_depths(world_from_cam, np.array([0.0, 0.0, -1.0])) > 0) >= 0.85
