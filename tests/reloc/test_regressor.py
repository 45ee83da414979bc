"""The shared pose regressor, BPN's MC-dropout head, train_model and the checkpoint kinds."""

import pytest
import torch

from reloc.checkpoint import load_checkpoint
from reloc.geometry import translation_error
from reloc.methods import BayesianPoseNet, HRAPRRegressor, RVLRegressor
from reloc.model import CVAE
from reloc.registry import model_class
from reloc.regressor import PoseRegressor
from reloc.training import train_model


def test_same_architecture_as_the_cvae_decoder(scenes):
    mcfg, _ = scenes.tiny()
    reg, cvae = PoseRegressor(mcfg), CVAE(mcfg)
    assert [tuple(layer.weight.shape) for layer in reg.mlp.layers][1:] == [
        tuple(layer.weight.shape) for layer in cvae.decoder.layers
    ][1:]
    assert reg.mlp.layers[0].in_features == cvae.feature_dim  # feature only, no z
    assert reg.mlp.out.out_features == 9 and reg.mlp.skip_layer == cvae.decoder.skip_layer
    assert reg.noise.log_diag.shape == (6,) and reg.noise.offdiag.shape == (15,)


def test_feature_statistics_and_training_reduce_the_loss(scenes):
    mcfg, tcfg = scenes.tiny(iterations=200)
    feats, poses = scenes.latent(128, seed=0)
    model = PoseRegressor(mcfg)
    result = train_model(model, poses, raw_features=feats, cfg=tcfg.replace(log_every=50), progress=False)
    torch.testing.assert_close(model.feature_mean, feats.mean(0))
    torch.testing.assert_close(model.feature_std, feats.std(0))
    nll = [h["nll"] for h in result.history]
    assert len(nll) == 4 and nll[-1] < nll[0]
    err = translation_error(model.predict_poses(features=model.normalize_features(feats)), poses)
    assert err.median() < 0.1  # scene is 1 m across


def test_training_is_seeded(scenes):
    mcfg, tcfg = scenes.tiny(iterations=30)
    feats, poses = scenes.latent(64, seed=1)
    states = []
    for _ in range(2):
        torch.manual_seed(0)  # the MLP initialisation (the backbone is seeded by its config)
        model = BayesianPoseNet(mcfg.replace(dropout=0.1))
        train_model(model, poses, raw_features=feats, cfg=tcfg, progress=False)
        states.append(model.state_dict())
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])


def test_dropout_passes_differ_only_for_bpn(scenes):
    mcfg, _ = scenes.tiny()
    feats = torch.randn(4, 256, generator=torch.Generator().manual_seed(0))
    det = PoseRegressor(mcfg).eval()
    passes = det.sample_passes(features=feats, passes=8, generator=torch.Generator().manual_seed(0))
    assert passes.shape == (4, 8, 4, 4) and torch.equal(passes, passes[:, :1].expand_as(passes))
    torch.testing.assert_close(passes[:, 0], det.predict_poses(features=feats))

    bpn = BayesianPoseNet(mcfg.replace(dropout=0.1)).eval()
    p1 = bpn.sample_passes(features=feats, passes=8, generator=torch.Generator().manual_seed(0))
    p2 = bpn.sample_passes(features=feats, passes=8, generator=torch.Generator().manual_seed(0))
    p3 = bpn.sample_passes(features=feats, passes=8, generator=torch.Generator().manual_seed(1))
    assert torch.equal(p1, p2) and not torch.equal(p1, p3)
    t = p1[..., :3, 3]
    assert (t[:, 1:] - t[:, :1]).abs().amax((1, 2)).min() > 0  # every image's passes differ
    # eval-mode deterministic prediction has no dropout
    torch.testing.assert_close(bpn.predict_poses(features=feats), bpn.predict_poses(features=feats))


def test_bpn_needs_dropout(scenes):
    mcfg, _ = scenes.tiny()
    with pytest.raises(ValueError, match="dropout > 0"):
        BayesianPoseNet(mcfg)


def test_train_model_rejects_bad_inputs(scenes):
    mcfg, tcfg = scenes.tiny(iterations=2)
    feats, poses = scenes.latent(16, seed=0)
    model = PoseRegressor(mcfg)
    bad = poses.clone()
    bad[3, 0, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        train_model(model, bad, raw_features=feats, cfg=tcfg, progress=False)
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        train_model(model, poses[:, :3], raw_features=feats, cfg=tcfg, progress=False)
    with pytest.raises(ValueError, match=r"raw_features must have shape \(16, F\), got \(15, 256\)"):
        train_model(model, poses, raw_features=feats[:15], cfg=tcfg, progress=False)
    with pytest.raises(ValueError, match="frozen backbone"):
        train_model(
            PoseRegressor(mcfg.replace(freeze_backbone=False)), poses, raw_features=feats, cfg=tcfg, progress=False
        )
    images, _ = scenes.images(16, seed=0)
    with pytest.raises(ValueError, match="pass images"):
        train_model(RVLRegressor(mcfg), poses, raw_features=feats, cfg=tcfg, progress=False)
    with pytest.raises(ValueError, match="got 15 images for 16 poses"):
        train_model(model, poses, images=images[:15], cfg=tcfg, progress=False)


@pytest.mark.parametrize("cls", [BayesianPoseNet, RVLRegressor, HRAPRRegressor])
def test_checkpoint_round_trip(cls, tmp_path, scenes):
    mcfg, tcfg = scenes.tiny(iterations=20)
    mcfg = mcfg.replace(dropout=0.1 if cls is BayesianPoseNet else 0.0)
    images, poses = scenes.images(24, seed=2)
    model = cls(mcfg)
    assert model_class(model.kind) is cls
    train_model(model, poses, images=images, cfg=tcfg, progress=False)
    if cls is HRAPRRegressor:
        model.build_bank(model.raw_features(images), poses)
    path = model.save(tmp_path / f"{model.kind}.pt")
    loaded = load_checkpoint(path)
    assert type(loaded) is cls and loaded.init_kwargs == model.init_kwargs
    assert not any(k.startswith("backbone.") for k in torch.load(path, weights_only=True)["state_dict"])
    model.eval()
    if cls is HRAPRRegressor:
        a, b = model.predict_with_uncertainty(images), loaded.predict_with_uncertainty(images)
    else:
        a = model.sample_passes(images, generator=torch.Generator().manual_seed(0), passes=5)
        b = loaded.sample_passes(images, generator=torch.Generator().manual_seed(0), passes=5)
        a, b = [a], [b]
    for x, y in zip(a, b):
        assert torch.equal(x, y)
