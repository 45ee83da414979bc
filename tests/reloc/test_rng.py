"""reloc/rng.py: one generator, or one per row, drawing exactly what a batch of one would draw."""

import pytest
import torch

from reloc.rng import num_generators, rand, randn, slice_generators


def test_per_row_generators_equal_separate_batches_of_one():
    like = torch.zeros(1)
    gens = [torch.Generator().manual_seed(s) for s in (3, 4, 5)]
    batched = randn((3, 7, 2), like=like, generator=gens)
    singles = [randn((1, 7, 2), like=like, generator=torch.Generator().manual_seed(s))[0] for s in (3, 4, 5)]
    assert torch.equal(batched, torch.stack(singles))
    u = rand((3, 4), like=like, generator=[torch.Generator().manual_seed(s) for s in (3, 4, 5)])
    assert torch.equal(u[1], rand((1, 4), like=like, generator=torch.Generator().manual_seed(4))[0])


def test_one_generator_is_reproducible_and_dtype_follows_like():
    a = randn((4,), like=torch.zeros(1, dtype=torch.float64), generator=torch.Generator().manual_seed(0))
    b = randn((4,), like=torch.zeros(1, dtype=torch.float64), generator=torch.Generator().manual_seed(0))
    assert a.dtype == torch.float64 and torch.equal(a, b)


def test_slicing_and_errors():
    gens = [torch.Generator() for _ in range(4)]
    assert slice_generators(gens, 1, 3) == gens[1:3] and num_generators(gens) == 4
    g = torch.Generator()
    assert slice_generators(g, 1, 3) is g and num_generators(g) is None and slice_generators(None, 0, 1) is None
    with pytest.raises(ValueError, match="2 generators for a draw of shape \\(3, 2\\): need one per row"):
        randn((3, 2), like=torch.zeros(1), generator=gens[:2])
