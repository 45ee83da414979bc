"""Bayesian PoseNet through the method interface: uncertainty rises far from the training data."""

import pytest
import torch

from reloc.methods import BPNMethod


@pytest.fixture(scope="module", params=[0, 1])
def fitted(request, scenes):
    seed = request.param
    mcfg, tcfg = scenes.tiny(seed=seed)
    feats, poses = scenes.latent(256, seed=seed)
    method = BPNMethod()
    method.fit(None, poses, raw_features=feats, train_cfg=tcfg, model_cfg=mcfg)
    return method, seed


@pytest.mark.parametrize("mode", ["nll", "variance", "rotation_variance"])
def test_uncertainty_is_higher_far_from_the_training_data(fitted, mode, scenes):
    method, seed = fitted
    method.uncertainty = mode
    try:
        query, _ = scenes.latent(32, seed=100 + seed)
        far = scenes.noise_features(32, seed=200 + seed)
        u_in = method.predict(raw_features=query, n_samples=50, generator=torch.Generator().manual_seed(0)).uncertainty
        u_out = method.predict(raw_features=far, n_samples=50, generator=torch.Generator().manual_seed(0)).uncertainty
    finally:
        method.uncertainty = "nll"
    assert torch.isfinite(u_in).all() and torch.isfinite(u_out).all()
    assert (u_out > u_in.median()).float().mean() >= 0.9
    if mode == "nll":  # nats; in-distribution spread of u is ~2
        assert u_out.mean() > u_in.mean() + 3.0
    else:
        assert u_out.mean() > 2 * u_in.mean()


def test_dropout_rate_and_passes(fitted, scenes):
    method, _ = fitted
    assert method.model.config.dropout == 0.1
    query, _ = scenes.latent(4, seed=7)
    pred = method.predict(raw_features=query, n_samples=12, generator=torch.Generator().manual_seed(0))
    assert pred.samples.shape == (4, 12, 4, 4)
    assert not torch.equal(pred.samples[:, 0], pred.samples[:, 1])  # dropout is on at test time
    method.passes = 5
    try:
        assert method.predict(raw_features=query, n_samples=12).samples.shape == (4, 5, 4, 4)
    finally:
        method.passes = None
