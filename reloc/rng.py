"""Random draws from explicit ``torch.Generator`` objects (one source of randomness, passed down).

Every random draw of the package goes through :func:`randn` / :func:`rand`: ``generator`` is

* ``None``: torch's global generator;
* one ``torch.Generator`` (on any device): the draws are made on the generator's device and moved to
  ``like``'s device, so a CPU generator gives the same numbers whatever the model's device;
* a sequence of B generators, one per row of a batch (``shape[0] == B``): row b is drawn from
  generator b exactly as a batch of one would draw it. A batched vector environment uses this so that
  its per-environment numbers equal those of separate environments with the same seeds.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["Generators", "randn", "rand", "slice_generators", "num_generators"]

Generators = torch.Generator | Sequence[torch.Generator] | None


def _draw(fn, shape: tuple[int, ...], like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    if generator is None:
        return fn(shape, dtype=like.dtype, device=like.device)
    return fn(shape, dtype=like.dtype, device=generator.device, generator=generator).to(like.device)


def _per_row(fn, shape: tuple[int, ...], like: torch.Tensor, generator: Generators) -> torch.Tensor:
    if generator is None or isinstance(generator, torch.Generator):
        return _draw(fn, shape, like, generator)
    gens = list(generator)
    if not shape or shape[0] != len(gens):
        raise ValueError(f"{len(gens)} generators for a draw of shape {tuple(shape)}: need one per row")
    return torch.stack([_draw(fn, (1, *shape[1:]), like, g)[0] for g in gens])


def randn(shape: tuple[int, ...], *, like: torch.Tensor, generator: Generators) -> torch.Tensor:
    """Standard normal draws of ``shape`` with the dtype/device of ``like``."""
    return _per_row(torch.randn, tuple(shape), like, generator)


def rand(shape: tuple[int, ...], *, like: torch.Tensor, generator: Generators) -> torch.Tensor:
    """Uniform [0, 1) draws of ``shape`` with the dtype/device of ``like``."""
    return _per_row(torch.rand, tuple(shape), like, generator)


def slice_generators(generator: Generators, start: int, stop: int) -> Generators:
    """The generators of rows ``start:stop`` (a single generator or None passes through)."""
    if generator is None or isinstance(generator, torch.Generator):
        return generator
    return list(generator)[start:stop]


def num_generators(generator: Generators) -> int | None:
    """How many per-row generators ``generator`` holds (None for one shared generator)."""
    if generator is None or isinstance(generator, torch.Generator):
        return None
    return len(list(generator))
