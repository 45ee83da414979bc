"""reloc/io.py: atomic writes leave nothing half-written; output paths are checked before any work."""

import json
import math
import os

import numpy as np
import pytest
import torch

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
