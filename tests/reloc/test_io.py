"""reloc/io.py: atomic writes leave nothing half-written; output paths are checked before any work."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from reloc import io as reloc_io
from reloc.io import (
    OutputPathError,
    atomic_path,
    atomic_savez,
    atomic_torch_save,
    atomic_write_json,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    to_jsonable,
)
from synth_scenes import safe_io


def test_atomic_write_replaces_whole_files_and_cleans_up_on_failure(tmp_path):
    p = tmp_path / "sub" / "a.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert p.read_text() == "two"  # the old version survives
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.txt"]  # no temp file left
    assert oct(p.stat().st_mode & 0o777) != oct(0o600)  # an ordinary file, not mkstemp's 0600


def test_json_is_always_valid_json(tmp_path):
    obj = {
        "nan": float("nan"),
        "inf": math.inf,
        "np": np.float32(1.5),
        "arr": np.arange(3),
        "t": torch.tensor([1.0]),
        "i": np.int64(2),
        "b": np.bool_(True),
        3: (1, 2),
        "path": tmp_path,
    }
    path = atomic_write_json(tmp_path / "x.json", obj)
    back = json.loads(path.read_text())
    assert back == {
        "nan": None,
        "inf": None,
        "np": 1.5,
        "arr": [0, 1, 2],
        "t": [1.0],
        "i": 2,
        "b": True,
        "3": [1, 2],
        "path": str(tmp_path),
    }
    assert to_jsonable({"x": [float("-inf")]}) == {"x": [None]}


def test_torch_and_npz(tmp_path):
    atomic_torch_save(tmp_path / "w.pt", {"a": torch.ones(2)})
    assert torch.equal(torch.load(tmp_path / "w.pt", weights_only=True)["a"], torch.ones(2))
    atomic_savez(tmp_path / "a.npz", x=np.arange(4))
    assert np.load(tmp_path / "a.npz")["x"].tolist() == [0, 1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "w.pt"]


def test_output_checks_name_the_problem_and_create_nothing(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_dir(afile)
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_dir(afile / "sub")
    with pytest.raises(OutputPathError, match="is a folder; give a file path"):
        check_output_file(tmp_path, suffix=".pt")
    with pytest.raises(OutputPathError, match="must end in .pt"):
        check_output_file(tmp_path / "m.ckpt", suffix=".pt")
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_file(afile / "m.pt")
    assert issubclass(OutputPathError, ValueError)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="no permission"):
            check_output_file(locked / "m.pt")
    finally:
        locked.chmod(0o700)


def test_one_writer_for_both_packages():
    assert reloc_io.OutputPathError is safe_io.OutputPathError and reloc_io.OutputWriteError is safe_io.OutputWriteError
    assert reloc_io.atomic_paths is safe_io.atomic_paths


_FSIZE_SCRIPT = """
import resource, sys, torch
from reloc.io import OutputWriteError, atomic_torch_save, atomic_savez
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
for save in (lambda p: atomic_torch_save(p, {"w": torch.ones(100_000)}), lambda p: atomic_savez(p, x=torch.rand(100_000).numpy())):
    try:
        save(sys.argv[1])
    except OutputWriteError as e:
        print(e)
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="RLIMIT_FSIZE is POSIX")
def test_a_full_disk_while_saving_tensors_names_the_file_and_leaves_nothing(tmp_path):
    # the kernel refuses writes past 4 KiB (EFBIG), as on a full disk; torch's own file writer would say
    # "RuntimeError: [enforce fail at inline_container.cc] unexpected pos ..." naming neither file nor cause
    out = tmp_path / "m.pt"
    run = subprocess.run([sys.executable, "-c", _FSIZE_SCRIPT, str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == [f"cannot write {out}: file too large"] * 2
    assert os.listdir(tmp_path) == []


def test_checkpoint_bytes_do_not_depend_on_the_temporary_name(tmp_path):
    obj = {"a": torch.arange(5.0), "b": {"c": torch.ones(2, 2)}}
    first = atomic_torch_save(tmp_path / "x.pt", obj).read_bytes()
    assert atomic_torch_save(tmp_path / "x.pt", obj).read_bytes() == first
    assert atomic_torch_save(tmp_path / "y.pt", obj).read_bytes() == first
