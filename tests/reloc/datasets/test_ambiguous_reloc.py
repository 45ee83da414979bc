"""Ambiguous relocalization (Deng/Bui et al.) loader on a tiny tree (reloc/datasets/ambiguous_reloc.py)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from reloc.datasets import load_pose_dataset
from reloc.datasets.ambiguous_reloc import load_ambiguous_reloc


@pytest.fixture
def tree(tmp_path):
    s = math.sqrt(0.5)
    for split, seqs in (("train", ("seq00", "seq01")), ("test", ("seq03",))):
        for seq in seqs:
            d = tmp_path / "blue_chairs" / split / seq
            (d / "rgb_matched").mkdir(parents=True)
            sid = int(seq[3:])
            # seq_id, frame_id, qw, qx, qy, qz, tx, ty, tz ; 90 deg about world z
            lines = [f"{sid}, {i}, {s}, 0.0, 0.0, {s}, {i}.5, 2.0, -1.0" for i in range(3)]
            (d / f"poses_{seq}.txt").write_text("\n".join(lines) + "\n")
            for i in range(3):
                cv2.imwrite(str(d / "rgb_matched" / f"frame-color-{i:04d}.png"), np.full((3, 3, 3), 40 * i, np.uint8))
    return tmp_path


def test_layout_names_and_camera_to_world_convention(tree):
    ds = load_ambiguous_reloc(tree, "blue_chairs", "train")
    assert len(ds) == 6
    assert ds.names[0] == "seq00/rgb_matched/frame-color-0000.png"
    assert ds.names[-1] == "seq01/rgb_matched/frame-color-0002.png"
    np.testing.assert_allclose(ds.world_from_cam[1, :3, 3], [1.5, 2.0, -1.0])
    np.testing.assert_allclose(ds.world_from_cam[1, :3, 0], [0, 1, 0], atol=1e-12)  # R = R(q), camera x -> world y
    assert ds.load_image(2)[0, 0, 0] == 80
    assert (
        load_pose_dataset("ambiguous", tree, "blue_chairs", "test").names[0] == "seq03/rgb_matched/frame-color-0000.png"
    )


def test_errors(tree):
    with pytest.raises(FileNotFoundError, match="val"):
        load_ambiguous_reloc(tree, "blue_chairs", "val")
    with pytest.raises(FileNotFoundError, match="seminar"):
        load_ambiguous_reloc(tree, "seminar", "test")
    (tree / "blue_chairs" / "test" / "seq03" / "poses_seq03.txt").write_text("3, 0, 1, 0, 0, 0, 1, 2\n")
    with pytest.raises(ValueError, match=r"poses_seq03.txt:1: expected 9 fields"):
        load_ambiguous_reloc(tree, "blue_chairs", "test")
    (tree / "blue_chairs" / "test" / "seq03" / "poses_seq03.txt").unlink()
    with pytest.raises(FileNotFoundError, match="poses_seq03.txt"):
        load_ambiguous_reloc(tree, "blue_chairs", "test")
