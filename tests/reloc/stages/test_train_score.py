"""reloc train -> reloc score -> reloc evaluate-predictions on a tiny rendered dataset."""

import json

import numpy as np
import pytest

from reloc.cli import main as cli


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset

    root = tmp_path_factory.mktemp("data")
    try:
        train = generate_dataset(
            GenerateConfig(
                family="corridor", split="train", frames=48, size=32, seed=0, out=root / "train", progress=False
            )
        )
        ood = generate_dataset(
            GenerateConfig(
                family="corridor",
                split="ood",
                ood="yaw",
                levels=(0.0, 1.0),
                frames=6,
                size=32,
                seed=1,
                out=root / "yaw",
                progress=False,
            )
        )
    except RenderingUnavailable as e:  # pragma: no cover
        pytest.skip(str(e))
    return train, ood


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


def test_bad_arguments_give_clear_errors(tmp_path, capsys):
    assert cli(["train", "--data", str(tmp_path / "missing"), "--preset", "tiny"]) == 2
    assert cli(["train", "--data", str(tmp_path), "--preset", "nope"]) == 2
