"""synth_scenes/safe_io.py: names resolved inside a root, strict UTF-8 text, the one atomic writer."""

import errno
import os
import subprocess
import sys

import pytest

from synth_scenes.safe_io import (
    OutputPathError,
    OutputWriteError,
    UnsafePathError,
    atomic_path,
    atomic_paths,
    atomic_write_bytes,
    atomic_write_text,
    read_text,
    resolve_inside,
    write_errors,
)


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


def test_a_failed_write_keeps_the_old_file_and_names_path_and_cause(tmp_path):
    p = atomic_write_text(tmp_path / "a.txt", "old")
    with pytest.raises(OutputWriteError, match=rf"^cannot write {p}: no space left on device$") as info:
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(p)
    assert isinstance(info.value, OSError) and isinstance(info.value, OutputPathError)  # and so a ValueError
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:  # other errors pass unchanged, cleaned up too
        raise RuntimeError("not an I/O error")
    assert os.listdir(tmp_path) == ["a.txt"]
    with atomic_path(tmp_path / "x.png") as tmp:
        assert tmp.suffix == ".png" and tmp.name.startswith(".x.png.")  # savefig & co. read the suffix


_FSIZE_SCRIPT = """
import resource, sys
from synth_scenes.safe_io import OutputWriteError, atomic_write_bytes
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
try:
    atomic_write_bytes(sys.argv[1], bytes(100_000))
except OutputWriteError as e:
    print(e)
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="RLIMIT_FSIZE is POSIX")
def test_a_real_write_error_of_the_kernel_is_one_line_and_leaves_nothing(tmp_path):
    # RLIMIT_FSIZE: the kernel refuses writes past 4 KiB (EFBIG; Python ignores SIGXFSZ), as a full disk would
    out = tmp_path / "big.bin"
    run = subprocess.run([sys.executable, "-c", _FSIZE_SCRIPT, str(out)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"cannot write {out}: file too large"
    assert os.listdir(tmp_path) == []


def test_files_written_together_appear_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.npz"
    atomic_write_text(a, "old a")
    with pytest.raises(OutputWriteError, match=rf"^cannot write {b}: no space left on device$"):
        with atomic_paths(a, b) as (ta, tb):
            atomic_write_text(ta, "new a")
            assert tb.suffix == ".npz"
            with write_errors(tb):  # an error naming a temporary path is reported with its file's name
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tb))
    assert a.read_text() == "old a" and os.listdir(tmp_path) == ["a.txt"]
    with atomic_paths(a, b) as (ta, tb):
        atomic_write_text(ta, "new a")
        atomic_write_bytes(tb, b"b")
    assert a.read_text() == "new a" and b.read_bytes() == b"b" and sorted(os.listdir(tmp_path)) == ["a.txt", "b.npz"]


def test_write_errors_converts_only_the_errors_of_a_destination(tmp_path):
    with pytest.raises(OutputWriteError, match=rf"cannot write {tmp_path}: read-only file system"):
        with write_errors(tmp_path):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
    with pytest.raises(FileNotFoundError), write_errors(tmp_path):  # not a destination's error: unchanged
        raise FileNotFoundError(errno.ENOENT, "gone", "input.txt")
    with pytest.raises(OutputWriteError, match="cannot write input.txt: gone"), write_errors(tmp_path, errnos=None):
        raise FileNotFoundError(errno.ENOENT, "gone", "input.txt")
