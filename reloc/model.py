"""The conditional VAE pose regressor and its epistemic score (METHOD.md §2-§5).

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
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from reloc.backbones import build_backbone
from reloc.config import ModelConfig
from reloc.geometry import make_pose, matrix_to_rotation_6d, rotation_6d_to_matrix
from reloc.latent import GaussianPosterior, num_posterior_params, posterior_from_params, standard_normal_log_prob
from reloc.networks import ResidualMLP
from reloc.noise import CholeskyNoise, HeteroscedasticNoise, se3_residual
from reloc.normalization import TranslationNormalizer

__all__ = ["CVAE", "discrete_kl_to_uniform", "init_backbone_features", "prepare_images", "rand", "randn"]


def randn(shape: tuple[int, ...], *, like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Standard normal draws with the dtype/device of ``like`` from ``generator`` (any device)."""
    if generator is None:
        return torch.randn(shape, dtype=like.dtype, device=like.device)
    out = torch.randn(shape, dtype=like.dtype, device=generator.device, generator=generator)
    return out.to(like.device)


def rand(shape: tuple[int, ...], *, like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Uniform [0, 1) draws with the dtype/device of ``like`` from ``generator`` (any device)."""
    if generator is None:
        return torch.rand(shape, dtype=like.dtype, device=like.device)
    return torch.rand(shape, dtype=like.dtype, device=generator.device, generator=generator).to(like.device)


def discrete_kl_to_uniform(logits: torch.Tensor) -> torch.Tensor:
    """KL(q(c) || U{C}) = sum_c q log(C q) for logits (..., C) of q. -> (...)."""
    log_q = torch.log_softmax(logits, -1)
    return (log_q.exp() * (log_q + math.log(logits.shape[-1]))).sum(-1)


def prepare_images(images: Any, image_size: int, resize_shorter: int, device: torch.device) -> torch.Tensor:
    """uint8 (B, H, W, 3) or float (B, 3, H, W) in [0, 1] -> float32 (B, 3, S, S) on ``device``.

    Resizes so the shorter edge is ``resize_shorter`` (if it is not already) and centre-crops to
    ``image_size`` (METHOD.md §6, test-time pipeline).
    """
    if isinstance(images, np.ndarray):
        images = torch.from_numpy(np.ascontiguousarray(images))
    if not isinstance(images, torch.Tensor):
        raise TypeError(f"images must be a numpy array or torch tensor, got {type(images).__name__}")
    if images.dtype == torch.uint8:
        if images.dim() == 3:
            images = images[None]
        if images.dim() != 4 or images.shape[-1] != 3:
            raise ValueError(f"uint8 images must have shape (B, H, W, 3), got {tuple(images.shape)}")
        x = images.to(device).permute(0, 3, 1, 2).float() / 255.0
    elif images.is_floating_point():
        if images.dim() == 3:
            images = images[None]
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"float images must have shape (B, 3, H, W) in [0, 1], got {tuple(images.shape)}")
        x = images.to(device=device, dtype=torch.float32)
        if not torch.isfinite(x).all():
            raise ValueError("images contain NaN or inf")
    else:
        raise TypeError(f"images must be uint8 or floating point, got dtype {images.dtype}")
    h, w = x.shape[-2:]
    if min(h, w) != resize_shorter:
        s = resize_shorter / min(h, w)
        x = F.interpolate(
            x, size=(max(1, round(h * s)), max(1, round(w * s))), mode="bilinear", align_corners=False, antialias=True
        )
    h, w = x.shape[-2:]
    if (h, w) != (image_size, image_size):
        top, left = (h - image_size) // 2, (w - image_size) // 2
        x = x[..., top : top + image_size, left : left + image_size]
    return x


def init_backbone_features(module: nn.Module, config: ModelConfig, *, channels_last: bool = False) -> int:
    """Give ``module`` its backbone and feature pipeline state; returns the feature dimension F.

    Sets ``backbone`` (frozen and in eval mode if ``config.freeze_backbone``; channels-last weights
    if ``channels_last``), ``feature_dim``, the z-scoring buffers ``feature_mean`` / ``feature_std``
    (F,) and the translation ``normalizer``, as used by :class:`CVAE` and the baseline regressors.
    """
    module.backbone = build_backbone(config.backbone, pretrained=config.pretrained, seed=config.backbone_seed)
    if channels_last:
        module.backbone.to(memory_format=torch.channels_last)
    module.feature_dim = feat_dim = module.backbone.feature_dim
    if config.freeze_backbone:
        for p in module.backbone.parameters():
            p.requires_grad_(False)
        module.backbone.eval()
    module.register_buffer("feature_mean", torch.zeros(feat_dim))
    module.register_buffer("feature_std", torch.ones(feat_dim))
    module.normalizer = TranslationNormalizer()
    return feat_dim


def _check_poses(world_from_cam: torch.Tensor, name: str = "world_from_cam") -> None:
    if not isinstance(world_from_cam, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(world_from_cam).__name__}")
    if world_from_cam.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(world_from_cam.shape)}")
    if not torch.isfinite(world_from_cam).all():
        raise ValueError(f"{name} contains NaN or inf")


class CVAE(nn.Module):
    """Conditional VAE over SE(3) camera poses, conditioned on an image."""

    kind = "cvae"

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or ModelConfig()
        feat_dim = init_backbone_features(self, config, channels_last=True)  # ~15% faster convolutions on CPU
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
        # start the posterior near the prior (log-variance 0) and decoded poses near the data (see fit_data_stats)
        nn.init.zeros_(self.encoder.out.bias)

    # ------------------------------------------------------------------------------------------
    # data statistics (fitted once on the training set)

    @property
    def device(self) -> torch.device:
        return self.feature_mean.device

    def train(self, mode: bool = True) -> CVAE:
        super().train(mode)
        if self.config.freeze_backbone:
            self.backbone.eval()  # a frozen backbone keeps its BatchNorm statistics
        return self

    @torch.no_grad()
    def fit_data_stats(self, world_from_cam: torch.Tensor, raw_features: torch.Tensor | None = None) -> None:
        """Fit translation normalisation (and feature z-scoring) on training data; init output biases.

        world_from_cam: (N, 4, 4) training poses; raw_features: (N, F) backbone outputs.
        """
        _check_poses(world_from_cam)
        norm = TranslationNormalizer.fit(world_from_cam.detach().cpu().float())
        self.normalizer.low.copy_(norm.low)
        self.normalizer.scale.copy_(norm.scale)
        if raw_features is not None and self.config.feature_norm:
            rf = raw_features.detach().float()
            self.feature_mean.copy_(rf.mean(0).to(self.device))
            self.feature_std.copy_(rf.std(0).clamp_min(1e-6).to(self.device))
        # decoder output bias: mean normalised translation and the chordal mean rotation
        wfc = world_from_cam.detach().to(self.device, torch.float32)
        t_mean = self.normalizer.normalize(wfc[:, :3, 3]).mean(0)
        if self.config.bounded_translation:
            t_mean = torch.logit(t_mean.clamp(1e-3, 1 - 1e-3))
        U, _, Vh = torch.linalg.svd(wfc[:, :3, :3].mean(0))
        R_mean = (
            U @ torch.diag(torch.tensor([1.0, 1.0, torch.linalg.det(U @ Vh).sign().item()], device=self.device)) @ Vh
        )
        self.decoder.out.bias.copy_(torch.cat([t_mean, matrix_to_rotation_6d(R_mean)]))

    # ------------------------------------------------------------------------------------------
    # features

    def preprocess(self, images: Any) -> torch.Tensor:
        return prepare_images(images, self.config.image_size, self.config.resize_shorter, self.device)

    def raw_features(self, images: Any, batch_size: int | None = None) -> torch.Tensor:
        """Backbone output (B, F) without z-scoring; gradients flow only for a trainable backbone."""
        if batch_size is None:
            x = self.preprocess(images).contiguous(memory_format=torch.channels_last)
            with torch.set_grad_enabled(torch.is_grad_enabled() and not self.config.freeze_backbone):
                return self.backbone(x)
        chunks = [self.raw_features(images[i : i + batch_size]) for i in range(0, len(images), batch_size)]
        return torch.cat(chunks)

    def normalize_features(self, raw: torch.Tensor) -> torch.Tensor:
        return (raw - self.feature_mean) / self.feature_std

    def features(self, images: Any, batch_size: int | None = None) -> torch.Tensor:
        """Image -> normalised feature (B, F), the decoder's conditioning input."""
        return self.normalize_features(self.raw_features(images, batch_size))

    def _resolve_features(self, images: Any, features: torch.Tensor | None) -> torch.Tensor:
        if features is None:
            if images is None:
                raise ValueError("pass images or features=")
            return self.features(images)
        if features.dim() != 2 or features.shape[-1] != self.feature_dim:
            raise ValueError(f"features must have shape (B, {self.feature_dim}), got {tuple(features.shape)}")
        return features.to(self.device)

    # ------------------------------------------------------------------------------------------
    # encoder / decoder

    def pose_to_input(self, world_from_cam: torch.Tensor) -> torch.Tensor:
        """(..., 4, 4) -> (..., 9): normalised translation and 6-d rotation."""
        t = self.normalizer.normalize(world_from_cam[..., :3, 3])
        return torch.cat([t, matrix_to_rotation_6d(world_from_cam[..., :3, :3])], dim=-1)

    def output_to_pose(self, out: torch.Tensor) -> torch.Tensor:
        """Decoder output (..., 9) -> world_from_cam (..., 4, 4)."""
        t_norm = out[..., :3]
        if self.config.bounded_translation:
            t_norm = torch.sigmoid(t_norm)
        return make_pose(rotation_6d_to_matrix(out[..., 3:]), self.normalizer.denormalize(t_norm))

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
        self, shape: tuple[int, ...], *, like: torch.Tensor, generator: torch.Generator | None = None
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
    # sampling and scoring API

    @torch.no_grad()
    def sample_poses(
        self,
        images: Any = None,
        n: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Pose samples y_hat_i = f(z_i, x), z_i ~ N(0, I): -> (B, n, 4, 4) world_from_cam."""
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        feats = self._resolve_features(images, features)
        return self.decode(feats, self.sample_latent((feats.shape[0], n), like=feats, generator=generator))

    @torch.no_grad()
    def point_estimate(
        self,
        images: Any = None,
        *,
        features: torch.Tensor | None = None,
        n: int = 100,
        generator: torch.Generator | None = None,
        samples: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """[ours] The medoid of n samples (the sample with the smallest summed distance to the others,
        distance = translation metres + rotation radians): robust to multi-modality. -> (B, 4, 4)."""
        if samples is None:
            samples = self.sample_poses(images, n, features=features, generator=generator)
        return medoid_pose(samples)

    @torch.no_grad()
    def log_likelihood(
        self,
        world_from_cam: torch.Tensor,
        images: Any = None,
        m: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        max_rows: int = 65536,
    ) -> torch.Tensor:
        """Importance-sampled log p(y | x) (Eq. 3), proposal q(z | y):

            log p(y|x) ~= logsumexp_j [log p(y|z_j,x) + log p(z_j) - log q(z_j|y)] - log M,  z_j ~ q(z|y)

        With a discrete latent (C values, uniform prior) the sum over c is exact:
        log p(y|x) ~= logsumexp_{c,j} [log p(y|z_j,c,x) + log p(z_j) - log q(z_j|y)] - log M - log C.
        world_from_cam: (B, 4, 4) -> (B,), or (B, P, 4, 4) -> (B, P) (P poses per image).
        """
        _check_poses(world_from_cam)
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        feats = self._resolve_features(images, features)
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
            eps = randn((b, P, m, self.config.latent_dim), like=f, generator=generator)
            z = q.rsample(eps)  # (b, P, M, D)
            zc = self._with_components(z)  # (b, P, C * M, D [+ C])
            y_hat = self.decode(f, zc.reshape(b, P * C * m, -1)).reshape(b, P, C, m, 4, 4)
            log_lik = self.noise.log_prob(se3_residual(y_hat, yb[:, :, None, None]), f)  # (b, P, C, M)
            log_w = log_lik + (standard_normal_log_prob(z) - q.log_prob(z))[:, :, None]
            out.append(torch.logsumexp(log_w.flatten(-2), dim=-1) - math.log(m) - math.log(C))
        ll = torch.cat(out)
        return ll[:, 0] if single else ll

    @torch.no_grad()
    def epistemic_score(
        self,
        images: Any = None,
        n: int = 100,
        m: int = 100,
        *,
        features: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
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
        feats = self._resolve_features(images, features)
        samples = self.sample_poses(n=n, features=feats, generator=generator)
        ll = self.log_likelihood(samples, m=m, features=feats, generator=generator, max_rows=max_rows)
        score = ll.mean(-1) if aggregate == "mean" else ll.median(-1).values
        if return_samples:
            return score, samples, ll
        return score

    def uncertainty(self, images: Any = None, n: int = 100, m: int = 100, **kw) -> torch.Tensor:
        """Epistemic uncertainty = -epistemic_score (a negative log-likelihood; higher = less certain)."""
        return -self.epistemic_score(images, n, m, **kw)

    # ------------------------------------------------------------------------------------------
    # persistence

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write a checkpoint (weights, config, normalisation, format version) atomically."""
        from reloc.checkpoint import save_checkpoint

        return save_checkpoint(self, path, meta=meta)


def medoid_pose(samples: torch.Tensor) -> torch.Tensor:
    """samples (B, S, 4, 4) -> (B, 4, 4): the sample minimising the summed (metres + radians) distance."""
    t = samples[..., :3, 3]
    dt = torch.cdist(t, t)  # (B, S, S)
    R = samples[..., :3, :3]
    cos = ((torch.einsum("bsij,btij->bst", R, R) - 1) / 2).clamp(-1, 1)
    d = dt + torch.arccos(cos)
    idx = d.sum(-1).argmin(-1)
    return samples[torch.arange(samples.shape[0], device=samples.device), idx]
