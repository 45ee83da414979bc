"""synth_scenes/cli.py: generate, preview, verify, list; bad arguments exit 2 without a traceback."""

import dataclasses
import json
import re
import shutil
import subprocess
import sys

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


@pytest.fixture
def dataset_copy(tiny_dataset, tmp_path):
    """A writable copy of the tiny dataset (with depth)."""
    return shutil.copytree(tiny_dataset[1], tmp_path / "ds")


def test_verify_passes_on_a_fresh_dataset(dataset_copy, capsys):
    listed = (dataset_copy / "checksums.sha256").read_text().splitlines()
    assert len(listed) == 2 * 6 + 2  # 6 RGB and 6 depth images, poses.txt, manifest.json
    assert main(["verify", str(dataset_copy)]) == 0
    size = sum(p.stat().st_size for p in dataset_copy.rglob("*.*") if p.name != "checksums.sha256")
    assert capsys.readouterr().out == f"{dataset_copy}: 14 files intact ({size} bytes, checksums.sha256)\n"
    (dataset_copy / "notes.txt").write_text("not part of the dataset")  # e.g. preview.html
    assert main(["verify", str(dataset_copy)]) == 0
    assert "1 other file(s) not covered, e.g. notes.txt" in capsys.readouterr().out
    if shutil.which("sha256sum"):  # the standard tool reads the same file
        subprocess.run(["sha256sum", "--check", "--quiet", "checksums.sha256"], cwd=dataset_copy, check=True)


@pytest.mark.parametrize(
    "damage, message",
    [
        ("truncate", "images/000003.png is damaged: its SHA-256 does not match checksums.sha256 (100 bytes)"),
        ("delete", "depth/000002.png is missing (listed in checksums.sha256)"),
        ("unlist", "images/000005.png is not listed in checksums.sha256"),
    ],
)
def test_verify_fails_in_one_line_naming_the_file(dataset_copy, capsys, damage, message):
    if damage == "truncate":
        f = dataset_copy / "images" / "000003.png"
        f.write_bytes(f.read_bytes()[:100])
    elif damage == "delete":
        (dataset_copy / "depth" / "000002.png").unlink()
    else:
        sums = dataset_copy / "checksums.sha256"
        sums.write_text("".join(x for x in sums.read_text().splitlines(True) if "images/000005.png" not in x))
    assert main(["verify", str(dataset_copy)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == f"synth-scenes: error: {dataset_copy}: {message}\n"


def test_bad_arguments_are_one_line():
    """The full table lives in test_synth_bad_inputs.py."""
    with pytest.raises(_UsageError, match="synth-scenes: error: "):
        build_parser().parse_args(["frobnicate"])


def test_parse_param():
    assert parse_param("period=2.5") == ("period", 2.5)
    assert parse_param("doors=false") == ("doors", False)
    assert parse_param("wall_color=[0.1,0.2,0.3]") == ("wall_color", [0.1, 0.2, 0.3])
    assert parse_param("name=abc") == ("name", "abc")


_PROBE = """
import contextlib, io, json, sys
import synth_scenes.cli as cli
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    codes = [cli.main(["--help"]), cli.main(["generate", "--bogus"]), cli.main(["preview", "--help"])]
cli.build_parser().format_help()
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("numpy", "cv2", "trimesh", "pyrender", "reloc", "envs"))
print(json.dumps({"codes": codes, "heavy": heavy, "ours": sorted(m for m in sys.modules if m.startswith("synth_scenes"))}))
"""


def test_help_and_usage_errors_import_nothing_heavy():
    """``synth-scenes --help``, a usage error and a command's help without numpy, OpenCV or trimesh."""
    res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out == {"codes": [0, 2, 0], "heavy": [], "ours": ["synth_scenes", "synth_scenes.cli"]}


def test_python_dash_m_synth_scenes():
    res = subprocess.run(
        [sys.executable, "-m", "synth_scenes", "--version"], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0 and res.stdout.strip() == version_string()
    res = subprocess.run([sys.executable, "-m", "synth_scenes"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "the following arguments are required" in res.stderr


def test_generate_defaults_are_the_config_s(monkeypatch, tmp_path, capsys):
    """Options not given keep GenerateConfig's defaults, and ``generate --help`` shows those."""
    import synth_scenes.generate as generate

    seen = []
    monkeypatch.setattr(generate, "generate_dataset", lambda cfg: seen.append(cfg) or cfg.out)
    assert main(["generate", "--family", "room", "--out", str(tmp_path / "ds"), "--frames", "3"]) == 0
    assert seen == [generate.GenerateConfig(family="room", out=str(tmp_path / "ds"), frames=3)]
    monkeypatch.setenv("COLUMNS", "1000")
    capsys.readouterr()
    assert main(["generate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    defaults = {f.name: f.default for f in dataclasses.fields(generate.GenerateConfig)}
    for option, field in (("frames", "frames"), ("yfov", "yfov"), ("connect-timeout", "connect_timeout")):
        assert re.search(rf"--{option} \S+ [^()]*(\([^()]*\)[^()]*)?\(default: {defaults[field]:g}\)", text), option
    assert f"at most {generate.MAX_FRAMES})" in text and f"(default: {defaults['size']})" in text
    from synth_scenes.registry import FAMILIES

    assert f"--family {{{','.join(sorted(FAMILIES))}}}" in text  # choices read from the registry


def test_generate_seed_leaves_the_scene_and_help_says_so(monkeypatch, tmp_path, capsys):
    """``--split test --seed 1`` renders the training set's scene (the seed trap); ``--scene-seed`` picks
    another scene, and the help states both, with the config's default."""
    import synth_scenes.generate as generate

    seen = []
    monkeypatch.setattr(generate, "generate_dataset", lambda cfg: seen.append(cfg) or cfg.out)
    base = ["generate", "--family", "corridor", "--frames", "2"]
    assert main([*base, "--split", "train", "--out", str(tmp_path / "a")]) == 0
    assert main([*base, "--split", "test", "--seed", "1", "--out", str(tmp_path / "b")]) == 0
    assert main([*base, "--split", "test", "--seed", "1", "--scene-seed", "4", "--out", str(tmp_path / "c")]) == 0
    train, test, other = (cfg.scene_config() for cfg in seen)
    assert test == train and other.seed == 4 and other != train
    monkeypatch.setenv("COLUMNS", "1000")
    capsys.readouterr()
    assert main(["generate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--seed seeds only the pose sampling" in text
    assert f"keep the training set's for its test and OOD sets (default: {generate.DEFAULT_SCENE_SEED})" in text
