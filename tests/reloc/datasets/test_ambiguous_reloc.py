"""Ambiguous relocalization (Deng/Bui et al.) loader on tiny trees (reloc/datasets/ambiguous_reloc.py):
the authors' code spelling (train/, rgb_matched/) and their README's (Train/, rgb/), camera.yaml."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from reloc.datasets import load_pose_dataset
from reloc.datasets.ambiguous_reloc import load_ambiguous_reloc, read_camera_yaml

S = math.sqrt(0.5)
CAMERA = "image_width: 540\nimage_height: 960\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [700, 0, 270, 0, 700, 480, 0, 0, 1]\n"


def make_tree(root, split_names=("train", "test"), image_dir="rgb_matched"):
    for split, seqs in zip(split_names, (("seq00", "seq01"), ("seq03",))):
        for seq in seqs:
            d = root / "blue_chairs" / split / seq
            (d / image_dir).mkdir(parents=True)
            sid = int(seq[3:])
            # seq_id, frame_id, qw, qx, qy, qz, tx, ty, tz ; 90 deg about world z
            lines = [f"{sid}, {i}, {S}, 0.0, 0.0, {S}, {i}.5, 2.0, -1.0" for i in range(3)]
            (d / f"poses_{seq}.txt").write_text("\n".join(lines) + "\n")
            for i in range(3):
                cv2.imwrite(str(d / image_dir / f"frame-color-{i:04d}.png"), np.full((3, 3, 3), 40 * i, np.uint8))
    return root


@pytest.fixture
def tree(tmp_path):
    return make_tree(tmp_path)


def test_layout_names_and_camera_to_world_convention(tree):
    ds = load_ambiguous_reloc(tree, "blue_chairs", "train")
    assert len(ds) == 6 and ds.intrinsics is None
    assert ds.names[0] == "seq00/rgb_matched/frame-color-0000.png"
    assert ds.names[-1] == "seq01/rgb_matched/frame-color-0002.png"
    np.testing.assert_allclose(ds.world_from_cam[1, :3, 3], [1.5, 2.0, -1.0])
    np.testing.assert_allclose(ds.world_from_cam[1, :3, 0], [0, 1, 0], atol=1e-12)  # R = R(q), camera x -> world y
    assert ds.load_image(2)[0, 0, 0] == 80
    assert (
        load_pose_dataset("ambiguous", tree, "blue_chairs", "test").names[0] == "seq03/rgb_matched/frame-color-0000.png"
    )


def test_readme_spelling_train_test_rgb(tmp_path):
    make_tree(tmp_path, split_names=("Train", "Test"), image_dir="rgb")
    ds = load_ambiguous_reloc(tmp_path, "blue_chairs", "train")
    assert ds.split == "train" and ds.names[0] == "seq00/rgb/frame-color-0000.png"
    assert ds.image_paths[0] == tmp_path / "blue_chairs" / "Train" / "seq00" / "rgb" / "frame-color-0000.png"
    assert ds.load_image(1)[0, 0, 0] == 40
    assert len(load_ambiguous_reloc(tmp_path, "blue_chairs", "TEST")) == 3
    (tmp_path / "blue_chairs" / "train").mkdir()
    with pytest.raises(ValueError, match="several folders match 'TRAIN'"):
        load_ambiguous_reloc(tmp_path, "blue_chairs", "TRAIN")


def test_camera_yaml_gives_intrinsics(tree):
    (tree / "camera.yaml").write_text(CAMERA)
    ds = load_ambiguous_reloc(tree, "blue_chairs", "test")
    np.testing.assert_allclose(ds.intrinsics, [[700, 0, 270], [0, 700, 480], [0, 0, 1]])
    assert ds.intrinsics_size == (540, 960)
    # the 3 x 3 px test images: K is scaled from 540 x 960 to them, then fitted
    small = ds.resized(3)
    np.testing.assert_allclose(small.intrinsics[0, 0], 700 * 3 / 540)
    (tree / "blue_chairs" / "camera.yaml").write_text(CAMERA.replace("700, 0, 270", "650, 0, 270"))
    assert load_ambiguous_reloc(tree, "blue_chairs", "test").intrinsics[0, 0] == 650  # the scene's file wins


@pytest.mark.parametrize(
    "text, message",
    [
        ("camera_matrix: {data: [1, 2, 3]}\n", "expected camera_matrix.data with 9 numbers"),
        ("camera_matrix: {rows: 2, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n", "must be 3 x 3"),
        ("camera_matrix: {data: [0, 0, 1, 0, 1, 1, 0, 0, 1]}\n", "not a camera matrix"),
        ("camera_matrix: {data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\nimage_width: -3\n", "image_width and image_height"),
        ("camera_matrix: [unclosed\n", "camera.yaml:2: not valid YAML"),
    ],
)
def test_bad_camera_yaml_names_the_file(tmp_path, text, message):
    (tmp_path / "camera.yaml").write_text(text)
    with pytest.raises(ValueError, match=message):
        read_camera_yaml(tmp_path / "camera.yaml")


def test_errors(tree):
    with pytest.raises(FileNotFoundError, match="val.*folders there: test, train"):
        load_ambiguous_reloc(tree, "blue_chairs", "val")
    with pytest.raises(FileNotFoundError, match="seminar"):
        load_ambiguous_reloc(tree, "seminar", "test")
    (tree / "blue_chairs" / "test" / "seq03" / "poses_seq03.txt").write_text("3, 0, 1, 0, 0, 0, 1, 2\n")
    with pytest.raises(ValueError, match=r"poses_seq03.txt:1: expected 9 fields"):
        load_ambiguous_reloc(tree, "blue_chairs", "test")
    (tree / "blue_chairs" / "test" / "seq03" / "poses_seq03.txt").write_bytes(
        b"\xef\xbb\xbf3, 0, 1, 0, 0, 0, 1, 2, 3\n"
    )
    with pytest.raises(ValueError, match=r"poses_seq03.txt:1: file starts with a UTF-8 byte-order mark"):
        load_ambiguous_reloc(tree, "blue_chairs", "test")
    (tree / "blue_chairs" / "test" / "seq03" / "poses_seq03.txt").unlink()
    with pytest.raises(FileNotFoundError, match="poses_seq03.txt"):
        load_ambiguous_reloc(tree, "blue_chairs", "test")
