"""synth_scenes/cli.py: generate, preview, list; bad arguments exit 2 without a traceback."""

import pytest

from synth_scenes import load_dataset
from synth_scenes.cli import _UsageError, build_parser, main, parse_param, version_string
from synth_scenes.generate import GENERATOR_VERSION


def test_generate_and_preview(gl_ok, tmp_path, capsys):
    out = tmp_path / "ood"
    argv = [
        "generate",
        "--family",
        "room",
        "--split",
        "ood",
        "--ood",
        "yaw",
        "--levels",
        "0",
        "0.5",
        "--frames",
        "2",
        "--size",
        "16",
        "--seed",
        "3",
        "--landmarks",
        "1",
        "--param",
        "loops=1",
        "--lighting",
        "warm",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    ds = load_dataset(out, load_images=False)
    assert len(ds) == 4 and ds.scene_config.params == {"landmarks": 1, "loops": 1}
    assert ds.scene_config.lighting == "warm"
    assert main(argv) == 0  # same arguments: skipped
    png = tmp_path / "sheet.png"
    assert main(["preview", str(out), "--out", str(png), "--n", "3"]) == 0
    assert png.is_file() and not (tmp_path / "sheet.html").exists()  # a .png --out: the contact sheet only
    assert str(png) in capsys.readouterr().out


def test_list(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for word in ("corridor", "room", "hall", "--param period=", "landmarks", "ood yaw", "moved", "OOD families:"):
        assert word in text


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["--version"])
    assert info.value.code == 0
    capsys.readouterr()
    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.strip() == version_string()
    assert out.startswith("synth-scenes ") and f"generator {GENERATOR_VERSION}" in out


def test_preview_writes_html_and_png_by_default(gl_ok, tmp_path, capsys):
    out = tmp_path / "ds"
    argv = ["generate", "--family", "hall", "--split", "ood", "--ood", "light", "--levels", "1", "0.5"]
    argv += ["--frames", "2", "--size", "16", "--workers", "2", "--shards", "2", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert main(["preview", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert printed[-2:] == [str(out / "preview.html"), str(out / "preview.png")]
    page = (out / "preview.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "data:image/png;base64," in page and "light" in page


def test_bad_arguments_are_one_line():
    """The full table lives in test_synth_bad_inputs.py."""
    with pytest.raises(_UsageError, match="synth-scenes: error: "):
        build_parser().parse_args(["frobnicate"])


def test_parse_param():
    assert parse_param("period=2.5") == ("period", 2.5)
    assert parse_param("doors=false") == ("doors", False)
    assert parse_param("wall_color=[0.1,0.2,0.3]") == ("wall_color", [0.1, 0.2, 0.3])
    assert parse_param("name=abc") == ("name", "abc")
