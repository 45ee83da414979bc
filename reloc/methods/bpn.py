"""Bayesian PoseNet (Kendall & Cipolla, ICRA 2016) on the shared regressor (docs/method.md §7).

Dropout (rate ``dropout``, 0.1 by default) follows every hidden layer of the pose MLP, in training and
at test time; T = 100 stochastic passes with independent masks give a cloud of poses whose mean is
the prediction and whose spread is the uncertainty (:func:`reloc.methods.passes.pass_uncertainty`:
NLL of the mean under a Gaussian fitted in se(3), or a variance). The backbone feature is computed
once per image and only the MLP is repeated, batched as (B * T) rows, so 100 passes cost about one
backbone pass.

Dropout sits in the MLP only, not in the backbone [ours]: with a frozen backbone the MLP is the only
trained part; with a fine-tuned backbone the MLP head is where PoseNet's dropout sits (before the
regressor).
"""

from __future__ import annotations

from typing import Any

from reloc.config import ModelConfig
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.methods.passes import PASS_UNCERTAINTIES, pass_uncertainty
from reloc.registry import register_method
from reloc.regressor import PoseRegressor

__all__ = ["BayesianPoseNet", "BPNMethod", "PassMethod"]


class BayesianPoseNet(PoseRegressor):
    """The regressor with MC dropout in its MLP (``config.dropout > 0``)."""

    kind = "bpn"

    def __init__(self, config: ModelConfig | None = None) -> None:
        config = config or ModelConfig(dropout=0.1)
        if config.dropout <= 0:
            raise ValueError(
                f"Bayesian PoseNet needs dropout > 0 (ModelConfig.dropout, e.g. 0.1); got {config.dropout}"
            )
        super().__init__(config)


class PassMethod(UncertaintyMethod):
    """Shared by BPN and RVL: T stochastic passes -> mean pose and pass uncertainty."""

    sampling = True

    def __init__(
        self, *, passes: int | None = None, uncertainty: str = "nll", ridge: float = 1e-6, batch_size: int = 64
    ) -> None:
        super().__init__(batch_size=batch_size)
        if passes is not None and (isinstance(passes, bool) or not isinstance(passes, int) or passes < 2):
            raise ValueError(f"passes must be an integer >= 2 (a covariance needs two), got {passes!r}")
        if uncertainty not in PASS_UNCERTAINTIES:
            raise ValueError(f"unknown uncertainty {uncertainty!r}; choose one of {list(PASS_UNCERTAINTIES)}")
        if not ridge >= 0:
            raise ValueError(f"ridge must be >= 0, got {ridge}")
        self.passes, self.uncertainty, self.ridge = passes, uncertainty, ridge

    def _n_passes(self, n_samples: int) -> int:
        t = self.passes or n_samples
        if t < 2:
            raise ValueError(f"{self.name} needs at least 2 passes, got {t}")
        return t

    def _from_passes(self, passes) -> Prediction:
        u, mean = pass_uncertainty(passes, self.uncertainty, self.ridge)
        return Prediction(mean, u, passes)


@register_method
class BPNMethod(PassMethod):
    """Bayesian PoseNet: MLP dropout kept on at test time, T passes (default: ``n_samples``).
    ``dropout``: the rate (None = ``model_cfg.dropout`` if > 0, else 0.1)."""

    name = "bpn"
    model_class = BayesianPoseNet
    benchmark_options = {"passes": 100}

    def __init__(
        self,
        *,
        dropout: float | None = None,
        passes: int | None = None,
        uncertainty: str = "nll",
        ridge: float = 1e-6,
        batch_size: int = 64,
    ) -> None:
        super().__init__(passes=passes, uncertainty=uncertainty, ridge=ridge, batch_size=batch_size)
        if dropout is not None and not 0.0 < dropout < 1.0:
            raise ValueError(f"dropout must be in (0, 1), got {dropout}")
        self.dropout = dropout

    def model_config(self, model_cfg: ModelConfig) -> ModelConfig:
        rate = self.dropout if self.dropout is not None else (model_cfg.dropout or 0.1)
        return model_cfg.replace(dropout=rate)

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        feats = self._features(images, raw_features)
        return self._from_passes(
            self.model.sample_passes(features=feats, passes=self._n_passes(n_samples), generator=generator)
        )
