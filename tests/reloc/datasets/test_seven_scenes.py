"""7-Scenes loader on a tiny tree in the dataset's exact layout (reloc/datasets/seven_scenes.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from reloc.datasets import load_pose_dataset
from reloc.datasets.seven_scenes import load_seven_scenes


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
            T = np.eye(4)
            c, s = np.cos(0.3 * i), np.sin(0.3 * i)
            T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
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
    assert len(load_pose_dataset("7scenes", root, "chess", "train")) == 2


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
    with pytest.raises(FileNotFoundError, match="fire"):
        load_seven_scenes(root, "fire", "test")
    (root / "chess" / "TestSplit.txt").unlink()
    with pytest.raises(FileNotFoundError, match="TestSplit.txt"):
        load_seven_scenes(root, "chess", "test")
    with pytest.raises(ValueError, match="split"):
        load_seven_scenes(root, "chess", "val")
    (root / "chess" / "seq-01" / "frame-000000.pose.txt").write_text("1 0 0\n0 1 0\n")
    with pytest.raises(ValueError, match="frame-000000.pose.txt"):
        load_seven_scenes(root, "chess", "train")
    (root / "chess" / "seq-01" / "frame-000001.color.png").unlink()
    (root / "chess" / "seq-01" / "frame-000000.pose.txt").write_text(" ".join(["1", "0", "0", "0"] * 4))
    with pytest.raises(FileNotFoundError, match="frame-000001.color.png"):
        load_seven_scenes(root, "chess", "train").load_image(1)
