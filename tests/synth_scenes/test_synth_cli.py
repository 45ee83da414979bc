"""synth_scenes/cli.py: generate, preview, list; bad arguments exit 2 without a traceback."""

import pytest

from synth_scenes import load_dataset
from synth_scenes.cli import main, parse_param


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
    assert png.is_file()
    assert str(png) in capsys.readouterr().out


def test_list(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for word in ("corridor", "room", "hall", "--param period=", "landmarks", "ood yaw", "moved"):
        assert word in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["generate", "--family", "castle", "--out", "x"], "invalid choice"),
        (["generate", "--family", "room", "--split", "ood", "--out", "x"], "--split ood needs --ood"),
        (["generate", "--family", "room", "--ood", "yaw", "--out", "x"], "need --split ood"),
        (["generate", "--family", "room", "--param", "novalue", "--out", "x"], "expected key=value"),
        (["generate", "--family", "room", "--param", "bogus=1", "--out", "x"], "unknown RoomParams parameter"),
        (["generate", "--family", "room", "--frames", "0", "--out", "x"], "frames must be"),
        (["generate", "--family", "room", "--frames", "many", "--out", "x"], "invalid int value"),
        (["generate", "--family", "room", "--size", "1", "2", "3", "--out", "x"], "--size takes"),
        (["generate", "--family", "room"], "--out"),
        (["preview", "/no/such/dir"], "not found"),
        (["frobnicate"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_arguments_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_parse_param():
    assert parse_param("period=2.5") == ("period", 2.5)
    assert parse_param("doors=false") == ("doors", False)
    assert parse_param("wall_color=[0.1,0.2,0.3]") == ("wall_color", [0.1, 0.2, 0.3])
    assert parse_param("name=abc") == ("name", "abc")
