"""RVL through the method interface: pixel dropout passes, uncertainty rises on noise images."""

import pytest
import torch

from reloc.methods import RVLMethod


def _fit(scenes, seed):
    mcfg, tcfg = scenes.tiny(seed=seed)
    images, poses = scenes.images(96, seed=0)
    method = RVLMethod(train_masks=16)
    method.fit(images, poses, train_cfg=tcfg, model_cfg=mcfg)
    return method


@pytest.fixture(scope="module")
def fitted(scenes):
    return _fit(scenes, 0)


def test_uncertainty_is_higher_on_noise_images(fitted, scenes):
    # RVL's signal is weak (in-distribution spread of u ~1.1 nats): two training seeds, pooled margin
    query, _ = scenes.images(32, seed=100)
    far = scenes.noise_images(32, seed=200)
    gaps = []
    for method in (fitted, _fit(scenes, 1)):
        u_in = method.predict(query, n_samples=30, generator=torch.Generator().manual_seed(0)).uncertainty
        u_out = method.predict(far, n_samples=30, generator=torch.Generator().manual_seed(0)).uncertainty
        assert torch.isfinite(u_in).all() and torch.isfinite(u_out).all()
        assert (u_out > u_in.median()).float().mean() >= 0.7
        gaps.append(float(u_out.mean() - u_in.mean()))
    assert min(gaps) > 0.15 and sum(gaps) / 2 > 0.4  # nats


def test_passes_go_through_the_backbone(fitted, scenes):
    query, _ = scenes.images(3, seed=5)
    g = torch.Generator().manual_seed(0)
    fitted.chunk = 7  # chunking the (B * T) backbone rows does not change shapes
    try:
        pred = fitted.predict(query, n_samples=10, generator=g)
    finally:
        fitted.chunk = 256
    assert pred.samples.shape == (3, 10, 4, 4)
    assert not torch.equal(pred.samples[:, 0], pred.samples[:, 1])
    model = fitted.model
    raw = model.dropped_raw_features(query, 4, generator=torch.Generator().manual_seed(1))
    assert raw.shape == (3, 4, model.feature_dim) and not torch.equal(raw[:, 0], raw[:, 1])
    x = model.preprocess(query)
    dropped = model.drop_pixels(x, torch.Generator().manual_seed(2))
    zeroed = (dropped == 0).all(1) & (x != 0).any(1)
    assert 0.05 < zeroed.float().mean() < 0.15  # ~10 % of the pixels, all channels together
    assert torch.equal(dropped[:, :, ~zeroed[0]][0], x[:, :, ~zeroed[0]][0])


def test_rvl_needs_images(fitted):
    with pytest.raises(ValueError, match="needs images"):
        fitted.predict(raw_features=torch.zeros(2, fitted.feature_dim))
    with pytest.raises(ValueError, match="needs images"):
        RVLMethod().fit(None, torch.eye(4).expand(4, 4, 4), raw_features=torch.zeros(4, 256))
