"""The paper's method: the CVAE's epistemic score as uncertainty (METHOD.md §5).

uncertainty = -score(x), score(x) = mean_i log p(y_hat_i | x) over N generated poses with M importance
samples each (paper: N = M = 100; smaller values for interactive use). The point estimate is the
medoid of the ``n_samples`` decoder samples (the score's own samples when ``n_samples == n``).
``aggregate="median"`` [ours]: the median instead of the mean of the samples' log-likelihoods.
"""

from __future__ import annotations

from typing import Any

from reloc.geometry import medoid_pose
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.model import CVAE
from reloc.registry import register_method

__all__ = ["CVAEMethod"]


@register_method
class CVAEMethod(UncertaintyMethod):
    name = "cvae"
    model_class = CVAE
    sampling = True

    def __init__(
        self, *, n: int = 100, m: int = 100, max_rows: int = 65536, batch_size: int = 64, aggregate: str = "mean"
    ) -> None:
        super().__init__(batch_size=batch_size)
        for key, v in (("n", n), ("m", m), ("max_rows", max_rows)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        if aggregate not in ("mean", "median"):
            raise ValueError(f"aggregate must be 'mean' (paper) or 'median', got {aggregate!r}")
        self.n, self.m, self.max_rows, self.aggregate = n, m, max_rows, aggregate

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        model: CVAE = self.model  # type: ignore[assignment]
        feats = self._features(images, raw_features)
        score, samples, _ = model.epistemic_score(
            features=feats,
            n=self.n,
            m=self.m,
            generator=generator,
            return_samples=True,
            max_rows=self.max_rows,
            aggregate=self.aggregate,
        )
        if n_samples != self.n:
            samples = model.sample_poses(features=feats, n=n_samples, generator=generator)
        return Prediction(medoid_pose(samples), -score, samples, {"score": score})
