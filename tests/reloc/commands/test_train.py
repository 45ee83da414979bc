"""reloc/commands/train.py: ``reloc train`` refuses to overwrite without ``--overwrite``, says a collapse once."""

import functools
import logging
import math
import warnings

import pytest

import reloc.model
from reloc.checkpoint import read_checkpoint
from reloc.cli import main as cli
from reloc.commands._lazy import show
from reloc.config import PRESETS
from reloc.diagnostics import check_collapse

pytestmark = pytest.mark.usefixtures("one_thread")

TINY = ["--preset", "tiny", "--iterations", "2", "--no-progress"]


@pytest.mark.parametrize("existing", ["m.pt", "m.history.json"])
def test_an_existing_output_is_refused_before_any_work(tmp_path, capsys, existing):
    (tmp_path / existing).write_bytes(b"old")
    missing = tmp_path / "no-such-dataset"  # loading it would fail: the outputs are checked first
    code = cli(["train", "--data", str(missing), "--out", str(tmp_path / "m.pt"), *TINY])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"{tmp_path / existing} exists; pass --overwrite to replace it" in err
    assert (tmp_path / existing).read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == [existing]


@pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning")  # 2 iterations learn no latent
def test_overwrite_replaces_the_checkpoint_and_its_history(tiny_data, tmp_path):
    out = tmp_path / "m.pt"
    out.write_bytes(b"old")
    out.with_suffix(".history.json").write_text("{}")
    assert cli(["train", "--data", str(tiny_data["train"]), "--out", str(out), "--overwrite", *TINY]) == 0
    assert read_checkpoint(out)["meta"]["data"] == str(tiny_data["train"])
    assert out.with_suffix(".history.json").read_text() != "{}"


def test_a_latent_collapse_is_reported_once(tiny_data, tmp_path, monkeypatch, caplog):
    """Both channels counted: the LatentCollapseWarning and the log records of one ``reloc train``."""
    monkeypatch.setattr(reloc.model, "check_collapse", functools.partial(check_collapse, kl_floor=math.inf))
    argv = ["train", "--data", str(tiny_data["train"]), "--out", str(tmp_path / "m.pt"), *TINY]
    with caplog.at_level(logging.DEBUG), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert cli(argv) == 0
    said = [str(w.message) for w in caught] + [r.getMessage() for r in caplog.records]
    assert len([m for m in said if "latent collapse" in m]) == 1, said


def test_help_shows_every_preset_s_values(capsys, monkeypatch):
    """--iterations / --seed / --free-bits: the values each preset gives them, read from the presets."""
    monkeypatch.setenv("COLUMNS", "1000")
    with pytest.raises(SystemExit) as info:
        cli(["train", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for option, field in (("--iterations", "iterations"), ("--seed", "seed"), ("--free-bits", "free_bits")):
        values = ", ".join(f"{name} {show(getattr(p.train, field))}" for name, p in PRESETS.items())
        assert f"(default: the --preset's: {values})" in text, option
    assert f"known: {', '.join(PRESETS)})" in text and {"paper-lite", "cpu-random"} <= set(PRESETS)
    assert "--overwrite replace an existing checkpoint" in text
