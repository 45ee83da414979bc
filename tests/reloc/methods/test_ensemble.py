"""reloc/methods/ensemble.py: the decomposition's identities, member 0 = the CVAE of the same seed, checkpoints."""

import pytest
import torch

from reloc.methods import CVAEEnsemble, make_method
from reloc.methods.ensemble import MEMBER_SEED_STRIDE

pytestmark = pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning")


def _fit(scenes, members=3, iterations=40):
    mcfg, tcfg = scenes.tiny(iterations=iterations, seed=5)
    feats, poses = scenes.latent(80, seed=0)
    ens = make_method("cvae-ensemble", members=members, n=8, m=8)
    ens.fit(None, poses, raw_features=feats, train_cfg=tcfg.replace(free_bits=1.0), model_cfg=mcfg)
    return ens, feats, poses, mcfg, tcfg


def test_terms_add_up_and_member_zero_is_the_cvae_of_the_same_seed(scenes):
    ens, feats, poses, mcfg, tcfg = _fit(scenes)
    pred = ens.predict(raw_features=feats[:10], n_samples=9, generator=torch.Generator().manual_seed(0))
    t = {k[len("signal:") :]: v for k, v in pred.extras.items()}
    assert set(t) == {"epistemic", "total", "aleatoric", "paper"}
    torch.testing.assert_close(t["epistemic"], t["total"] - t["aleatoric"])
    assert torch.equal(pred.uncertainty, t["epistemic"]) and pred.samples.shape == (10, 9, 4, 4)
    cvae = make_method("cvae", n=8, m=8)
    cvae.fit(None, poses, raw_features=feats, train_cfg=tcfg.replace(free_bits=1.0), model_cfg=mcfg)
    member0 = ens.model.members[0].state_dict()
    assert all(torch.equal(v, member0[k]) for k, v in cvae.model.state_dict().items())
    other = ens.model.members[1].state_dict()
    assert not all(torch.equal(v, other[k]) for k, v in member0.items() if v.is_floating_point())
    assert MEMBER_SEED_STRIDE > tcfg.seed


def test_identical_members_have_almost_no_epistemic_part(scenes):
    ens, feats, *_ = _fit(scenes, members=2, iterations=20)
    ens.model.members[1].load_state_dict(ens.model.members[0].state_dict())
    pred = ens.predict(raw_features=feats[:16], n_samples=8, generator=torch.Generator().manual_seed(1))
    epi, tot = pred.extras["signal:epistemic"], pred.extras["signal:total"]
    # only the importance sampler's noise remains: the mixture of two equal members is the member
    assert float(epi.abs().median()) < 0.1 * float(tot.abs().median()) + 0.05


def test_checkpoint_round_trip_keeps_the_members_and_not_the_backbone(scenes, tmp_path):
    ens, feats, *_ = _fit(scenes, members=2, iterations=10)
    path = ens.save(tmp_path / "ens.pt")
    state = torch.load(path, weights_only=True)["state_dict"]
    assert not any(".backbone." in k or k.startswith("backbone.") for k in state)
    from reloc.methods import load_method

    back = load_method(path)
    assert isinstance(back, CVAEEnsemble) and back.members == 2
    g = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    a = ens.predict(raw_features=feats[:4], n_samples=4, generator=g())
    b = back.predict(raw_features=feats[:4], n_samples=4, generator=g())
    assert torch.equal(a.uncertainty, b.uncertainty)


def test_bad_options():
    with pytest.raises(ValueError, match="members must be an integer >= 2"):
        CVAEEnsemble(members=1)
    with pytest.raises(ValueError, match="uncertainty must be one of"):
        CVAEEnsemble(uncertainty="mutual")
