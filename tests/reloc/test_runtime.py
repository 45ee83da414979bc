"""reloc/runtime.py: device choice with clear errors, deliberate thread counts, feature extraction."""

import pytest
import torch

from reloc import CVAE, get_preset
from reloc.runtime import available_devices, extract_features, num_threads, pick_device, set_threads


def test_pick_device():
    assert pick_device("cpu") == torch.device("cpu")
    assert pick_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert "cpu" in available_devices()
    with pytest.raises(ValueError, match=r"device 'cuda:7' is not available here; available: cpu"):
        if torch.cuda.device_count() > 7:  # pragma: no cover
            pytest.skip("this machine has 8 GPUs")
        pick_device("cuda:7")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        pick_device("gpu")


def test_threads(monkeypatch):
    before = torch.get_num_threads()
    try:
        assert set_threads(1) == 1 and torch.get_num_threads() == 1
        monkeypatch.setenv("CVAE_RELOC_THREADS", "2")
        assert set_threads() == 2
        monkeypatch.setenv("CVAE_RELOC_THREADS", "two")
        with pytest.raises(ValueError, match="CVAE_RELOC_THREADS must be a positive integer"):
            set_threads()
        with num_threads(1):
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_extract_features_batches_equal_one_pass_and_restore_the_mode():
    model = CVAE(get_preset("tiny").model.replace(freeze_backbone=False))
    images = torch.rand(7, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    model.train()
    feats = extract_features(model, images, batch_size=3)
    assert model.backbone.training  # restored
    model.eval()
    torch.testing.assert_close(feats, model.raw_features(images), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="batch_size must be >= 1"):
        extract_features(model, images, batch_size=0)
