"""reloc/benchmark/estimator.py: the score estimator's spread shrinks as N = M grows, on a saved CVAE."""

import numpy as np
import pytest
import torch

from reloc import CVAE, ModelConfig
from reloc.benchmark.estimator import estimator_study
from reloc.geometry import se3_exp
from reloc.methods.bpn import BayesianPoseNet

TINY = ModelConfig(
    backbone="small_cnn",
    freeze_backbone=True,
    image_size=32,
    resize_shorter=32,
    hidden_dim=32,
    num_layers=2,
    skip_layer=1,
)


def _images(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)


def _saved(cls, path, **config):
    with torch.random.fork_rng():
        torch.manual_seed(0)
        model = cls(TINY.replace(**config))
    poses = se3_exp(0.3 * torch.randn(16, 6, generator=torch.Generator().manual_seed(1)))
    model.fit_data_stats(poses, model.raw_features(_images(16, 2)))
    return model.save(path)


@pytest.fixture(scope="module")
def cvae(tmp_path_factory):
    return _saved(CVAE, tmp_path_factory.mktemp("estimator") / "cvae.pt")


def test_the_spread_across_seeds_shrinks_and_the_ranking_settles_as_n_and_m_grow(cvae):
    rows = estimator_study(cvae, _images(6, 3), levels=(2, 64), repeats=4)
    assert [r["N=M"] for r in rows] == [2, 64]
    few, many = rows
    assert 0 < many["sd_across_seeds"] < few["sd_across_seeds"]  # Monte Carlo error falls with the draws
    assert many["spearman_vs_N=M=100"] >= few["spearman_vs_N=M=100"]
    for r in rows:
        assert r["ms_per_image"] > 0 and -1 <= r["spearman_between_two_runs"] <= 1


def test_bad_arguments_and_other_models_are_refused(cvae, tmp_path):
    with pytest.raises(ValueError, match="levels must be integers"):
        estimator_study(cvae, _images(2, 0), levels=(0, 8))
    with pytest.raises(ValueError, match="levels must be integers"):
        estimator_study(cvae, _images(2, 0), levels=())
    with pytest.raises(ValueError, match="repeats must be an integer >= 2"):
        estimator_study(cvae, _images(2, 0), repeats=1)
    other = _saved(BayesianPoseNet, tmp_path / "bpn.pt", dropout=0.1)
    with pytest.raises(ValueError, match="holds a 'bpn' model; the estimator study needs a CVAE"):
        estimator_study(other, _images(2, 0))
