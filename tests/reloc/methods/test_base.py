"""The common method interface (reloc.methods): every registered method fits, predicts, saves, loads."""

import math

import pytest
import torch

from reloc.checkpoint import CheckpointError
from reloc.config import get_preset
from reloc.geometry import make_pose, so3_exp
from reloc.methods import METHODS, CVAEMethod, Prediction, get_method, load_method, make_method
from reloc.methods.base import shared_features

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]

NAMES = ["cvae", "bpn", "rvl", "hrapr"]
OPTIONS = {"cvae": {"n": 8, "m": 8}, "bpn": {}, "rvl": {"train_masks": 2}, "hrapr": {"radius": 0.3}}


def scene(n, seed, size=32):
    """32 px images of sinusoids with phases u in [0, 1]^3; camera centre u metres, rotation from u."""
    u = torch.rand(n, 3, generator=torch.Generator().manual_seed(seed))
    yy, xx = torch.meshgrid(torch.linspace(0, 1, size), torch.linspace(0, 1, size), indexing="ij")
    a, b, c = (u[:, i, None, None] for i in range(3))
    img = torch.stack(
        [
            0.5 + 0.4 * torch.sin(2 * math.pi * (xx + a)),
            0.5 + 0.4 * torch.sin(2 * math.pi * (yy + b)),
            0.5 + 0.4 * torch.cos(2 * math.pi * (xx + yy) * (0.5 + c)),
        ],
        dim=-1,
    )
    poses = make_pose(so3_exp(torch.stack([0.3 * u[:, 1], 0.3 * u[:, 2], u[:, 0]], -1)), u.clone())
    return (img * 255).round().to(torch.uint8).numpy(), poses.numpy()


def configs(iterations=60):
    preset = get_preset("tiny")
    return preset.model, preset.train.replace(iterations=iterations, log_every=30)


@pytest.fixture(scope="module")
def fitted():
    images, poses = scene(48, seed=0)
    mcfg, tcfg = configs()
    out = {}
    for name in NAMES:
        method = make_method(name, **OPTIONS[name])
        result = method.fit(images, poses, train_cfg=tcfg, model_cfg=mcfg)
        assert result.history and result.seconds > 0
        out[name] = method
    return out


@pytest.fixture(scope="module")
def query():
    return scene(6, seed=1)[0]


def _predict(method, images, seed=0, **kw):
    return method.predict(images, n_samples=10, generator=torch.Generator().manual_seed(seed), **kw)


def test_registry_holds_the_methods_and_their_combinations_in_order():
    assert list(METHODS) == [*NAMES, "cvae+hrapr", "cvae+hrapr-learned", "cvae-ensemble"]
    for name in METHODS:
        cls = get_method(name)
        assert cls.name == name and isinstance(make_method(name), cls)
        assert (cls.model_class is None) == bool(cls.components)
        if cls.model_class is not None:
            assert cls.model_class.kind == name  # checkpoints store the method name as their kind
    with pytest.raises(ValueError, match=r"unknown uncertainty method 'posenet'; known methods: cvae, bpn, rvl, hrapr"):
        get_method("posenet")


@pytest.mark.parametrize("name", NAMES)
def test_prediction_shapes_and_values(fitted, query, name):
    pred = _predict(fitted[name], query)
    assert isinstance(pred, Prediction) and len(pred) == 6
    assert pred.point.shape == (6, 4, 4) and pred.uncertainty.shape == (6,)
    assert torch.isfinite(pred.uncertainty).all() and torch.isfinite(pred.point).all()
    R = pred.point[:, :3, :3]
    torch.testing.assert_close(R.transpose(-1, -2) @ R, torch.eye(3).expand(6, 3, 3), atol=1e-4, rtol=0)
    if name == "hrapr":
        assert pred.samples is None
    else:
        assert pred.samples.shape == (6, 10, 4, 4)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_outputs(fitted, query, name):
    a, b, c = _predict(fitted[name], query, 0), _predict(fitted[name], query, 0), _predict(fitted[name], query, 1)
    assert torch.equal(a.point, b.point) and torch.equal(a.uncertainty, b.uncertainty)
    if name != "hrapr":
        assert torch.equal(a.samples, b.samples) and not torch.equal(a.samples, c.samples)


@pytest.mark.parametrize("name", NAMES)
def test_fit_is_seeded(query, name):
    images, poses = scene(16, seed=3)
    mcfg, tcfg = configs(iterations=10)
    preds = []
    for _ in range(2):
        method = make_method(name, **OPTIONS[name])
        method.fit(images, poses, train_cfg=tcfg, model_cfg=mcfg)
        preds.append(_predict(method, query))
    assert torch.equal(preds[0].point, preds[1].point) and torch.equal(preds[0].uncertainty, preds[1].uncertainty)


@pytest.mark.parametrize("name", NAMES)
def test_save_load_round_trip(fitted, query, name, tmp_path):
    method = fitted[name]
    path = method.save(tmp_path / f"{name}.pt", meta={"note": "test"})
    for loaded in (load_method(path), get_method(name).load(path)):
        assert type(loaded) is type(method) and loaded.options() == method.options()
        a, b = _predict(method, query), _predict(loaded, query)
        assert torch.equal(a.point, b.point) and torch.equal(a.uncertainty, b.uncertainty)


def test_load_checks_the_kind(fitted, tmp_path):
    path = fitted["bpn"].save(tmp_path / "bpn.pt")
    with pytest.raises(CheckpointError, match="'bpn' model"):
        CVAEMethod.load(path)
    assert load_method(path, passes=4).passes == 4  # options given to load override the stored ones


@pytest.mark.parametrize("name", ["cvae", "bpn", "hrapr"])
def test_shared_features_give_the_same_predictions(fitted, query, name):
    method = fitted[name]
    assert method.accepts_features
    raw = method.raw_features(query)
    a, b = (
        _predict(method, query),
        method.predict(raw_features=raw, n_samples=10, generator=torch.Generator().manual_seed(0)),
    )
    torch.testing.assert_close(a.point, b.point)
    torch.testing.assert_close(a.uncertainty, b.uncertainty)


def test_shared_features_are_what_every_fitted_method_computes(fitted, query):
    """One extraction serves every method trained with the model config: the same seeded frozen backbone."""
    mcfg, _ = configs()
    train, test = scene(5, seed=2)[0], query
    raw_train, raw_test = shared_features(mcfg, train, test)
    assert raw_train.shape[0] == 5 and raw_test.shape[0] == len(query)
    for name in ("cvae", "bpn", "hrapr"):
        torch.testing.assert_close(raw_test, fitted[name].raw_features(test), rtol=0, atol=0)
    state = torch.random.get_rng_state()
    shared_features(mcfg, test)
    assert torch.equal(state, torch.random.get_rng_state())  # the global RNG is left alone
    assert shared_features(mcfg.replace(freeze_backbone=False), test) is None


def test_what_the_runs_read_from_a_method_class_is_valid():
    """The class attributes the runs read (reloc.registry.default_methods, the benchmarks, reloc evaluate)
    name real constructor options, so that reading them can never build a method with an unknown option."""
    for name in METHODS:
        cls = get_method(name)
        options = cls.default_options()
        assert set(cls.benchmark_options) <= set(options), name
        assert set(cls.sample_count_options) <= {"n", "m"} & set(options), name
        make_method(name, **cls.benchmark_options)
    assert get_method("cvae").sample_count_options == get_method("cvae-ensemble").sample_count_options == ("n", "m")
    assert [n for n in METHODS if get_method(n).needs_ood_labels] == ["cvae+hrapr-learned"]


def test_batching_does_not_change_deterministic_outputs(fitted, query):
    method = fitted["hrapr"]
    full = method.predict(query)
    method.batch_size = 4
    try:
        torch.testing.assert_close(method.predict(query).uncertainty, full.uncertainty)
    finally:
        method.batch_size = 64


def test_cvae_uncertainty_is_minus_the_epistemic_score(fitted, query):
    method = fitted["cvae"]
    pred = _predict(method, query)
    torch.testing.assert_close(pred.uncertainty, -pred.extras["score"])
    score = method.model.epistemic_score(query, n=8, m=8, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(
        method.predict(query, n_samples=8, generator=torch.Generator().manual_seed(0)).uncertainty, -score
    )


def test_cvae_score_splits_into_exact_likelihood_and_agreement_gap(fitted, query):
    """-score = -exact + gap, for the registry's variants (uncertainty=...) and as the signals of one call."""
    base = fitted["cvae"]
    preds = {}
    for kind in ("score", "exact", "gap", "cycle"):
        variant = make_method("cvae", n=8, m=8, uncertainty=kind)
        variant.model = base.model
        preds[kind] = _predict(variant, query).uncertainty
    torch.testing.assert_close(preds["score"], _predict(base, query).uncertainty)  # the default is unchanged
    torch.testing.assert_close(preds["score"], preds["exact"] + preds["gap"], rtol=1e-5, atol=1e-4)
    assert (preds["cycle"] >= 0).all() and torch.isfinite(preds["exact"]).all()
    both = make_method("cvae", n=8, m=8, signals=True)
    both.model = base.model
    pred = _predict(both, query)
    torch.testing.assert_close(pred.uncertainty, preds["score"])
    for kind in ("exact", "gap", "cycle"):
        torch.testing.assert_close(pred.extras[f"signal:{kind}"], preds[kind])
    with pytest.raises(ValueError, match="uncertainty must be one of score, exact, gap, cycle, got 'nll'"):
        make_method("cvae", uncertainty="nll")


def test_bad_inputs(fitted, query):
    images, poses = scene(8, seed=2)
    mcfg, tcfg = configs(iterations=2)
    bad = poses.copy()
    bad[2, 1, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        make_method("bpn").fit(images, bad, train_cfg=tcfg, model_cfg=mcfg)
    with pytest.raises(ValueError, match=r"got 7 poses for 8 images"):
        make_method("bpn").fit(images, poses[:7], train_cfg=tcfg, model_cfg=mcfg)
    not_rot = poses.copy()
    not_rot[0, :3, :3] *= 2
    with pytest.raises(ValueError, match="proper rotation"):
        make_method("hrapr").fit(images, not_rot, train_cfg=tcfg, model_cfg=mcfg)
    with pytest.raises(ValueError, match=r"images must be"):
        make_method("cvae").fit(images[..., 0], poses, train_cfg=tcfg, model_cfg=mcfg)
    with pytest.raises(RuntimeError, match="call fit"):
        make_method("bpn").predict(query)
    with pytest.raises(ValueError, match=r"raw_features must have shape \(B, 256\)"):
        fitted["bpn"].predict(raw_features=torch.zeros(2, 5))
    with pytest.raises(ValueError, match="n_samples"):
        fitted["cvae"].predict(query, n_samples=0)
    with pytest.raises(ValueError, match="needs images"):
        fitted["rvl"].predict(raw_features=torch.zeros(2, 256))
    with pytest.raises(ValueError, match="unknown uncertainty"):
        make_method("bpn", uncertainty="entropy")
    with pytest.raises(ValueError, match="unknown option passes for method .hrapr.; valid options: radius"):
        make_method("hrapr", passes=3)
