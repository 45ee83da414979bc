"""Pose and uncertainty text files (reloc/datasets/pose_files.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reloc.datasets.pose_files import read_pose_file, read_uncertainty_file, write_pose_file, write_uncertainty_file
from reloc.geometry import se3_exp


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    g = torch.Generator().manual_seed(seed)
    return se3_exp(torch.randn(n, 6, generator=g, dtype=torch.float64) * 2).numpy()


def test_pose_file_round_trip(tmp_path):
    names = [f"seq-0{i % 3}/frame-{i:06d}.color.png" for i in range(20)]
    poses = random_poses(20)
    path = write_pose_file(tmp_path / "poses.txt", names, poses, header="test file")
    read_names, read_poses = read_pose_file(path)
    assert read_names == names
    assert read_poses.dtype == np.float64 and read_poses.shape == (20, 4, 4)
    np.testing.assert_allclose(read_poses, poses, atol=1e-9)
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write left no temp file


def test_pose_line_is_centre_and_camera_to_world_quaternion(tmp_path):
    s = math.sqrt(0.5)
    path = tmp_path / "p.txt"
    # 90 degrees about world z: camera x axis -> world y
    path.write_text(f"# comment\n\nimg.png 1 2 3 {s} 0 0 {s}\n")
    _, poses = read_pose_file(path)
    np.testing.assert_allclose(poses[0, :3, 3], [1, 2, 3])
    np.testing.assert_allclose(poses[0, :3, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(poses[0, 3], [0, 0, 0, 1])


@pytest.mark.parametrize(
    "bad_line, message",
    [
        ("img.png 1 2 3 1 0 0", "expected 8 fields"),
        ("img.png 1 2 x 1 0 0 0", "not a number"),
        ("img.png 1 2 nan 1 0 0 0", "NaN"),
        ("img.png 1 2 3 0 0 0 0", "zero quaternion"),
        ("img.png 1e308 2 3 1 0 0 0", "camera centre 1e308 2 3 beyond 1e\\+12 m of the origin"),
    ],
)
def test_malformed_pose_line_names_file_and_line(tmp_path, bad_line, message):
    path = tmp_path / "bad.txt"
    path.write_text("# header\na.png 0 0 0 1 0 0 0\n" + bad_line + "\n")
    with pytest.raises(ValueError, match=message) as info:
        read_pose_file(path)
    assert f"{path}:3:" in str(info.value)


@pytest.mark.parametrize(
    "content, message",
    [
        (b"\xef\xbb\xbfa.png 0 0 0 1 0 0 0\n", r"bad.txt:1: file starts with a UTF-8 byte-order mark"),
        (b"a.png 0 0 0 1 0 0 0\n\xe9.png 0 0 0 1 0 0 0\n", r"bad.txt:2: not UTF-8 text \(byte 0xe9"),
        (b"a.png 0 0 0 1 0 0 0\r\nb.png 0 0 0 1 0 0\r\n", r"bad.txt:2: expected 8 fields"),
    ],
)
def test_encoding_and_shape_errors_name_file_and_line(tmp_path, content, message):
    path = tmp_path / "bad.txt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=message) as info:
        read_pose_file(path)
    assert "\n" not in str(info.value)  # one line


def test_missing_file_names_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        read_pose_file(tmp_path / "nope.txt")
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        read_uncertainty_file(tmp_path / "nope.txt")


def test_uncertainty_file_round_trip_and_duplicates(tmp_path):
    path = write_uncertainty_file(tmp_path / "u.txt", ["a.png", "b.png"], np.array([0.5, -2.0]))
    names, values = read_uncertainty_file(path)
    assert names == ["a.png", "b.png"]
    np.testing.assert_allclose(values, [0.5, -2.0])
    path.write_text("a.png 1\nb.png 2\na.png 3\n")
    with pytest.raises(ValueError, match=r"u.txt:3: image 'a.png' already listed on line 1"):
        read_uncertainty_file(path)


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        write_pose_file(tmp_path / "x.txt", ["a"], np.eye(3)[None])
    with pytest.raises(ValueError, match="whitespace"):
        write_pose_file(tmp_path / "x.txt", ["a b"], np.eye(4)[None])
