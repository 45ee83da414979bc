"""Training diagnostics that reveal latent collapse (see docs/method.md, "Latent collapse").

* ELBO terms (reconstruction log-likelihood, KL) and the KL of each latent dimension's marginal;
* active latent dimensions (variance over poses of the posterior mean, Burda et al.: > 0.01);
* the learned noise sigma per dof (tx, ty, tz in metres; rx, ry, rz in radians; median over images
  for input-dependent noise);
* with a discrete latent: its KL to the uniform prior and the number of values q(c|y) uses;
* decoder z-sensitivity: how far decoded poses move when z ~ N(0, I) replaces z = 0 (metres, degrees).

A collapsed CVAE (KL ~ 0, decoder ignores z) has a constant epistemic score; :func:`check_collapse`
warns with :class:`LatentCollapseWarning`.
"""

from __future__ import annotations

import warnings

import torch

from reloc.geometry import rotation_error_deg, translation_error
from reloc.latent import discrete_kl_to_uniform
from reloc.noise import DOF_NAMES, HeteroscedasticNoise

__all__ = ["latent_diagnostics", "check_collapse", "LatentCollapseWarning"]


class LatentCollapseWarning(UserWarning):
    """The CVAE latent carries (almost) no information: the epistemic score will be uninformative."""


@torch.no_grad()
def latent_diagnostics(
    model,
    features: torch.Tensor,
    world_from_cam: torch.Tensor,
    *,
    n_z: int = 16,
    generator: torch.Generator | None = None,
) -> dict:
    """features: (B, F) normalised, world_from_cam: (B, 4, 4) -> dict of floats / lists."""
    q, logits = model.encode_full(world_from_cam.to(features), features)
    kl = q.kl_to_standard_normal()
    kl_dim = q.marginal_kl_per_dim().mean(0)
    mu_var = q.mu.var(0) if q.mu.shape[0] > 1 else torch.zeros_like(q.mu[0])
    extra = {}
    if logits is not None:  # discrete latent: its KL to the uniform prior and how many values are used
        C = logits.shape[-1]
        kl_c = discrete_kl_to_uniform(logits)
        kl = kl + kl_c
        confident = torch.softmax(logits, -1).max(-1)
        used = torch.bincount(confident.indices[confident.values > 0.75], minlength=C)
        extra = {
            "kl_discrete": float(kl_c.mean()),  # values of c that q(c|y) picks (q > 0.75) for >= 1 % of poses
            "components_used": int((used >= max(1, 0.01 * logits.shape[0])).sum()),
        }
    z = model.sample_latent((features.shape[0], n_z), like=features, generator=generator)
    cache = model.decoder.precompute(features)
    y_z = model.decode(features, z, cache)
    z0 = torch.zeros_like(z[:, :1])  # z = 0 (and c = 0 with a discrete latent)
    if logits is not None:
        z0[..., model.config.latent_dim] = 1.0
    y_0 = model.decode(features, z0, cache)
    sens_m = translation_error(y_z, y_0.expand_as(y_z)).mean()
    sens_deg = rotation_error_deg(y_z, y_0.expand_as(y_z)).mean()
    sigma = model.noise.sigma_per_dof()
    if isinstance(model.noise, HeteroscedasticNoise):  # the median over the images of their own sigma
        sigma = model.noise.sigma_per_dof(features).median(0).values
    return {
        "kl": float(kl.mean()),
        "kl_per_dim": [float(v) for v in kl_dim],
        "active_dims": int((mu_var > 0.01).sum()),
        "posterior_mean_var": [float(v) for v in mu_var],
        "sigma": {n: float(s) for n, s in zip(DOF_NAMES, sigma)},
        "z_sensitivity_m": float(sens_m),
        "z_sensitivity_deg": float(sens_deg),
        **extra,
    }


def check_collapse(diag: dict, *, kl_floor: float = 0.05, warn: bool = True) -> bool:
    """True (and one LatentCollapseWarning) when the KL is below ``kl_floor`` nats: q(z|y) is then the
    prior for every pose, z carries no information about y and the decoder cannot depend on it in any
    way the likelihood rewards. The message reports the decoder's z-sensitivity against the noise."""
    sig = diag["sigma"]
    sigma_t = (sig["tx"] + sig["ty"] + sig["tz"]) / 3
    sigma_r_deg = (sig["rx"] + sig["ry"] + sig["rz"]) / 3 * 180 / 3.141592653589793
    collapsed = diag["kl"] < kl_floor
    if collapsed and warn:
        msg = (
            f"latent collapse: KL = {diag['kl']:.4f} nats, z moves poses by {diag['z_sensitivity_m'] * 1000:.1f} mm / "
            f"{diag['z_sensitivity_deg']:.3f} deg against a learned noise of {sigma_t:.3f} m / {sigma_r_deg:.2f} deg. "
            "The epistemic score will be (nearly) constant. Use free bits (TrainConfig.free_bits, e.g. 2-4 nats) "
            "or train on a scene with ambiguity."
        )
        # one channel, not two: a warning (filterable by its category, once per call site) and no log record
        # of the same text, which printed the message twice in every `reloc train`
        warnings.warn(msg, LatentCollapseWarning, stacklevel=2)
    return collapsed
