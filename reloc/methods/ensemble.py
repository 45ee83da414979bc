"""A small CVAE ensemble and the decomposition total = aleatoric + epistemic (beyond the paper).

The paper's score, mean_i log p(y_hat_i | x) over the model's own samples, is an estimate of minus the
(cross-)entropy of p(y | x): it measures how *spread* the prediction is, so an ambiguous view in
distribution (two symmetric modes) scores low just like an unfamiliar one. With K CVAEs trained from
different seeds on the same data (sharing one frozen backbone), the predictive distribution is the
mixture p_bar = (1/K) sum_k p_k and, with every log-likelihood importance-sampled as in Eq. 3:

    total      H[p_bar]            ~= -(1/K) sum_k mean_i log p_bar(y_hat_ki | x),   y_hat_ki ~ p_k(y | x)
    aleatoric  (1/K) sum_k H[p_k]  ~= -(1/K) sum_k mean_i log p_k(y_hat_ki | x)      (the members' own scores)
    epistemic  total - aleatoric    = (1/K) sum_k E_{p_k}[log p_k - log p_bar]       (mutual information, >= 0)

log p_bar(y | x) = logsumexp_j log p_j(y | x) - log K needs every member's likelihood of every member's
samples (K^2 likelihood evaluations per image). The "paper" term is member 0's own score: member 0 is
trained with the base seed, so it is the very model the ``cvae`` method trains with the same seed.

``uncertainty`` picks the term the method reports; the prediction's extras carry every term as
``signal:<term>`` (the benchmark evaluates each one). Samples: ``n_samples`` split evenly over the members.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from reloc.config import ModelConfig, TrainConfig
from reloc.geometry import medoid_pose
from reloc.methods.base import Prediction, UncertaintyMethod
from reloc.model import CVAE
from reloc.posemodel import PoseModel
from reloc.registry import register_method
from reloc.rng import Generators
from reloc.training import TrainResult, train_model

__all__ = ["CVAEEnsembleModel", "CVAEEnsemble", "TERMS", "MEMBER_SEED_STRIDE"]

TERMS = ("epistemic", "total", "aleatoric", "paper")
MEMBER_SEED_STRIDE = 1000
"""Member k trains (and initialises its weights) with seed ``train_cfg.seed + k * MEMBER_SEED_STRIDE``."""
MAX_MEMBERS = 256
"""The largest ensemble (members are built when a checkpoint is read: a bound keeps a corrupt one from
building a million CVAEs)."""


class CVAEEnsembleModel(PoseModel):
    """K CVAEs sharing one frozen backbone (``members``). Needs ``freeze_backbone=True``."""

    kind = "cvae-ensemble"

    def __init__(self, config: ModelConfig | None = None, members: int = 4) -> None:
        config = config or ModelConfig(freeze_backbone=True)
        if not config.freeze_backbone:
            raise ValueError("the CVAE ensemble shares one frozen backbone: set freeze_backbone=True")
        if isinstance(members, bool) or not isinstance(members, int) or not 2 <= members <= MAX_MEMBERS:
            raise ValueError(f"an ensemble needs members >= 2 (at most {MAX_MEMBERS}), got {members!r}")
        super().__init__(config)
        self.members = nn.ModuleList([CVAE(config, backbone=self.backbone) for _ in range(members)])
        self.init_kwargs = {"members": members}

    @torch.no_grad()
    def decomposition(
        self, features: torch.Tensor, n: int, m: int, generator: Generators = None, max_rows: int = 65536
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """raw backbone features (B, F) -> ({term: (B,) uncertainty}, samples (B, K, n, 4, 4))."""
        K = len(self.members)
        feats = [mem.normalize_features(features) for mem in self.members]
        samples = [mem.sample_poses(features=f, n=n, generator=generator) for mem, f in zip(self.members, feats)]
        # ll[j, k]: member j's log-likelihood of member k's samples, (B, n)
        ll = torch.stack(
            [
                torch.stack(
                    [mem.log_likelihood(s, m=m, features=f, generator=generator, max_rows=max_rows) for s in samples]
                )
                for mem, f in zip(self.members, feats)
            ]
        )  # (K_j, K_k, B, n)
        own = torch.stack([ll[k, k] for k in range(K)])  # (K, B, n)
        log_mix = torch.logsumexp(ll, dim=0) - math.log(K)  # (K_k, B, n): log p_bar of member k's samples
        total = -log_mix.mean(-1).mean(0)
        aleatoric = -own.mean(-1).mean(0)
        terms = {"total": total, "aleatoric": aleatoric, "epistemic": total - aleatoric, "paper": -own[0].mean(-1)}
        return terms, torch.stack(samples, 1)


@register_method
class CVAEEnsemble(UncertaintyMethod):
    """K CVAEs from K seeds; uncertainty = the ``uncertainty`` term of the decomposition (default: epistemic)."""

    name = "cvae-ensemble"
    model_class = CVAEEnsembleModel
    sampling = True
    costly = True  # K^2 likelihood evaluations per image
    sample_count_options = ("n", "m")

    def __init__(
        self,
        *,
        members: int = 4,
        n: int = 32,
        m: int = 32,
        uncertainty: str = "epistemic",
        max_rows: int = 65536,
        batch_size: int = 32,
    ) -> None:
        super().__init__(batch_size=batch_size)
        if isinstance(members, bool) or not isinstance(members, int) or not 2 <= members <= MAX_MEMBERS:
            raise ValueError(f"members must be an integer >= 2 (at most {MAX_MEMBERS}), got {members!r}")
        for key, v in (("n", n), ("m", m)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        if uncertainty not in TERMS:
            raise ValueError(f"uncertainty must be one of {list(TERMS)}, got {uncertainty!r}")
        self.members, self.n, self.m, self.uncertainty, self.max_rows = members, n, m, uncertainty, max_rows

    def model_kwargs(self) -> dict[str, Any]:
        return {"members": self.members}

    def fit(
        self,
        images: Any,
        world_from_cam: Any,
        *,
        raw_features: torch.Tensor | None = None,
        train_cfg: TrainConfig | None = None,
        model_cfg: ModelConfig | None = None,
        progress: bool = False,
        device: str | torch.device | None = None,
    ) -> TrainResult:
        """Train each member on the same data with its own seed; the frozen backbone's features are
        computed once (or taken from ``raw_features``)."""
        model_cfg = model_cfg or ModelConfig(freeze_backbone=True)
        train_cfg = train_cfg or TrainConfig()
        _, poses = self.check_fit_inputs(images, world_from_cam, raw_features, model_cfg)
        with torch.random.fork_rng(devices=[]):  # the backbone and the unused default initialisation
            torch.manual_seed(train_cfg.seed)
            self.model = self.build_model(model_cfg)
        self.model.to(torch.device(device or "cpu"))
        if raw_features is None:
            raw_features = self.raw_features(images, progress=progress)
        result = TrainResult()
        for k in range(self.members):
            seed = train_cfg.seed + k * MEMBER_SEED_STRIDE
            with torch.random.fork_rng(devices=[]):  # member k initialised exactly as a CVAE fit with this seed
                torch.manual_seed(seed)
                member = CVAE(model_cfg, backbone=self.model.backbone)
            self.model.members[k] = member.to(self.model.device)
            r = train_model(
                member, poses, raw_features=raw_features, cfg=train_cfg.replace(seed=seed), progress=progress
            )
            result.history += [{**h, "member": k} for h in r.history]
            result.seconds += r.seconds
            result.feature_seconds += r.feature_seconds
            result.collapsed = result.collapsed or r.collapsed
        result.final = {"members": [h for h in result.history if h["iteration"] == train_cfg.iterations]}
        result.ms_per_iter = 1000 * result.seconds / (train_cfg.iterations * self.members)
        self.model.eval()
        return result

    def _predict_batch(self, images: Any, raw_features, n_samples: int, generator) -> Prediction:
        model: CVAEEnsembleModel = self.model  # type: ignore[assignment]
        raw = raw_features if raw_features is not None else model.raw_features(images)
        terms, samples = model.decomposition(raw, self.n, self.m, generator, self.max_rows)
        per = max(1, n_samples // self.members)
        pooled = samples[:, :, :per].reshape(samples.shape[0], -1, 4, 4)  # (B, K * per, 4, 4)
        extras = {f"signal:{t}": v for t, v in terms.items()}
        return Prediction(medoid_pose(pooled), terms[self.uncertainty], pooled, extras)
