"""The score estimator's spread and cost against N = M (docs/method.md §5: "report the estimator's variance").

On a trained CVAE checkpoint and a set of images: the epistemic score with N = M in ``levels``, repeated
with ``repeats`` generator seeds; per level the median standard deviation across seeds, the Spearman
correlation with a reference (mean of 3 runs at N = M = 100), between two runs, and ms per image.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reloc.checkpoint import load_checkpoint
from reloc.metrics import spearman

__all__ = ["estimator_study"]


@torch.no_grad()
def estimator_study(
    checkpoint: str | Path, images: np.ndarray, levels=(8, 16, 32, 100), repeats: int = 5
) -> list[dict[str, Any]]:
    """-> one dict per N = M level (see the module docstring). ``images``: what ``model.features`` takes
    (uint8 (B, H, W, 3)); ``levels``: N = M values >= 1; ``repeats`` >= 2 seeds per level."""
    levels = tuple(levels)
    if not levels or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in levels):
        raise ValueError(f"levels must be integers N = M >= 1, got {list(levels)!r}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 2:
        raise ValueError(f"repeats must be an integer >= 2 (the spread across seeds), got {repeats!r}")
    model = load_checkpoint(checkpoint)
    if model.kind != "cvae":
        raise ValueError(f"{checkpoint} holds a {model.kind!r} model; the estimator study needs a CVAE")
    feats = model.features(images)
    ref = torch.stack(
        [
            model.epistemic_score(features=feats, n=100, m=100, generator=torch.Generator().manual_seed(100 + r))
            for r in range(3)
        ]
    ).mean(0)
    out = []
    for nm in levels:
        t = time.perf_counter()
        runs = torch.stack(
            [
                model.epistemic_score(features=feats, n=nm, m=nm, generator=torch.Generator().manual_seed(r))
                for r in range(repeats)
            ]
        )
        dt = (time.perf_counter() - t) / (repeats * len(images))
        out.append(
            {
                "N=M": nm,
                "ms_per_image": 1000 * dt,
                "sd_across_seeds": float(runs.std(0).median()),
                "spearman_vs_N=M=100": spearman(runs.mean(0), ref),
                "spearman_between_two_runs": spearman(runs[0], runs[1]),
            }
        )
    return out
