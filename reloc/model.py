"""The conditional VAE pose regressor and its epistemic score (docs/method.md §2-§5).

    encoder  g_phi: y (+ x)        -> q(z | y) = N(mu, Sigma_z), z in R^D (D = 2)
    decoder  f_theta: (x feature, z) -> y_hat in SE(3)         (9-d: translation + 6-d rotation)
    noise    p(y | z, x) = N(log(y_hat^{-1} y)^vee; 0, Sigma)   (homoscedastic 6x6, Cholesky)

Sampling (aleatoric): y_hat_i = f(z_i, x), z_i ~ N(0, I).
Epistemic score: mean_i log p(y_hat_i | x), each term importance-sampled with q(z | y_hat_i) (Eq. 3).

Options beside the paper's model [ours]: ``noise_model="heteroscedastic"`` (Sigma depends on x,
see :class:`reloc.noise.HeteroscedasticNoise`) and ``latent_components=C`` (a discrete latent c with
a uniform prior next to z; the decoder sees concat(z, one_hot(c)); the ELBO and the likelihood sum
over the C values of c exactly, so only z is importance-sampled). The decoder's latent input is
then (..., D + C): :meth:`CVAE.sample_latent` draws it from the prior.

``images`` are uint8 (B, H, W, 3) arrays/tensors or float tensors (B, 3, H, W) in [0, 1]; every
method also takes ``features=`` (the output of :meth:`CVAE.features`) to skip the backbone. All
randomness goes through an optional ``torch.Generator`` (same seed -> identical numbers). Call
``model.eval()`` before sampling or scoring (it matters for a trainable backbone's BatchNorm).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from reloc.config import ModelConfig, TrainConfig
from reloc.diagnostics import check_collapse, latent_diagnostics
from reloc.geometry import check_world_from_cam
from reloc.latent import (
    GaussianPosterior,
    discrete_kl_to_uniform,
    num_posterior_params,
    posterior_from_params,
    standard_normal_log_prob,
)
from reloc.networks import ResidualMLP
from reloc.noise import CholeskyNoise, HeteroscedasticNoise, se3_residual
from reloc.posemodel import PoseModel
from reloc.quadrature import QuadratureConfig, log_integral_2d
from reloc.rng import Generators, rand, randn, slice_generators

__all__ = ["CVAE"]


class CVAE(PoseModel):
    """Conditional VAE over SE(3) camera poses, conditioned on an image."""

    kind = "cvae"

    def __init__(self, config: ModelConfig | None = None, *, backbone: nn.Module | None = None) -> None:
        super().__init__(config, backbone=backbone)
        config = self.config
        feat_dim = self.feature_dim
        D, C = config.latent_dim, config.latent_components
        enc_in = 9 + (feat_dim if config.encoder_uses_image else 0)
        self.encoder = ResidualMLP(
            enc_in,
            num_posterior_params(D) + C,
            config.encoder_width,
            config.num_layers,
            config.skip_layer,
            config.leaky_slope,
        )
        if config.z_fourier_features > 0:
            g = torch.Generator().manual_seed(config.backbone_seed + 7919)
            self.register_buffer(
                "z_freqs", config.z_fourier_scale * torch.randn(config.z_fourier_features, D, generator=g)
            )
        else:
            self.z_freqs = None
        z_in = D + 2 * config.z_fourier_features + C
        self.decoder = ResidualMLP(
            feat_dim + z_in,
            9,
            config.hidden_dim,
            config.num_layers,
            config.skip_layer,
            config.leaky_slope,
            config.dropout,
        )
        if C:  # break the symmetry between the components: each c starts decoding to a different pose
            with torch.no_grad():
                self.decoder.layers[0].weight[:, -C:] *= config.component_init_scale
                if self.decoder.skip is not None:
                    self.decoder.skip.weight[:, -C:] *= config.component_init_scale
        if config.noise_model == "heteroscedastic":
            self.noise = HeteroscedasticNoise(feat_dim, 6, config.noise_init_sigma)
        else:
            self.noise = CholeskyNoise(6, config.noise_init_sigma)
        # start the posterior near the prior (log-variance 0) and decoded poses near the data (fit_data_stats)
        nn.init.zeros_(self.encoder.out.bias)

    @torch.no_grad()
    def reset_output_bias(self, bias9: torch.Tensor) -> None:
        self.decoder.out.bias.copy_(bias9)

    # ------------------------------------------------------------------------------------------
    # encoder / decoder

    def encode_full(
        self, world_from_cam: torch.Tensor, features: torch.Tensor | None = None
    ) -> tuple[GaussianPosterior, torch.Tensor | None]:
        """q(z | y [, x]) and the logits (..., C) of q(c | y [, x]) (None without a discrete latent)."""
        v = self.pose_to_input(world_from_cam.to(self.device, torch.float32))
        if self.config.encoder_uses_image:
            if features is None:
                raise ValueError("this CVAE's encoder is conditioned on the image: pass features")
            f = features if v.dim() == 2 else features[:, None, :].expand(*v.shape[:-1], features.shape[-1])
            v = torch.cat([v, f], dim=-1)
        out = self.encoder(v)
        C = self.config.latent_components
        params, logits = (out[..., :-C], out[..., -C:]) if C else (out, None)
        return posterior_from_params(params, self.config.latent_dim, self.config.logvar_range), logits

    def encode(self, world_from_cam: torch.Tensor, features: torch.Tensor | None = None) -> GaussianPosterior:
        """q(z | y [, x]). world_from_cam: (B, P, 4, 4) or (B, 4, 4); features: (B, F)."""
        return self.encode_full(world_from_cam, features)[0]

    @property
    def decoder_latent_dim(self) -> int:
        """Size of the latent the decoder takes: D (+ C one-hot entries with a discrete latent)."""
        return self.config.latent_dim + self.config.latent_components

    def sample_latent(
        self, shape: tuple[int, ...], *, like: torch.Tensor, generator: Generators = None
    ) -> torch.Tensor:
        """Prior draws of the decoder's latent: z ~ N(0, I) (..., D) [, one_hot(c), c ~ U{0..C-1}]. -> (*shape, D [+ C])."""
        z = randn((*shape, self.config.latent_dim), like=like, generator=generator)
        C = self.config.latent_components
        if not C:
            return z
        c = (rand(shape, like=like, generator=generator) * C).long().clamp_max(C - 1)
        return torch.cat([z, F.one_hot(c, C).to(z.dtype)], dim=-1)

    def _with_components(self, z: torch.Tensor) -> torch.Tensor:
        """z (..., S, D) -> every (z, c) pair (..., C * S, D + C), c-major (no-op without a discrete latent)."""
        C = self.config.latent_components
        if not C:
            return z
        S = z.shape[-2]
        onehot = torch.eye(C, dtype=z.dtype, device=z.device)[:, None, :].expand(C, S, C)
        zc = torch.cat(
            [z[..., None, :, :].expand(*z.shape[:-2], C, S, z.shape[-1]), onehot.expand(*z.shape[:-2], C, S, C)], dim=-1
        )
        return zc.reshape(*z.shape[:-2], C * S, z.shape[-1] + C)

    def decode(self, features: torch.Tensor, z: torch.Tensor, cache=None) -> torch.Tensor:
        """f(z, x). features: (B, F), z: (B, S, D [+ C]) -> world_from_cam (B, S, 4, 4)."""
        if z.shape[-1] != self.decoder_latent_dim:
            raise ValueError(f"z must have shape (B, S, {self.decoder_latent_dim}), got {tuple(z.shape)}")
        if cache is None:
            cache = self.decoder.precompute(features)
        return self.output_to_pose(self.decoder.forward_cached(cache, self.decoder_latent(z)))

    def decoder_latent(self, z: torch.Tensor) -> torch.Tensor:
        """What the decoder sees of z: z itself, or (z, sin, cos) Fourier features (z_fourier_features > 0)
        of its continuous part; a one-hot discrete part is passed through."""
        if self.z_freqs is None:
            return z
        D = self.config.latent_dim
        zc, rest = z[..., :D], z[..., D:]
        proj = 2 * math.pi * zc @ self.z_freqs.T.to(z.dtype)
        return torch.cat([zc, torch.sin(proj), torch.cos(proj), rest], dim=-1)

    # ------------------------------------------------------------------------------------------
    # objective

    def elbo_terms(
        self,
        features: torch.Tensor,
        world_from_cam: torch.Tensor,
        mc_samples: int,
        generator: torch.Generator | None = None,
    ) -> dict[str, torch.Tensor]:
        """Per-pair ELBO terms: recon = E_q[log p(y|z,x)] (K-sample MC), kl = KL(q || N(0, I)).

        features: (B, F), world_from_cam: (B, 4, 4). Returns dict of (B,) tensors plus the posterior.
        With a discrete latent, recon = sum_c q(c|y) E_q(z|y)[log p(y|z,c,x)] (exact in c) and kl adds
        KL(q(c|y) || U{C}) ("kl_discrete").
        """
        q, logits = self.encode_full(world_from_cam, features)
        eps = randn((features.shape[0], mc_samples, self.config.latent_dim), like=features, generator=generator)
        z = q.rsample(eps)  # (B, K, D), reparametrised
        y_hat = self.decode(features, self._with_components(z))  # (B, [C *] K, 4, 4)
        xi = se3_residual(y_hat, world_from_cam.to(y_hat)[:, None])  # Lie-algebra error, (B, [C *] K, 6)
        log_lik = self.noise.log_prob(xi, features)  # (B, [C *] K)
        kl = q.kl_to_standard_normal()
        if logits is None:
            return {"recon": log_lik.mean(-1), "kl": kl, "posterior": q}
        C = self.config.latent_components
        q_c = torch.softmax(logits, -1)  # (B, C)
        recon = (q_c * log_lik.reshape(-1, C, mc_samples).mean(-1)).sum(-1)
        kl_c = discrete_kl_to_uniform(logits)
        return {"recon": recon, "kl": kl + kl_c, "kl_discrete": kl_c, "posterior": q, "logits_c": logits}

    # ------------------------------------------------------------------------------------------
    # training hooks (reloc.training.train_model)

    def training_loss(
        self,
        features: torch.Tensor,
        world_from_cam: torch.Tensor,
        generator: torch.Generator,
        iteration: int,
        cfg: TrainConfig,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Negative ELBO with the KL weight beta(iteration) and free bits on the batch-mean KL (docs/method.md §3)."""
        terms = self.elbo_terms(features, world_from_cam, cfg.mc_samples, generator)
        recon, kl = terms["recon"].mean(), terms["kl"].mean()
        beta = cfg.kl_weight(iteration)
        kl_term = torch.clamp(kl, min=cfg.free_bits) if cfg.free_bits > 0 else kl
        loss = -(recon - beta * kl_term)
        return loss, {"beta": torch.tensor(beta), "recon": recon, "kl_batch": kl, "elbo": recon - kl}

    def training_diagnostics(
        self, features: torch.Tensor, world_from_cam: torch.Tensor, generator: torch.Generator
    ) -> dict[str, Any]:
        return latent_diagnostics(self, features, world_from_cam, generator=generator)

    def on_training_end(self, result: Any) -> None:
        result.collapsed = check_collapse(result.final) if result.final else False

    # ------------------------------------------------------------------------------------------
    # sampling and scoring API

    @torch.no_grad()
    def sample_poses(
        self,
        images: Any = None,
        n: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: Generators = None,
    ) -> torch.Tensor:
        """Pose samples y_hat_i = f(z_i, x), z_i ~ N(0, I): -> (B, n, 4, 4) world_from_cam."""
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        feats = self.resolve_features(images, features)
        return self.decode(feats, self.sample_latent((feats.shape[0], n), like=feats, generator=generator))

    @torch.no_grad()
    def log_likelihood(
        self,
        world_from_cam: torch.Tensor,
        images: Any = None,
        m: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: Generators = None,
        max_rows: int = 65536,
    ) -> torch.Tensor:
        """Importance-sampled log p(y | x) (Eq. 3), proposal q(z | y):

            log p(y|x) ~= logsumexp_j [log p(y|z_j,x) + log p(z_j) - log q(z_j|y)] - log M,  z_j ~ q(z|y)

        With a discrete latent (C values, uniform prior) the sum over c is exact:
        log p(y|x) ~= logsumexp_{c,j} [log p(y|z_j,c,x) + log p(z_j) - log q(z_j|y)] - log M - log C.
        world_from_cam: (B, 4, 4) -> (B,), or (B, P, 4, 4) -> (B, P) (P poses per image).
        ``generator``: one generator, or B generators (one per image, :mod:`reloc.rng`).
        """
        check_world_from_cam(world_from_cam, ndim=None, rigid=False)
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        feats = self.resolve_features(images, features)
        single = world_from_cam.dim() == 3
        y = world_from_cam[:, None] if single else world_from_cam
        if y.dim() != 4 or y.shape[0] != feats.shape[0]:
            raise ValueError(
                f"world_from_cam must be (B, 4, 4) or (B, P, 4, 4) with B = {feats.shape[0]} images, got {tuple(world_from_cam.shape)}"
            )
        y = y.to(self.device, torch.float32)
        B, P = y.shape[:2]
        C = max(1, self.config.latent_components)
        step = max(1, max_rows // (P * m * C))
        out = []
        for b0 in range(0, B, step):
            f, yb = feats[b0 : b0 + step], y[b0 : b0 + step]
            b = yb.shape[0]
            q = self.encode(yb, f)  # (b, P, D)
            eps = randn((b, P, m, self.config.latent_dim), like=f, generator=slice_generators(generator, b0, b0 + b))
            z = q.rsample(eps)  # (b, P, M, D)
            zc = self._with_components(z)  # (b, P, C * M, D [+ C])
            y_hat = self.decode(f, zc.reshape(b, P * C * m, -1)).reshape(b, P, C, m, 4, 4)
            log_lik = self.noise.log_prob(se3_residual(y_hat, yb[:, :, None, None]), f)  # (b, P, C, M)
            log_w = log_lik + (standard_normal_log_prob(z) - q.log_prob(z))[:, :, None]
            out.append(torch.logsumexp(log_w.flatten(-2), dim=-1) - math.log(m) - math.log(C))
        ll = torch.cat(out)
        return ll[:, 0] if single else ll

    def _log_joint(
        self, features: torch.Tensor, world_from_cam: torch.Tensor, cache, component: int | None, z: torch.Tensor
    ) -> torch.Tensor:
        """log p(y | z, [c,] x) + log N(z; 0, I), the integrand of the marginal likelihood.

        features (b, F), world_from_cam (b, P, 4, 4), z (b, Q, G, 2) with Q = 1 (shared) or P -> (b, P, G) float64."""
        b, Q, G = z.shape[:3]
        z32 = z.to(torch.float32).reshape(b, Q * G, 2)
        if component is not None:
            onehot = torch.zeros(*z32.shape[:-1], self.config.latent_components, dtype=z32.dtype, device=z32.device)
            onehot[..., component] = 1.0
            z32 = torch.cat([z32, onehot], -1)
        y_hat = self.decode(features, z32, cache).reshape(b, Q, G, 4, 4)
        log_lik = self.noise.log_prob(se3_residual(y_hat, world_from_cam[:, :, None]), features)  # (b, P, G)
        return log_lik.double() + standard_normal_log_prob(z)

    @torch.no_grad()
    def exact_log_likelihood(
        self,
        world_from_cam: torch.Tensor,
        images: Any = None,
        *,
        features: torch.Tensor | None = None,
        quadrature: QuadratureConfig | None = None,
        max_rows: int = 65536,
        return_error: bool = False,
    ):
        """log p(y | x) = log integral p(y|z,x) N(z; 0, I) dz by adaptive quadrature over the 2-d latent
        (:mod:`reloc.quadrature`): no proposal, so no importance-sampling gap (``log_likelihood`` is its
        estimate from below). With a discrete latent the C components are summed exactly.

        world_from_cam: (B, 4, 4) -> (B,), or (B, P, 4, 4) -> (B, P). ``return_error``: also the stated
        error (same shape, nats). Cost per image: the coarse grid's decoder rows once, plus the refined
        points of every pose (:class:`~reloc.quadrature.QuadratureConfig`).
        """
        if self.config.latent_dim != 2:
            raise ValueError(f"exact quadrature needs the paper's 2-d latent, this model has {self.config.latent_dim}")
        check_world_from_cam(world_from_cam, ndim=None, rigid=False)
        cfg = quadrature or QuadratureConfig()
        feats = self.resolve_features(images, features)
        single = world_from_cam.dim() == 3
        y = (world_from_cam[:, None] if single else world_from_cam).to(self.device, torch.float32)
        if y.dim() != 4 or y.shape[0] != feats.shape[0]:
            raise ValueError(
                f"world_from_cam must be (B, 4, 4) or (B, P, 4, 4) with B = {feats.shape[0]} images, got {tuple(world_from_cam.shape)}"
            )
        B, P = y.shape[:2]
        C = self.config.latent_components
        per_image = max(cfg.points_per_axis**2, P * cfg.window_points)
        step = max(1, max_rows // per_image)
        like = torch.zeros((), dtype=torch.float64, device=self.device)
        estimates, errors = [], []
        for b0 in range(0, B, step):
            f, yb = feats[b0 : b0 + step], y[b0 : b0 + step]
            b = yb.shape[0]
            cache = self.decoder.precompute(f)
            parts = [
                log_integral_2d(partial(self._log_joint, f, yb, cache, c), b, P, cfg, like=like)
                for c in (range(C) if C else (None,))
            ]
            est = torch.logsumexp(torch.stack([p[0] for p in parts]), 0) - math.log(max(1, C))
            estimates.append(est)
            errors.append(torch.stack([p[1] for p in parts]).amax(0))
        ll, err = torch.cat(estimates), torch.cat(errors)
        if single:
            ll, err = ll[:, 0], err[:, 0]
        return (ll, err) if return_error else ll

    @torch.no_grad()
    def epistemic_score(
        self,
        images: Any = None,
        n: int = 100,
        m: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: Generators = None,
        return_samples: bool = False,
        max_rows: int = 65536,
        aggregate: str = "mean",
    ):
        """score(x) = mean_i log p(y_hat_i | x), y_hat_i ~ p(y | x) (the model's own samples). -> (B,).

        Higher = more certain; epistemic uncertainty = -score. With ``return_samples`` also returns
        the (B, n, 4, 4) samples and their (B, n) log-likelihoods. ``aggregate="median"`` [ours]
        takes the median over the samples instead of the mean (the paper's): a few extrapolated
        samples with log-likelihoods of -1e3 and below then no longer decide the score.
        """
        if aggregate not in ("mean", "median"):
            raise ValueError(f"aggregate must be 'mean' or 'median', got {aggregate!r}")
        feats = self.resolve_features(images, features)
        samples = self.sample_poses(n=n, features=feats, generator=generator)
        ll = self.log_likelihood(samples, m=m, features=feats, generator=generator, max_rows=max_rows)
        score = ll.mean(-1) if aggregate == "mean" else ll.median(-1).values
        if return_samples:
            return score, samples, ll
        return score

    @torch.no_grad()
    def cycle_distance(self, world_from_cam: torch.Tensor, *, features: torch.Tensor) -> torch.Tensor:
        """[ours] Encoder-decoder agreement in one decoder row per pose: the distance (m) between the centre
        of y and that of f(E[q(z | y)], x), the decoded posterior mean. world_from_cam (B, P, 4, 4) -> (B, P).

        On the map the encoder inverts the decoder and the distance is the model's own spread; off it the
        encoder (trained on mapped poses only) proposes z that decode far away, the same disagreement that
        drives the importance-sampled score below the exact likelihood, at 1/M of the cost."""
        y = world_from_cam.to(self.device, torch.float32)
        q, logits = self.encode_full(y, features)
        z = q.mu
        if logits is not None:  # the most probable component
            z = torch.cat([z, F.one_hot(logits.argmax(-1), self.config.latent_components).to(z.dtype)], -1)
        back = self.decode(features, z)  # (B, P, 4, 4)
        return (back[..., :3, 3] - y[..., :3, 3]).norm(dim=-1)

    def uncertainty(self, images: Any = None, n: int = 100, m: int = 100, **kw) -> torch.Tensor:
        """Epistemic uncertainty = -epistemic_score (a negative log-likelihood; higher = less certain)."""
        return -self.epistemic_score(images, n, m, **kw)
