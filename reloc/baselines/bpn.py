"""Bayesian PoseNet (Kendall & Cipolla, ICRA 2016) on the shared regressor (METHOD.md §7).

Dropout (rate ``ModelConfig.dropout``, 0.1 by default in :mod:`reloc.methods`) follows every
hidden layer of the pose MLP, in training and at test time; T = 100 stochastic passes with
independent masks give a cloud of poses whose mean is the prediction and whose spread is the
uncertainty (:func:`reloc.baselines.passes.pass_uncertainty`: NLL of the mean under a Gaussian
fitted in se(3), or a variance). The backbone feature is computed once per image and only the
MLP is repeated, batched as (B * T) rows, so 100 passes cost about one backbone pass.

Dropout sits in the MLP only, not in the backbone [ours]: with the frozen random backbone of the
``cpu`` preset the MLP is the only trained part; with a fine-tuned backbone the paper's baselines
share its setup, and the MLP head is where PoseNet's dropout sits (before the regressor).
"""

from __future__ import annotations

from typing import Any

import torch

from reloc.baselines.passes import pass_uncertainty
from reloc.baselines.regressor import PoseRegressor
from reloc.config import ModelConfig

__all__ = ["BayesianPoseNet"]


class BayesianPoseNet(PoseRegressor):
    kind = "bpn"

    def __init__(self, config: ModelConfig | None = None) -> None:
        config = config or ModelConfig(dropout=0.1)
        if config.dropout <= 0:
            raise ValueError(
                f"Bayesian PoseNet needs dropout > 0 (ModelConfig.dropout, e.g. 0.1); got {config.dropout}"
            )
        super().__init__(config)

    @torch.no_grad()
    def predict_with_uncertainty(
        self,
        images: Any = None,
        passes: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        uncertainty: str = "nll",
        ridge: float = 1e-6,
    ):
        """-> (mean pose (B, 4, 4), uncertainty (B,), passes (B, T, 4, 4))."""
        samples = self.sample_passes(images, passes, features=features, generator=generator)
        u, mean = pass_uncertainty(samples, uncertainty, ridge)
        return mean, u, samples
