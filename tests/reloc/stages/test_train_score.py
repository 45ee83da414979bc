"""reloc train -> reloc score -> reloc evaluate-predictions on a tiny rendered dataset."""

import json

import numpy as np
import pytest

from reloc.cli import main as cli


@pytest.fixture(scope="module")
def datasets(tiny_data):
    return tiny_data["train"], tiny_data["yaw"]


def test_train_score_evaluate(tmp_path, datasets):
    train, ood = datasets
    ckpt = tmp_path / "m.pt"
    assert (
        cli(
            [
                "train",
                "--data",
                str(train),
                "--preset",
                "tiny",
                "--iterations",
                "30",
                "--out",
                str(ckpt),
                "--no-progress",
            ]
        )
        == 0
    )
    assert ckpt.exists() and ckpt.with_suffix(".history.json").exists()
    scores = tmp_path / "scores"
    assert (
        cli(["score", "--checkpoint", str(ckpt), "--data", str(ood), "--n", "4", "--m", "4", "--out", str(scores)]) == 0
    )
    data = np.load(scores / "samples.npz")
    assert data["samples"].shape == (12, 4, 4, 4)
    assert np.isfinite(data["epistemic_score"]).all()
    out = tmp_path / "eval"
    assert (
        cli(
            [
                "evaluate-predictions",
                "--predictions",
                str(scores / "predictions.txt"),
                "--ground-truth",
                str(scores / "ground_truth.txt"),
                "--uncertainty",
                str(scores / "uncertainty.txt"),
                "--no-figures",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    text = json.dumps(metrics)
    for key in ("median_translation_m", "spearman_translation", "spearman_rotation"):
        assert key in text


def test_train_is_reproducible(tmp_path, datasets):
    import torch

    from reloc import load_checkpoint

    train, _ = datasets
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    for p in (a, b):
        cli(
            [
                "train",
                "--data",
                str(train),
                "--preset",
                "tiny",
                "--iterations",
                "10",
                "--seed",
                "3",
                "--out",
                str(p),
                "--no-progress",
            ]
        )
    sa, sb = load_checkpoint(a).state_dict(), load_checkpoint(b).state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_any_registered_method_trains_and_scores(tmp_path, datasets):
    train, ood = datasets
    ckpt = tmp_path / "bpn.pt"
    argv = [
        "train",
        "--data",
        str(train),
        "--method",
        "bpn",
        "--preset",
        "tiny",
        "--iterations",
        "10",
        "--option",
        "passes=5",
        "--out",
        str(ckpt),
        "--no-progress",
    ]
    assert cli(argv) == 0
    assert cli(["score", "--checkpoint", str(ckpt), "--data", str(ood), "--out", str(tmp_path / "s")]) == 0
    data = np.load(tmp_path / "s" / "samples.npz")
    assert data["samples"].shape == (12, 5, 4, 4) and np.isfinite(data["uncertainty"]).all()
