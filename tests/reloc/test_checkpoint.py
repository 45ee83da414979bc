import pytest
import torch

from reloc import CVAE, CheckpointError, ModelConfig, load_checkpoint
from reloc.checkpoint import FORMAT_VERSION, read_checkpoint

TINY = ModelConfig(
    backbone="small_cnn",
    freeze_backbone=True,
    image_size=32,
    resize_shorter=32,
    hidden_dim=32,
    num_layers=3,
    skip_layer=2,
)


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    m = CVAE(TINY)
    poses = torch.eye(4).repeat(8, 1, 1)
    poses[:, 0, 3] = torch.arange(8.0)
    m.fit_data_stats(poses, torch.randn(8, m.feature_dim))
    path = m.save(tmp_path / "m.pt", meta={"note": "x", "tensorish": torch.tensor(1.0).item()})
    return m, path


def test_round_trip_identical_outputs(saved):
    m, path = saved
    m2 = load_checkpoint(path)
    x = torch.rand(3, 3, 32, 32)
    g = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    m.eval()
    assert torch.equal(m.epistemic_score(x, 4, 4, generator=g()), m2.epistemic_score(x, 4, 4, generator=g()))
    assert torch.equal(m.normalizer.scale, m2.normalizer.scale)
    assert read_checkpoint(path)["meta"]["note"] == "x"


def test_frozen_random_backbone_is_not_stored(saved):
    _, path = saved
    blob = read_checkpoint(path)
    assert not blob["backbone_stored"]
    assert not any(k.startswith("backbone.") for k in blob["state_dict"])
    assert blob["format_version"] == FORMAT_VERSION


def test_corrupt_wrong_and_missing_files(tmp_path, saved):
    _, path = saved
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="bad.pt"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a cvae-reloc checkpoint"):
        load_checkpoint(other)
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_checkpoint(tmp_path / "nope.pt")
    blob = read_checkpoint(path)
    blob["format_version"] = FORMAT_VERSION + 1
    newer = tmp_path / "newer.pt"
    torch.save(blob, newer)
    with pytest.raises(CheckpointError, match="format version"):
        load_checkpoint(newer)


def test_changed_backbone_seed_is_detected(tmp_path, saved):
    _, path = saved
    blob = read_checkpoint(path)
    blob["model_config"]["backbone_seed"] = 1
    p = tmp_path / "seed.pt"
    torch.save(blob, p)
    with pytest.raises(CheckpointError, match="rebuilt backbone"):
        load_checkpoint(p)


def test_no_half_written_file_on_failure(tmp_path, monkeypatch):
    m = CVAE(TINY)
    target = tmp_path / "m.pt"

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        m.save(target)
    assert list(tmp_path.iterdir()) == []
