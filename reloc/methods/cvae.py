r"""The paper's method: the CVAE's epistemic score as uncertainty (docs/method.md §5), and its decomposition.

uncertainty = -score(x), score(x) = mean_i log p(y_hat_i | x) over N generated poses with M importance
samples each (paper: N = M = 100; smaller values for interactive use). The point estimate is the
medoid of the ``n_samples`` decoder samples (the score's own samples when ``n_samples == n``).
``aggregate="median"`` [ours]: the median instead of the mean of the samples' log-likelihoods.

The score splits exactly into two parts (docs/benchmark.md, "What the score measures"):

    -score = -exact + gap,   exact = mean_i log p(y_hat_i | x) by quadrature (:meth:`CVAE.exact_log_likelihood`),
                             gap   = mean_i [exact_i - IS_i] >= 0 in expectation (the estimate's shortfall)

``uncertainty=`` picks what a method reports (the registry's variants of the CVAE):

| value | uncertainty | cost per image (decoder rows) |
|---|---|---|
| ``"score"`` (default, the paper's) | -score | N M |
| ``"exact"`` | -exact: the model's exact likelihood of its own samples | ~3600 + 2048 N |
| ``"gap"`` | exact - score: the encoder-decoder disagreement (an amortization gap) | the two above |
| ``"cycle"`` [ours] | median_i distance of y_hat_i to f(E[q(z \| y_hat_i)], x), metres | N (+ N encoder rows) |

``signals=True`` also returns the other parts as extras (``signal:score``, ``signal:exact``,
``signal:gap``, ``signal:cycle``), reported by the benchmark as ``cvae/exact`` etc.
"""

from __future__ import annotations

from typing import Any

from reloc.geometry import medoid_pose
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.model import CVAE
from reloc.registry import register_method

__all__ = ["CVAEMethod", "UNCERTAINTIES"]

UNCERTAINTIES = ("score", "exact", "gap", "cycle")
"""What a CVAE method can report as its uncertainty (see the module docstring)."""


@register_method
class CVAEMethod(UncertaintyMethod):
    name = "cvae"
    model_class = CVAE
    sampling = True
    benchmark_options = {"n": 32, "m": 32}
    sample_count_options = ("n", "m")

    def __init__(
        self,
        *,
        n: int = 100,
        m: int = 100,
        max_rows: int = 65536,
        batch_size: int = 64,
        aggregate: str = "mean",
        uncertainty: str = "score",
        signals: bool = False,
    ) -> None:
        super().__init__(batch_size=batch_size)
        if uncertainty not in UNCERTAINTIES:
            raise ValueError(f"uncertainty must be one of {', '.join(UNCERTAINTIES)}, got {uncertainty!r}")
        if not isinstance(signals, bool):
            raise ValueError(f"signals must be true or false, got {signals!r}")
        self.uncertainty, self.signals = uncertainty, signals
        for key, v in (("n", n), ("m", m), ("max_rows", max_rows)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        if aggregate not in ("mean", "median"):
            raise ValueError(f"aggregate must be 'mean' (paper) or 'median', got {aggregate!r}")
        self.n, self.m, self.max_rows, self.aggregate = n, m, max_rows, aggregate

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        model: CVAE = self.model  # type: ignore[assignment]
        feats = self._features(images, raw_features)
        score, samples, ll = model.epistemic_score(
            features=feats,
            n=self.n,
            m=self.m,
            generator=generator,
            return_samples=True,
            max_rows=self.max_rows,
            aggregate=self.aggregate,
        )
        parts = {"score": -score}
        wanted = set(UNCERTAINTIES) if self.signals else {self.uncertainty}
        if wanted & {"exact", "gap"}:
            exact = model.exact_log_likelihood(samples, features=feats, max_rows=self.max_rows)  # (B, N)
            agg = (lambda v: v.mean(-1)) if self.aggregate == "mean" else (lambda v: v.median(-1).values)
            parts["exact"] = (-agg(exact)).float()
            parts["gap"] = (agg(exact) - score.double()).float()
        if "cycle" in wanted:
            parts["cycle"] = model.cycle_distance(samples, features=feats).median(-1).values
        extras = {"score": score}
        if self.signals:
            extras.update({f"signal:{k}": parts[k] for k in UNCERTAINTIES if k != self.uncertainty})
        if n_samples != self.n:
            samples = model.sample_poses(features=feats, n=n_samples, generator=generator)
        return Prediction(medoid_pose(samples), parts[self.uncertainty], samples, extras)
