"""Ceiling / rig set of VaPoR, loader on a tiny tree (reloc/datasets/vapor_ceiling.py); kind ``vapor_ceiling``
and its old name ``ceiling``."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from reloc.datasets import load_pose_dataset
from reloc.datasets.vapor_ceiling import load_vapor_ceiling


@pytest.mark.parametrize("kind", ["vapor_ceiling", "ceiling"])
def test_layout_names_and_convention(tmp_path, kind):
    s = math.sqrt(0.5)
    for seq in ("0", "1"):
        d = tmp_path / "ceiling" / "test" / seq
        (d / "images").mkdir(parents=True)
        # seq_id frame_id tx ty tz qw qx qy qz ; 90 deg about world x
        (d / "poses.txt").write_text(f"{seq} 7 1.0 2.0 3.0 {s} {s} 0 0\n{seq} 8 1.5 2.0 3.0 1 0 0 0\n")
        cv2.imwrite(str(d / "images" / "000007.jpg"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "ceiling" / "test" / "notes").mkdir()  # a folder without poses.txt is not a sequence
    ds = load_pose_dataset(kind, tmp_path, "ceiling", "test")
    assert ds.kind == "vapor_ceiling"
    assert ds.names == ("0/images/000007.jpg", "0/images/000008.jpg", "1/images/000007.jpg", "1/images/000008.jpg")
    np.testing.assert_allclose(ds.world_from_cam[0, :3, 3], [1, 2, 3])
    np.testing.assert_allclose(ds.world_from_cam[0, :3, 1], [0, 0, 1], atol=1e-12)  # camera y -> world z
    assert ds.load_image(0).shape == (8, 8, 3)
    with pytest.raises(FileNotFoundError, match="000008.jpg"):
        ds.load_image(1)


def test_errors(tmp_path):
    (tmp_path / "ceiling" / "train" / "0").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="poses.txt"):
        load_vapor_ceiling(tmp_path, "ceiling", "train")
    (tmp_path / "ceiling" / "train" / "0" / "poses.txt").write_text("0 1 1 2 3 inf 0 0 0\n")
    with pytest.raises(ValueError, match=r"poses.txt:1: NaN or inf"):
        load_vapor_ceiling(tmp_path, "ceiling", "train")
    (tmp_path / "ceiling" / "train" / "0" / "poses.txt").write_text("# nothing yet\n")
    with pytest.raises(ValueError, match="list no frames"):
        load_vapor_ceiling(tmp_path, "ceiling", "train")
    with pytest.raises(FileNotFoundError, match="test"):
        load_vapor_ceiling(tmp_path, "ceiling", "test")
