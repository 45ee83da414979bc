"""synth_scenes/posefile.py: the `image x y z qw qx qy qz` pose file."""

import numpy as np
import pytest

from synth_scenes import read_pose_file, write_pose_file
from synth_scenes.geometry import rotation_from_quat_wxyz


def poses(n, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = rotation_from_quat_wxyz(rng.normal(size=(n, 4)))
    T[:, :3, 3] = rng.normal(size=(n, 3)) * 10
    return T


def test_round_trip(tmp_path):
    T = poses(20)
    names = [f"images/{i:06d}.png" for i in range(20)]
    path = write_pose_file(tmp_path / "poses.txt", names, T, header="hello\nworld")
    got_names, got = read_pose_file(path)
    assert got_names == names
    np.testing.assert_allclose(got, T, atol=1e-6)
    line = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0].split()
    assert line[0] == names[0] and len(line) == 8
    np.testing.assert_allclose([float(v) for v in line[1:4]], T[0, :3, 3], atol=1e-8)  # camera centre


def test_comments_blank_lines_and_errors(tmp_path):
    p = tmp_path / "p.txt"
    p.write_text("# c\n\nimg.png 1 2 3 1 0 0 0\n")
    names, T = read_pose_file(p)
    assert names == ["img.png"] and np.allclose(T[0], np.r_[np.c_[np.eye(3), [1, 2, 3]], [[0, 0, 0, 1]]])
    p.write_text("img.png 1 2 3 1 0 0\n")
    with pytest.raises(ValueError, match=r"p.txt:1: expected"):
        read_pose_file(p)
    p.write_text("img.png 1 2 x 1 0 0 0\n")
    with pytest.raises(ValueError, match="non-numeric"):
        read_pose_file(p)
    p.write_text("img.png 1 2 3 0 0 0 0\n")
    with pytest.raises(ValueError, match="quaternion"):
        read_pose_file(p)
    with pytest.raises(FileNotFoundError):
        read_pose_file(tmp_path / "missing.txt")
    with pytest.raises(ValueError, match="whitespace"):
        write_pose_file(p, ["a b"], poses(1))
    with pytest.raises(ValueError, match="names"):
        write_pose_file(p, ["a", "b"], poses(1))


@pytest.mark.parametrize("name", ["/etc/passwd", "../outside.png", "images/../../outside.png"])
def test_reader_refuses_names_outside_the_root(tmp_path, name):
    p = tmp_path / "poses.txt"
    p.write_text(f"# header\nimages/000000.png 0 0 0 1 0 0 0\n{name} 1 2 3 1 0 0 0\n")
    with pytest.raises(ValueError, match=r"poses\.txt:3: refusing image name") as info:
        read_pose_file(p)
    assert repr(name) in str(info.value)
    with pytest.raises(ValueError, match="refusing image name"):
        write_pose_file(tmp_path / "w.txt", [name], poses(1))
    assert not (tmp_path / "w.txt").exists()


def test_reader_checks_against_a_given_root(tmp_path):
    (tmp_path / "sub").mkdir()
    p = tmp_path / "sub" / "poses.txt"
    p.write_text("../images/a.png 0 0 0 1 0 0 0\n")
    with pytest.raises(ValueError, match="'..'"):
        read_pose_file(p)
    with pytest.raises(ValueError, match="'..'"):  # lexical '..' is refused whatever the root
        read_pose_file(p, root=tmp_path)


def test_bom_and_non_utf8_name_the_file_and_line(tmp_path):
    p = tmp_path / "poses.txt"
    p.write_bytes(b"\xef\xbb\xbfimg.png 1 2 3 1 0 0 0\n")
    with pytest.raises(ValueError, match=r"poses\.txt:1: .*byte-order mark"):
        read_pose_file(p)
    p.write_bytes(b"# ok\nimg.png 1 2 3 1 0 0 0\n\xe9t\xe9.png 1 2 3 1 0 0 0\n")
    with pytest.raises(ValueError, match=r"poses\.txt:3: not UTF-8"):
        read_pose_file(p)
