"""7-Scenes loader on tiny trees in the download's layout and in VaPoR's rearrangement (seven_scenes.py)."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from reloc.datasets import UnsafePathError, load_pose_dataset
from reloc.datasets.seven_scenes import load_seven_scenes


def rot_z(i):
    T = np.eye(4)
    c, s = np.cos(0.3 * i), np.sin(0.3 * i)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    return T


def write_frame(seq_dir, i, world_from_cam, bgr=(0, 0, 255)):
    seq_dir.mkdir(parents=True, exist_ok=True)
    np.savetxt(seq_dir / f"frame-{i:06d}.pose.txt", world_from_cam, fmt="%.8e", delimiter="\t")
    img = np.zeros((4, 6, 3), np.uint8)
    img[:] = bgr
    cv2.imwrite(str(seq_dir / f"frame-{i:06d}.color.png"), img)


@pytest.fixture
def tree(tmp_path):
    scene = tmp_path / "chess"
    scene.mkdir()
    (scene / "TrainSplit.txt").write_text("sequence1\n")
    (scene / "TestSplit.txt").write_text("sequence2\nsequence3\n\n")
    poses = {}
    for seq, n in (("seq-01", 2), ("seq-02", 2), ("seq-03", 1)):
        for i in range(n):
            T = rot_z(i)
            T[:3, 3] = [i, 10 * int(seq[-1]), 0.5]
            write_frame(scene / seq, i, T)
            poses[f"{seq}/frame-{i:06d}.color.png"] = T
    return tmp_path, poses


def test_loads_split_with_camera_to_world_poses(tree):
    root, poses = tree
    ds = load_seven_scenes(root, "chess", "test")
    assert ds.names == (
        "seq-02/frame-000000.color.png",
        "seq-02/frame-000001.color.png",
        "seq-03/frame-000000.color.png",
    )
    for name, T in zip(ds.names, ds.world_from_cam):
        np.testing.assert_allclose(T, poses[name], atol=1e-7)  # stored camera-to-world, unchanged
    assert ds.world_from_cam.dtype == np.float64 and ds.scene == "chess" and ds.split == "test"
    assert ds.camera_axes == "opencv" and ds.intrinsics is None
    assert len(load_pose_dataset("7scenes", root, "chess", "train")) == 2


def test_vapor_layout_has_no_split_files(tmp_path):
    for split, seqs in (("train", ("seq-01", "seq-02")), ("test", ("seq-04",))):
        for seq in seqs:
            write_frame(tmp_path / "heads" / split / seq, 0, rot_z(1))
    (tmp_path / "heads" / "train" / "notes").mkdir()  # no pose files: not a sequence
    ds = load_seven_scenes(tmp_path, "heads", "train")
    assert ds.names == ("seq-01/frame-000000.color.png", "seq-02/frame-000000.color.png")
    assert ds.image_paths[0] == tmp_path / "heads" / "train" / "seq-01" / "frame-000000.color.png"
    np.testing.assert_allclose(ds.world_from_cam[1], rot_z(1), atol=1e-7)
    assert load_seven_scenes(tmp_path, "heads", "test", layout="vapor").names == ("seq-04/frame-000000.color.png",)
    with pytest.raises(FileNotFoundError, match="TestSplit.txt"):
        load_seven_scenes(tmp_path, "heads", "test", layout="original")
    with pytest.raises(ValueError, match="layout must be one of"):
        load_seven_scenes(tmp_path, "heads", "test", layout="hloc")


def test_nested_zips_are_reported(tmp_path):
    scene = tmp_path / "fire"
    scene.mkdir()
    (scene / "TestSplit.txt").write_text("sequence3\n")
    (scene / "seq-03.zip").write_bytes(b"PK")
    with pytest.raises(FileNotFoundError, match=r"seq-03 \(listed in TestSplit.txt\) is still zipped.*nested zip"):
        load_seven_scenes(tmp_path, "fire", "test")
    (tmp_path / "office.zip").write_bytes(b"PK")
    with pytest.raises(FileNotFoundError, match="office.zip is there: unzip it first"):
        load_seven_scenes(tmp_path, "office", "test")
    with pytest.raises(FileNotFoundError, match="neither the split file TrainSplit.txt"):
        load_seven_scenes(tmp_path, "fire", "train")


def test_images_load_lazily_as_rgb(tree):
    root, _ = tree
    ds = load_seven_scenes(root, "chess", "train")
    img = ds.load_image(1)
    assert img.dtype == np.uint8 and img.shape == (4, 6, 3)
    np.testing.assert_array_equal(img[0, 0], [255, 0, 0])  # written as BGR red, read as RGB red


def test_missing_pieces_raise_named_errors(tree, tmp_path):
    root, _ = tree
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_seven_scenes(tmp_path / "nowhere", "chess", "test")
    with pytest.raises(FileNotFoundError, match="fire.*scenes there: chess"):
        load_seven_scenes(root, "fire", "test")
    with pytest.raises(ValueError, match="single folder name"):
        load_seven_scenes(root, "../chess", "test")
    with pytest.raises(ValueError, match="split"):
        load_seven_scenes(root, "chess", "val")
    pose = root / "chess" / "seq-01" / "frame-000000.pose.txt"
    pose.write_text("1 0 0\n0 1 0\n")
    with pytest.raises(ValueError, match=r"frame-000000.pose.txt: expected a 4x4 matrix \(16 numbers\), got 6"):
        load_seven_scenes(root, "chess", "train")
    pose.write_text(" ".join(["1", "0", "0", "0"] * 4))
    with pytest.raises(ValueError, match="frame-000000.pose.txt: the bottom row"):
        load_seven_scenes(root, "chess", "train")
    pose.write_text("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(ValueError, match="frame-000000.pose.txt.*R\\^T R"):
        load_seven_scenes(root, "chess", "train")
    np.savetxt(pose, np.eye(4))
    (root / "chess" / "seq-01" / "frame-000001.color.png").unlink()
    with pytest.raises(FileNotFoundError, match="frame-000001.color.png"):
        load_seven_scenes(root, "chess", "train").load_image(1)


@pytest.mark.parametrize(
    "content, message",
    [
        (
            b"\xef\xbb\xbf1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "frame-000000.pose.txt:1: file starts with a UTF-8 byte-order mark",
        ),
        (b"1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 \xff\n", "frame-000000.pose.txt:4: not UTF-8"),
    ],
)
def test_bom_and_non_utf8_pose_files_name_file_and_line(tree, content, message):
    root, _ = tree
    (root / "chess" / "seq-01" / "frame-000000.pose.txt").write_bytes(content)
    with pytest.raises(ValueError, match=message):
        load_seven_scenes(root, "chess", "train")


def test_split_file_errors_name_the_line(tree):
    root, _ = tree
    (root / "chess" / "TrainSplit.txt").write_text("sequence1\n../seq-01\n")
    with pytest.raises(ValueError, match=r"TrainSplit.txt:2: expected 'sequenceN', got '../seq-01'"):
        load_seven_scenes(root, "chess", "train")
    (root / "chess" / "TrainSplit.txt").write_bytes(b"\xef\xbb\xbfsequence1\n")
    with pytest.raises(ValueError, match="TrainSplit.txt:1: file starts with a UTF-8 byte-order mark"):
        load_seven_scenes(root, "chess", "train")


def test_symlinked_image_leaving_the_scene_is_refused(tree, tmp_path):
    root, _ = tree
    outside = tmp_path / "outside.png"
    outside.write_bytes(b"x")
    link = root / "chess" / "seq-03" / "frame-000000.color.png"
    link.unlink()
    os.symlink(outside, link)
    with pytest.raises(
        UnsafePathError, match=r"frame-000000.pose.txt: refusing image name 'seq-03/frame-000000.color.png'"
    ):
        load_seven_scenes(root, "chess", "test")
