"""The real-data benchmark (reloc/benchmark/real.py) on two tiny 7-Scenes scenes generated in the test."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch

from reloc.benchmark import real
from reloc.benchmark.real import RealBenchmarkConfig, cell_path, main, run_cell
from reloc.cli import main as cli
from reloc.geometry import make_pose, so3_exp
from reloc.io import to_jsonable
from reloc.registry import get_method

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


def write_scene(root, scene, seed):
    """<root>/<scene>/{TrainSplit,TestSplit}.txt + seq-01 (train, 10 frames) and seq-02 (test, 6 frames)."""
    (root / scene).mkdir(parents=True)
    (root / scene / "TrainSplit.txt").write_text("sequence1\n")
    (root / scene / "TestSplit.txt").write_text("sequence2\n")
    g = torch.Generator().manual_seed(seed)
    for seq, n in (("seq-01", 10), ("seq-02", 6)):
        u = torch.rand(n, 3, generator=g, dtype=torch.float64)
        T = make_pose(so3_exp(0.5 * (u - 0.5)), u).numpy()
        (root / scene / seq).mkdir()
        yy, xx = np.mgrid[0:24, 0:32] / 32
        for i, pose in enumerate(T):
            a, b, c = pose[:3, 3]
            rgb = np.stack([np.sin(2 * math.pi * (xx + a)), np.sin(2 * math.pi * (yy + b)), np.cos(6 * c * xx)], -1)
            img = ((0.5 + 0.4 * rgb) * 255).astype(np.uint8)
            cv2.imwrite(str(root / scene / seq / f"frame-{i:06d}.color.png"), img)
            np.savetxt(root / scene / seq / f"frame-{i:06d}.pose.txt", pose)


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("7scenes")
    write_scene(root, "chess", 0)
    write_scene(root, "fire", 1)
    return root


def config(root, out, **kw):
    base = dict(
        kind="7scenes",
        root=str(root),
        scenes=("chess", "fire"),
        out=str(out),
        seeds=(0, 1),
        methods=("cvae", "hrapr", "cvae+hrapr"),
        preset="tiny",
        iterations=5,
        samples=4,
        method_options={"cvae": {"n": 4, "m": 4}},
    )
    return RealBenchmarkConfig(**{**base, **kw})


def test_cells_merge_and_resume(tmp_path, root, monkeypatch):
    cfg = config(root, tmp_path / "bench")
    out = main(cfg)
    for scene in cfg.scenes:
        for seed in cfg.seeds:
            cell = json.loads(cell_path(out, scene, seed).read_text())
            assert cell["n_train"] == 10 and cell["n_test"] == 6 and set(cell["methods"]) == set(cfg.methods)
            m = cell["methods"]["cvae"]
            assert m["numbing_threshold_m"] == 0.5  # the 7-Scenes default
            assert "auroc_ood" not in m and m["error_rule"] == "closest_10%_of_4_samples"
            assert cell["methods"]["hrapr"]["error_rule"] == "point"
    results = json.loads((out / "results.json").read_text())
    avg = results["summary"]["average"]["cvae"]["median_translation_m"]
    per_seed = [np.mean([results["cells"][2 * k + s]["methods"]["cvae"]["median_translation_m"] for k in range(2)])
                for s in range(2)]  # fmt: skip
    assert avg["values"] == pytest.approx(per_seed)  # averaged over scenes within a seed, then over seeds
    tables = (out / "tables.md").read_text()
    assert "### chess (10 train / 6 test frames, 2 seeds" in tables and "### Average over scenes" in tables
    assert " ± " in tables and "err < 0.5 m" in tables
    # a rerun with the same configuration runs no cell; another configuration runs them all again
    monkeypatch.setattr(real, "run_cell", lambda *a, **k: pytest.fail("a finished cell was run again"))
    assert main(cfg) == out and json.loads((out / "results.json").read_text())["cells"] == results["cells"]
    calls = []
    monkeypatch.setattr(real, "run_cell", lambda c, s, seed, splits=None: calls.append((s, seed)) or {})
    with pytest.raises(FileNotFoundError, match="missing"):
        main(cfg.replace(iterations=6))
    assert calls == [("chess", 0), ("chess", 1), ("fire", 0), ("fire", 1)]


def test_same_seed_same_numbers(tmp_path, root):
    cfg = config(root, tmp_path / "b", scenes=("fire",), seeds=(3,), methods=("cvae",))
    a, b = run_cell(cfg, "fire", 3), run_cell(cfg, "fire", 3)
    assert json.dumps(to_jsonable(a["methods"])) == json.dumps(to_jsonable(b["methods"]))  # NaN -> null


def test_config_validation(root):
    with pytest.raises(ValueError, match="fitted on OOD axes"):
        config(root, "x", methods=("cvae", "cvae+hrapr-learned"))
    with pytest.raises(ValueError, match="unknown option"):
        config(root, "x", method_options={"hrapr": {"radius_m": 1}})
    with pytest.raises(ValueError, match="scenes must not repeat"):
        config(root, "x", scenes=("chess", "chess"))
    with pytest.raises(ValueError, match="single folder name"):
        config(root, "x", scenes=("../chess",))
    with pytest.raises(ValueError, match="unknown dataset kind"):
        config(root, "x", kind="kitti")
    cfg = config(root, "x", kind="cambridge", scenes=("chess",))
    assert cfg.options_for("hrapr")["radius"] == 1.5 and cfg.threshold_m == 5.0
    assert (
        config(root, "x", kind="ceiling").kind == "vapor_ceiling"
        and config(root, "x", kind="ceiling").threshold_m is None
    )


def test_default_methods_and_options_come_from_the_method_classes(root, new_method):
    cfg = RealBenchmarkConfig(kind="7scenes", root=str(root), scenes=("chess",))
    assert "cvae+hrapr-learned" not in cfg.methods and "cvae-ensemble" not in cfg.methods  # OOD labels, costly
    assert "hrapr" not in cfg.method_options and cfg.options_for("hrapr")["radius"] == 0.2  # the kind's radius
    assert cfg.method_options["cvae"] == get_method("cvae").benchmark_options
    new_method()
    cfg = RealBenchmarkConfig(kind="7scenes", root=str(root), scenes=("chess",))
    assert cfg.methods[-1] == "new-baseline" and cfg.method_options["new-baseline"] == {"k": 3}
    new_method(needs_ood_labels=True)
    assert "new-baseline" not in RealBenchmarkConfig(kind="7scenes", root=str(root), scenes=("chess",)).methods
    with pytest.raises(ValueError, match="'new-baseline' is fitted on OOD axes"):
        RealBenchmarkConfig(kind="7scenes", root=str(root), scenes=("chess",), methods=("new-baseline",))


def test_cli_real_mode(tmp_path, root, capsys):
    argv = ["benchmark", "--dataset", "7scenes", "--root", str(root), "--scenes", "fire", "--seeds", "0"]
    argv += ["--methods", "hrapr", "--model-preset", "tiny", "--iterations", "3", "--samples", "2"]
    argv += ["--max-train-frames", "6", "--out", str(tmp_path / "b")]
    assert cli(argv) == 0
    assert "### fire (6 train / 6 test frames, 1 seeds" in capsys.readouterr().out
    assert cli([*argv, "--quick"]) == 2
    assert "--quick: only for the synthetic benchmark" in capsys.readouterr().err
    assert cli(["benchmark", "--scenes", "chess"]) == 2
    assert "--scenes: only with --dataset KIND" in capsys.readouterr().err
