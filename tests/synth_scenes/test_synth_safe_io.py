"""synth_scenes/safe_io.py: names resolved inside a root, strict UTF-8 text, atomic writes."""

import os

import pytest

from synth_scenes.safe_io import UnsafePathError, atomic_write_bytes, atomic_write_text, read_text, resolve_inside


@pytest.mark.parametrize(
    "name, why",
    [
        ("/etc/passwd", "absolute path"),
        ("../secret.png", "'..'"),
        ("images/../../secret.png", "'..'"),
        ("C:/Windows/win.ini", "absolute path"),
        ("images\\000000.png", "backslash"),
        ("", "non-empty"),
    ],
)
def test_resolve_inside_refuses_names_outside_the_root(tmp_path, name, why):
    with pytest.raises(UnsafePathError, match=why) as info:
        resolve_inside(tmp_path, name, source="manifest.json: frame 3")
    assert "manifest.json: frame 3" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_resolve_inside_follows_symlinks(tmp_path):
    (tmp_path / "images").mkdir()
    assert resolve_inside(tmp_path, "images/000000.png") == tmp_path / "images" / "000000.png"
    outside = tmp_path.parent / f"{tmp_path.name}-outside"
    outside.mkdir()
    (tmp_path / "images" / "link").symlink_to(outside)
    with pytest.raises(UnsafePathError, match="symlink"):
        resolve_inside(tmp_path, "images/link/x.png")


def test_read_text_names_file_and_line(tmp_path):
    p = tmp_path / "f.txt"
    p.write_bytes(b"a\nb\n")
    assert read_text(p) == "a\nb\n"
    p.write_bytes(b"\xef\xbb\xbfa b\n")
    with pytest.raises(ValueError, match=r"f\.txt:1: .*byte-order mark"):
        read_text(p)
    p.write_bytes(b"line one\nline two\nbad \xff byte\n")
    with pytest.raises(ValueError, match=r"f\.txt:3: not UTF-8 text \(byte 0xff"):
        read_text(p)


def test_atomic_writes_leave_no_temporary_file(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "hello")
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "a.txt").read_text() == "hello" and (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.bin"]
    with pytest.raises(OSError):
        atomic_write_text(tmp_path / "missing" / "c.txt", "x")
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.bin"]
