import math

import pytest
import torch

from reloc.config import TrainConfig
from reloc.latent import posterior_from_params
from reloc.noise import CholeskyNoise


@pytest.mark.parametrize("D", [2, 3])
def test_posterior_log_prob_and_kl_match_torch(D):
    g = torch.Generator().manual_seed(0)
    n = 2 + 2 + 1 if D == 2 else D + D * (D + 1) // 2
    q = posterior_from_params(torch.randn(5, n, generator=g), D, (-12.0, 6.0))
    cov = q.covariance
    ref = torch.distributions.MultivariateNormal(q.mu, covariance_matrix=cov)
    z = torch.randn(5, 7, D, generator=g)
    assert torch.allclose(q.log_prob(z), ref.log_prob(z.transpose(0, 1)).T, atol=1e-4)
    prior = torch.distributions.MultivariateNormal(torch.zeros(D), torch.eye(D))
    assert torch.allclose(q.kl_to_standard_normal(), torch.distributions.kl_divergence(ref, prior), atol=1e-4)
    assert torch.allclose(q.log_det, torch.logdet(cov), atol=1e-4)


def test_rsample_has_the_posterior_covariance():
    q = posterior_from_params(torch.tensor([[0.5, -1.0, math.log(0.5), math.log(2.0), 0.7]]), 2, (-12.0, 6.0))
    eps = torch.randn(1, 200_000, 2, generator=torch.Generator().manual_seed(1))
    z = q.rsample(eps)[0]
    assert torch.allclose(z.mean(0), q.mu[0], atol=0.02)
    assert torch.allclose(torch.cov(z.T), q.covariance[0], atol=0.03)


def test_cholesky_noise_log_prob_matches_torch():
    noise = CholeskyNoise(6, 0.3)
    with torch.no_grad():
        noise.offdiag.normal_(0, 0.1, generator=torch.Generator().manual_seed(0))
    xi = torch.randn(4, 3, 6)
    ref = torch.distributions.MultivariateNormal(torch.zeros(6), scale_tril=noise.cholesky().detach())
    assert torch.allclose(noise.log_prob(xi), ref.log_prob(xi), atol=1e-5)
    assert torch.allclose(noise.sigma_per_dof(), torch.sqrt(torch.diagonal(noise.covariance())))
    with pytest.raises(ValueError, match=r"\(4, 5\)"):
        noise.log_prob(torch.zeros(4, 5))


def test_kl_warmup_schedule_follows_the_paper():
    cfg = TrainConfig()  # paper: 0 for 10k iterations, then linear ramp over 10k
    assert cfg.kl_weight(0) == 0 and cfg.kl_weight(9_999) == 0
    assert cfg.kl_weight(15_000) == pytest.approx(0.5, abs=1e-3)
    assert cfg.kl_weight(20_000) == 1 and cfg.kl_weight(29_999) == 1
    assert (cfg.iterations, cfg.batch_size, cfg.lr, cfg.weight_decay, cfg.mc_samples) == (30_000, 128, 1e-4, 1e-2, 100)


def test_config_validation_names_the_problem():
    from reloc.config import ModelConfig, get_preset

    with pytest.raises(ValueError, match="free_bits"):
        TrainConfig(free_bits=-1)
    with pytest.raises(ValueError, match="skip_layer"):
        ModelConfig(num_layers=2, skip_layer=3)
    with pytest.raises(ValueError, match="unknown preset"):
        get_preset("gpu-monster")
    assert ModelConfig.from_dict(ModelConfig().to_dict()) == ModelConfig()


def test_heteroscedastic_noise_starts_homoscedastic_and_matches_torch_per_image():
    from reloc.noise import HeteroscedasticNoise

    g = torch.Generator().manual_seed(2)
    noise = HeteroscedasticNoise(feature_dim=5, dim=6, init_sigma=0.3)
    base = CholeskyNoise(6, 0.3)
    with torch.no_grad():
        noise.offdiag.normal_(0, 0.1, generator=g)
        base.offdiag.copy_(noise.offdiag)
    feats, xi = torch.randn(4, 5, generator=g), torch.randn(4, 3, 6, generator=g)
    assert torch.allclose(noise.log_prob(xi, feats), base.log_prob(xi), atol=1e-5)  # zero head = the paper's model
    with torch.no_grad():
        noise.head.weight.normal_(0, 0.5, generator=g)
    s = noise.log_scale(feats)
    assert s.abs().max() > 0.1 and s.abs().max() < noise.max_log_scale
    for b in range(4):
        L_b = torch.diag(torch.exp(s[b])) @ noise.cholesky()
        ref = torch.distributions.MultivariateNormal(torch.zeros(6), scale_tril=L_b.detach())
        assert torch.allclose(noise.log_prob(xi, feats)[b], ref.log_prob(xi[b]), atol=1e-4)
        assert torch.allclose(noise.sigma_per_dof(feats)[b], torch.sqrt(torch.diagonal(L_b @ L_b.T)), atol=1e-5)
    with pytest.raises(ValueError, match="needs the image features"):
        noise.log_prob(xi)
    with pytest.raises(ValueError, match=r"features must have shape \(4, F\)"):
        noise.log_prob(xi, feats[:3])


def test_model_option_validation_names_the_problem():
    from reloc.config import ModelConfig

    with pytest.raises(ValueError, match="noise_model"):
        ModelConfig(noise_model="gaussian")
    with pytest.raises(ValueError, match="latent_components"):
        ModelConfig(latent_components=1)
    with pytest.raises(ValueError, match="z_fourier_features"):
        ModelConfig(z_fourier_features=-2)
