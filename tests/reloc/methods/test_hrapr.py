"""HR-APR: brute-force check of the radius-limited max cosine similarity, ties, and OOD behaviour."""

import numpy as np
import pytest
import torch

from reloc.geometry import make_pose
from reloc.methods import HRAPRMethod, load_method
from reloc.methods.hrapr import HRAPRRegressor


def _brute_force(q_feat, c_hat, bank_feat, bank_pos, radius):
    out = []
    for f, c in zip(q_feat, c_hat):
        best = -1.0
        for g, p in zip(bank_feat, bank_pos):
            if np.linalg.norm(c - p) <= radius:
                best = max(best, float(f @ g / (np.linalg.norm(f) * np.linalg.norm(g))))
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("feature_space", ["raw", "normalized"])
def test_similarity_against_brute_force(feature_space, scenes):
    mcfg, _ = scenes.tiny()
    model = HRAPRRegressor(mcfg, radius=0.3, feature_space=feature_space)
    g = torch.Generator().manual_seed(0)
    bank_feat = torch.randn(50, 256, generator=g)
    bank_pos = torch.rand(50, 3, generator=g)
    model.feature_mean.copy_(torch.randn(256, generator=g))
    model.feature_std.copy_(torch.rand(256, generator=g) + 0.5)
    model.build_bank(bank_feat, make_pose(torch.eye(3).expand(50, 3, 3), bank_pos))
    q_feat = torch.randn(20, 256, generator=g)
    c_hat = torch.cat([torch.rand(15, 3, generator=g), 10 + torch.rand(5, 3, generator=g)])  # last 5: far away
    sim, count = model.similarity(q_feat, make_pose(torch.eye(3).expand(20, 3, 3), c_hat), chunk=16)

    def space(x):
        return model.normalize_features(x) if feature_space == "normalized" else x

    expected = _brute_force(space(q_feat).numpy(), c_hat.numpy(), space(bank_feat).numpy(), bank_pos.numpy(), 0.3)
    np.testing.assert_allclose(sim.numpy(), expected, atol=1e-5)
    assert torch.all(count[15:] == 0) and torch.all(sim[15:] == -1.0)  # no neighbour: the minimum, tied
    assert torch.all(count[:15] > 0) and torch.all(sim[:15] > -1.0)


def test_empty_bank_is_an_error(scenes):
    mcfg, _ = scenes.tiny()
    with pytest.raises(RuntimeError, match="feature bank is empty"):
        HRAPRRegressor(mcfg).similarity(torch.zeros(1, 256), torch.eye(4)[None])


@pytest.fixture(scope="module", params=[0, 1])
def fitted(request, scenes):
    seed = request.param
    mcfg, tcfg = scenes.tiny(seed=seed)
    feats, poses = scenes.latent(256, seed=seed)
    method = HRAPRMethod(radius=0.2)
    method.fit(None, poses, raw_features=feats, train_cfg=tcfg, model_cfg=mcfg)
    return method, seed


def test_uncertainty_is_higher_far_from_the_training_data(fitted, scenes):
    method, seed = fitted
    query, _ = scenes.latent(32, seed=100 + seed)
    far = scenes.noise_features(32, seed=200 + seed)
    p_in, p_out = method.predict(raw_features=query), method.predict(raw_features=far)
    assert p_in.samples is None and p_in.point.shape == (32, 4, 4)
    torch.testing.assert_close(p_in.uncertainty, -p_in.extras["similarity"])
    assert (p_in.extras["neighbours"] > 0).float().mean() >= 0.9  # the scene is covered by the bank
    u_in, u_out = p_in.uncertainty, p_out.uncertainty
    assert (u_out > u_in.max()).float().mean() >= 0.9 and u_out.mean() > u_in.mean() + 0.5


def test_bank_in_checkpoint_and_radius_override(fitted, tmp_path, scenes):
    method, _ = fitted
    path = method.save(tmp_path / "hrapr.pt")
    loaded = load_method(path)
    assert isinstance(loaded, HRAPRMethod) and loaded.radius == 0.2
    assert torch.equal(loaded.model.bank_features, method.model.bank_features)
    query, _ = scenes.latent(8, seed=3)
    a, b = method.predict(raw_features=query), loaded.predict(raw_features=query)
    assert torch.equal(a.uncertainty, b.uncertainty) and torch.equal(a.point, b.point)
    tiny_radius = load_method(path, radius=1e-6)  # nothing within a micrometre: all tied at the minimum
    assert tiny_radius.model.radius == 1e-6
    assert torch.all(tiny_radius.predict(raw_features=query).uncertainty == 1.0)
