"""reloc/cli.py: every subcommand is reachable, documented by its module's HELP, and versioned; the parser,
``--help``, ``--version`` and usage errors import no library module; help defaults come from the configs."""

import argparse
import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

import reloc
from reloc import __version__
from reloc.cli import COMMANDS, build_parser, main, version
from reloc.commands import _lazy

ROOT = Path(reloc.__file__).resolve().parent.parent
CLI_LAYER = ("reloc.cli", "reloc.__main__", "reloc.commands")


def test_every_command_has_help_from_its_module(capsys):
    parser = build_parser()
    for name, module in COMMANDS.items():
        with pytest.raises(SystemExit) as info:
            parser.parse_args([name, "--help"])
        assert info.value.code == 0
        assert module.HELP.split(" (")[0] in capsys.readouterr().out.replace("\n", " ")


def test_version_and_no_command(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"cvae-reloc {__version__}"
    assert version() == __version__  # the CLI's quick lookup agrees with importlib.metadata (reloc.version)
    assert main([]) == 2
    assert "usage: reloc" in capsys.readouterr().out


@pytest.mark.parametrize("cwd", [ROOT, None], ids=["repo root", "elsewhere"])
def test_python_dash_m_reloc(cwd, tmp_path):
    run = [sys.executable, "-m", "reloc"]
    r = subprocess.run([*run, "--version"], capture_output=True, text=True, timeout=300, cwd=cwd or tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == f"cvae-reloc {__version__}"
    r = subprocess.run(run, capture_output=True, text=True, timeout=300, cwd=cwd or tmp_path)
    assert r.returncode == 2 and r.stdout.startswith("usage: reloc")  # no command: the usage (README)


_PROBE = """
import contextlib, io, json, sys
import reloc.cli
def run(*argv):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            reloc.cli.main(list(argv))
        except SystemExit as e:
            return e.code
codes = [run("--help"), run("--version"), run("train", "--bogus"), run("score", "--n", "x")]
parser = reloc.cli.build_parser()  # every subcommand configured
usages = [p.format_usage() for p in parser._subparsers._group_actions[0].choices.values()]
parser.format_help()
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "numpy", "trimesh", "synth_scenes", "reloc"))
print(json.dumps({"codes": codes, "torch": "torch" in sys.modules, "loaded": loaded}))
"""


def test_help_version_and_usage_errors_import_neither_torch_nor_the_library():
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["codes"] == [0, 0, 2, 2]
    assert out["torch"] is False
    light = {"reloc", "reloc.registry"}  # reloc.registry imports nothing (reloc/__init__ wraps its lookups)
    assert [m for m in out["loaded"] if m not in light and not m.startswith(CLI_LAYER)] == []


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_the_cli_layer_is_a_leaf_so_its_deferred_imports_hide_no_cycle():
    """The commands import their stages in ``run`` (reloc.commands._lazy.load); nothing of the library
    imports the CLI layer, so those deferred imports cannot close an import cycle."""
    offenders = {}
    for package in ("reloc", "synth_scenes", "envs"):
        for path in sorted((ROOT / package).rglob("*.py")):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            if module.startswith(CLI_LAYER) or module in ("synth_scenes.cli", "synth_scenes.__main__"):
                continue
            bad = {n for n in _imports(path) if n.startswith(CLI_LAYER) or n.startswith("synth_scenes.cli")}
            if bad:
                offenders[module] = sorted(bad)
    assert not offenders


def test_dataset_arguments_match_the_library():
    """The CLI's torch-free twin of reloc.datasets.spec.add_dataset_arguments adds the same options."""
    from reloc.datasets.spec import add_dataset_arguments

    ours, theirs = argparse.ArgumentParser(formatter_class=_lazy.HelpFormatter), argparse.ArgumentParser()
    _lazy.add_dataset_arguments(ours)
    add_dataset_arguments(theirs)

    def described(parser):
        group = parser._action_groups[-1]
        fmt = parser._get_formatter()
        return group.title, [
            (a.option_strings, a.dest, a.nargs, a.metavar, a.default, list(a.choices or ()), fmt._expand_help(a))
            for a in group._group_actions
        ]

    assert described(ours) == described(theirs)


def _default(cls, name):
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def _help(capsys, *argv):
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_help_defaults_and_names_come_from_the_library(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # no wrapping (it would break names at their hyphens)
    from reloc.benchmark.config import BenchmarkConfig
    from reloc.benchmark.real import RealBenchmarkConfig
    from reloc.config import PRESETS
    from reloc.methods import METHODS
    from reloc.stages.score import ScoreConfig
    from reloc.stages.train import TrainStageConfig

    text = _help(capsys, "benchmark")  # the known drift: the help said 64 where the config says 128
    full, quick = BenchmarkConfig.named("full"), BenchmarkConfig.named("quick")
    assert f"render / model input size in px (default: {full.image_size}; --preset quick: {quick.image_size};" in text
    assert (
        f"--seeds SEEDS [SEEDS ...] training seeds, one cell each (default: {' '.join(map(str, full.seeds))};" in text
    )
    assert f"with --dataset: {_default(RealBenchmarkConfig, 'out')})" in text
    text = _help(capsys, "train")
    assert f"(default: {_default(TrainStageConfig, 'preset')}; known: {', '.join(PRESETS)})" in text
    assert f"(default: {_default(TrainStageConfig, 'out')})" in text
    trainable = [n for n, c in METHODS.items() if not c.components]
    assert f"registered method to train: {', '.join(trainable)} (default: cvae)" in text
    text = _help(capsys, "score")
    assert f"(N) (default: {_default(ScoreConfig, 'n')})" in text
    assert f"(default: {_default(ScoreConfig, 'batch_size')})" in text
    assert f"known: {', '.join(METHODS)}" in _help(capsys, "evaluate")
    for name in COMMANDS:  # every lazy default and name list renders
        assert "default" in _help(capsys, name)


def test_lazy_choices_are_argparse_choices(capsys):
    with pytest.raises(SystemExit) as info:
        main(["benchmark", "--benchmark-preset", "nope"])
    assert info.value.code == 2
    assert (
        "argument --benchmark-preset: invalid choice: 'nope' (choose from 'full', 'quick')" in capsys.readouterr().err
    )
    assert main(["benchmark", "--preset", "full"]) == 2  # renamed: a model preset everywhere else
    assert "--preset is now --benchmark-preset NAME" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["ablation", "--group", "nope", "--out", "x"])
    assert "argument --group: invalid choice: 'nope'" in capsys.readouterr().err


def test_options_not_given_leave_the_config_defaults(monkeypatch, tmp_path, capsys):
    import reloc.stages.score as score_stage
    import reloc.stages.train as train_stage

    seen = []
    monkeypatch.setattr(train_stage, "main", lambda cfg: seen.append(cfg) or tmp_path / "m.pt")
    monkeypatch.setattr(score_stage, "main", lambda cfg: seen.append(cfg) or tmp_path)
    data, ckpt, out = tmp_path / "data", tmp_path / "c.pt", str(tmp_path / "out")
    data.mkdir()
    ckpt.write_bytes(b"")
    assert main(["train", "--data", str(data)]) == 0
    assert main(["score", "--checkpoint", str(ckpt), "--data", str(data), "--out", out, "--m", "7"]) == 0
    assert seen == [
        train_stage.TrainStageConfig(data=str(data)),
        score_stage.ScoreConfig(checkpoint=str(ckpt), data=str(data), out=out, m=7),
    ]

    from reloc.benchmark.config import BenchmarkConfig
    from reloc.benchmark.executors import LocalExecutor
    from reloc.commands import benchmark

    args = build_parser().parse_args(["benchmark"])
    assert benchmark.config_from_args(args) == BenchmarkConfig.named("full")
    assert isinstance(benchmark.executor_from_args(args), LocalExecutor)
    args = build_parser().parse_args(["benchmark", "--quick", "--ood-families", "yaw", "blur"])
    assert benchmark.config_from_args(args) == BenchmarkConfig.named("quick").replace(ood_families=("yaw", "blur"))
    args = build_parser().parse_args(["benchmark", "--dataset", "7scenes", "--root", "r", "--scenes", "chess"])
    from reloc.benchmark.real import RealBenchmarkConfig

    assert benchmark.real_config_from_args(args) == RealBenchmarkConfig(kind="7scenes", root="r", scenes=("chess",))
