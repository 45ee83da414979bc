"""reloc/augment.py: the training-time pipeline (METHOD.md §6) is seeded, shaped and in range."""

import numpy as np
import pytest
import torch

from reloc.augment import augment_batch


def _images(n=4, h=40, w=56):
    return np.random.default_rng(0).integers(0, 256, (n, h, w, 3), dtype=np.uint8)


def test_same_generator_same_batch_different_generator_different():
    imgs = _images()
    a = augment_batch(imgs, 32, 36, torch.device("cpu"), torch.Generator().manual_seed(1))
    b = augment_batch(imgs, 32, 36, torch.device("cpu"), torch.Generator().manual_seed(1))
    c = augment_batch(imgs, 32, 36, torch.device("cpu"), torch.Generator().manual_seed(2))
    assert a.shape == (4, 3, 32, 32) and a.dtype == torch.float32
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.min()) >= 0.0 and float(a.max()) <= 1.0


def test_float_input_and_shape_errors():
    x = torch.rand(2, 3, 36, 36, generator=torch.Generator().manual_seed(0))
    assert augment_batch(x, 32, 36, torch.device("cpu"), torch.Generator().manual_seed(0)).shape == (2, 3, 32, 32)
    with pytest.raises(ValueError, match=r"uint8 images must have shape \(B, H, W, 3\)"):
        augment_batch(np.zeros((2, 3, 8, 8), np.uint8), 8, 8, torch.device("cpu"), torch.Generator())
