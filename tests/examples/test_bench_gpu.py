"""examples/bench_gpu.py: the prepared accelerator benchmark runs every part as a CPU dry run, records the
GL renderer, keeps each part's result on disk, skips what the budget cannot fit and fails cleanly.

On a machine with CUDA the same script runs with ``--device cuda``; here its code paths run on the CPU
with tiny sizes (``QUICK`` with fewer presets), so the figures are checked for shape and sign only.
"""

import json
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))  # bench_gpu imports bench_env from beside it, as when run as a script

import bench_gpu  # noqa: E402

SIZES = replace(bench_gpu.QUICK, train_image_size=32)


def test_dry_run_on_cpu_measures_every_part_and_names_the_gl_renderer(tmp_path):
    out = tmp_path / "gpu.json"
    res = bench_gpu.main("cpu", budget_s=600, out=str(out), sizes=SIZES)
    assert json.loads(out.read_text()) == json.loads(json.dumps(res))  # the file is the whole result
    machine = res["machine"]
    assert machine["device"] == "cpu" and machine["card"] is None
    assert machine["gl"]["renderer"] and machine["gl"]["version"]  # the context that drew the views
    parts = res["parts"]
    assert set(parts) == set(bench_gpu.PARTS) and not any("error" in p or "skipped" in p for p in parts.values())
    assert all(v > 0 for v in parts["scoring"]["backbone_images_per_s"].values())
    assert set(parts["scoring"]["score_images_per_s"]) == {"N=M=32, batch 4", "N=M=100, batch 4"}
    assert all(v > 0 for v in parts["scoring"]["score_images_per_s"].values())
    au = parts["augment"]
    assert au["batched_images_per_s"] > 0 and au["one_image_at_a_time_images_per_s"] > 0
    assert au["speedup"] == pytest.approx(au["batched_images_per_s"] / au["one_image_at_a_time_images_per_s"])
    assert "augment" in res["markdown"]
    for preset in SIZES.train_presets:
        r = parts["training"][preset]
        assert r["iterations_per_s"] > 0 and r["timed_iterations"] == SIZES.train_iterations
    assert parts["training"]["paper"]["trains_backbone"] and not parts["training"]["paper"]["cached_features"]
    assert parts["training"]["cpu"]["cached_features"]
    rows = parts["env"]["rows"]
    assert [(r["mode"], r["K"]) for r in rows] == [("single", 1)] + [("batched", k) for k in SIZES.env_ks]
    for r in rows:
        assert r["env_steps_per_s"] > 0
        assert sum(r["share"].values()) == pytest.approx(1.0, abs=1e-6)
    assert "env-steps/s" in res["markdown"] and machine["gl"]["renderer"] in res["markdown"]


def test_a_part_beyond_the_budget_is_skipped_and_the_parts_before_it_are_kept(tmp_path):
    out = tmp_path / "gpu.json"
    sizes = replace(SIZES, estimates_s=(("scoring", 1.0), ("training", 1e6), ("env", 1e6)))
    res = bench_gpu.main("cpu", budget_s=300, out=str(out), sizes=sizes, parts=("scoring", "training"))
    on_disk = json.loads(out.read_text())
    assert on_disk["parts"]["scoring"]["score_images_per_s"]
    assert "skipped" in on_disk["parts"]["training"] and "left" in on_disk["parts"]["training"]["skipped"]
    assert "not measured" in res["markdown"]


def test_a_failing_part_is_recorded_and_the_next_part_still_runs(tmp_path, monkeypatch):
    def broken(device, sizes):
        raise RuntimeError("no EGL device")

    monkeypatch.setitem(bench_gpu.PARTS, "training", broken)
    res = bench_gpu.main(
        "cpu", budget_s=300, out=str(tmp_path / "gpu.json"), sizes=SIZES, parts=("training", "scoring")
    )
    assert res["parts"]["training"] == {"error": "RuntimeError: no EGL device"}
    assert res["parts"]["scoring"]["backbone_images_per_s"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"parts": ("scoring", "nope")}, "unknown part(s) ['nope']"),
        ({"out": "gpu.txt"}, "must end in .json"),
        ({"budget_s": 0}, "the budget must be > 0 seconds"),
        ({"device": "tpu"}, "unknown device 'tpu'"),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, monkeypatch, kwargs, message):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(bench_gpu, "_machine", lambda device: pytest.fail("work started"))
    with pytest.raises(ValueError, match=re.escape(message)):
        bench_gpu.main(**{"device": "cpu", **kwargs})
    assert not list(tmp_path.iterdir())  # nothing written


def test_cli_bad_input_exits_2_with_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "bench_gpu.py"), "--device", "cpu", "--out", "gpu.txt"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "must end in .json" in proc.stderr and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
def test_cli_cuda_without_a_gpu_says_so_and_exits_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "bench_gpu.py"), "--quick"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "device 'cuda' is not available here" in proc.stderr, proc.stderr
