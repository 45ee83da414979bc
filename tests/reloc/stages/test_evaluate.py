"""``reloc evaluate`` end to end on fake datasets (the synth_scenes loader is replaced)."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from reloc.cli import build_parser
from reloc.commands import evaluate
from reloc.commands.evaluate import EvaluateConfig, main, ood_labels
from reloc.geometry import make_pose, so3_exp

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


def _fake_dataset(n, seed, split="test", level=0.0, noise=False):
    u = torch.rand(n, 3, generator=torch.Generator().manual_seed(seed))
    yy, xx = torch.meshgrid(torch.linspace(0, 1, 32), torch.linspace(0, 1, 32), indexing="ij")
    a, b, c = (u[:, i, None, None] for i in range(3))
    img = torch.stack(
        [
            0.5 + 0.4 * torch.sin(2 * math.pi * (xx + a)),
            0.5 + 0.4 * torch.sin(2 * math.pi * (yy + b)),
            0.5 + 0.4 * torch.cos(2 * math.pi * (xx + yy) * (0.5 + c)),
        ],
        dim=-1,
    )
    if noise:
        img = torch.rand(img.shape, generator=torch.Generator().manual_seed(seed + 1))
    poses = make_pose(so3_exp(torch.stack([0.3 * u[:, 1], 0.3 * u[:, 2], u[:, 0]], -1)), u.clone())
    meta = {
        "name": np.array([f"images/{i:06d}.png" for i in range(n)]),
        "split": np.array([split] * n),
        "ood_family": np.array(["noise" if noise else "none"] * n),
        "level": np.full(n, level),
        "distance_m": np.zeros(n),
        "distance_deg": np.zeros(n),
    }
    return SimpleNamespace(
        images=(img * 255).round().to(torch.uint8).numpy(), world_from_cam=poses.double().numpy(), meta=meta
    )


DATASETS = {
    "train": _fake_dataset(40, 0, split="train"),
    "test": _fake_dataset(12, 1),
    "ood": _fake_dataset(10, 2, split="ood", level=1.0, noise=True),
}


@pytest.fixture
def fake_loader(monkeypatch):
    def load(path):
        key = str(path).rstrip("/").split("/")[-1]
        if key not in DATASETS:
            raise FileNotFoundError(f"dataset directory not found: {path}")
        return DATASETS[key]

    monkeypatch.setattr(evaluate, "load_scene", load)
    monkeypatch.setattr("reloc.train.set_threads", lambda n=None: None)  # keep the test's single thread


def _cfg(tmp_path, **kw):
    base = dict(
        data=(str(tmp_path / "test"), str(tmp_path / "ood")),
        out=str(tmp_path / "out"),
        train=str(tmp_path / "train"),
        preset="tiny",
        iterations=20,
        samples=8,
        n=8,
        m=8,
        method_options={"rvl": {"train_masks": 2}},
        pooled=True,
        figures=False,
        progress=False,
        device="cpu",
    )
    base.update(kw)
    return EvaluateConfig(**base)


def test_ood_labels():
    meta = {"split": np.array(["test", "ood", "ood"]), "level": np.array([0.0, 0.0, 2.0])}
    assert ood_labels(meta).tolist() == [False, False, True]


def test_trains_predicts_and_reports_then_reloads(fake_loader, tmp_path):
    out = main(_cfg(tmp_path))
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["methods"]) == {"cvae", "bpn", "rvl", "hrapr"}
    for name, block in metrics["methods"].items():
        assert set(block["scenes"]) == {"test", "ood", "pooled"}
        pooled = block["scenes"]["pooled"]
        assert pooled["n"] == 22 and pooled["n_ood"] == 10 and 0.0 <= pooled["auroc_ood"] <= 1.0
        assert "auroc_ood" not in block["scenes"]["test"]  # one kind only: undefined
        rule = block["scenes"]["test"]["error_rule"]
        assert rule == ("point" if name == "hrapr" else "closest_10%_of_8_samples")
        assert (out / "checkpoints" / f"{name}.pt").is_file()
        saved = np.load(out / "predictions" / name / "test.npz")
        assert saved["point"].shape == (12, 4, 4) and saved["uncertainty"].shape == (12,)
        assert ("samples" in saved.files) == (name != "hrapr")
    assert (out / "table.md").is_file() and (out / "per_image" / "bpn" / "pooled.csv").is_file()
    timings = json.loads((out / "timings.json").read_text())
    assert all(t["predict_ms_per_image"]["test"] > 0 and t["train_seconds"] > 0 for t in timings.values())

    # second run: the checkpoints are loaded, no training set needed, same numbers
    again = main(_cfg(tmp_path, train=None, checkpoints=str(out / "checkpoints"), out=str(tmp_path / "out2")))
    metrics2 = json.loads((again / "metrics.json").read_text())
    assert metrics2 == metrics
    assert all(t["train_seconds"] is None for t in json.loads((again / "timings.json").read_text()).values())


def test_command_line(fake_loader, tmp_path, capsys):
    args = build_parser().parse_args(
        [
            "evaluate",
            "--data",
            str(tmp_path / "test"),
            "--methods",
            "hrapr",
            "bpn",
            "--train",
            str(tmp_path / "train"),
            "--preset",
            "tiny",
            "--iterations",
            "10",
            "--samples",
            "4",
            "--radius",
            "0.5",
            "--out",
            str(tmp_path / "cli"),
            "--no-figures",
            "--no-progress",
            "--device",
            "cpu",
        ]
    )
    assert evaluate.run(args) == 0
    assert "hrapr" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert set(metrics["methods"]) == {"hrapr", "bpn"}
    from reloc.methods import load_method

    assert load_method(tmp_path / "cli" / "checkpoints" / "hrapr.pt").radius == 0.5


def test_bad_arguments(fake_loader, tmp_path):
    with pytest.raises(ValueError, match=r"unknown uncertainty method 'posenet'.*known methods"):
        _cfg(tmp_path, methods=("posenet",))
    with pytest.raises(ValueError, match="--train TRAIN_DIR"):
        _cfg(tmp_path, train=None)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        main(_cfg(tmp_path, train=None, checkpoints=str(tmp_path / "none"), methods=("bpn",)))
    with pytest.raises(FileNotFoundError, match="dataset directory not found"):
        main(_cfg(tmp_path, data=(str(tmp_path / "missing"),), methods=("hrapr",)))
