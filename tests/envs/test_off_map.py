"""With the bundled model, uncertainty rises away from the mapped trajectory (statistical tests).

Measured on the bundled corridor CVAE (ImageNet EfficientNet-Lite0 features, landmarks 0, N = M = 32;
see docs/environment.md, "`make demo`"): the median uncertainty rises from about -3 nats on the map to the
observation's clip (1e5) by yaw 0.4 rad, pitch 0.3 rad, a lateral offset of 0.5 m and light scale 0.15;
height offsets move it in some placements only. (With the random-feature model of version 0.1 only yaw
and darkness rose.)

The assertions are scale-free (AUROC, Spearman rho, the share above the on-map median), with
margins, over fixed seeds: they hold for any CVAE bundled in ``envs/assets`` whose uncertainty
separates rotated views from mapped ones, not for one model's numbers.
"""

import numpy as np
import pytest
from scipy.stats import spearmanr

from envs.cvae_reloc import CVAERelocEnv
from envs.setup import bundled_checkpoint_path
from reloc.metrics import auroc
from synth_scenes import RenderingUnavailable

pytestmark = pytest.mark.skipif(not bundled_checkpoint_path().exists(), reason="bundled checkpoint missing")


@pytest.fixture(scope="module")
def env():
    e = CVAERelocEnv(n_samples=32, m_samples=32)
    try:
        e.reset(seed=0)
    except RenderingUnavailable as exc:  # pragma: no cover
        pytest.skip(str(exc))
    yield e
    e.close()


def _uncertainties(env, family, level, seed, n):
    out = []
    for rep in range(n):
        _, info = env.reset(seed=10_000 * seed + rep, options={"ood_family": family, "level": level})
        out.append(info["uncertainty"])
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rotated_off_trajectory_is_more_uncertain(env, seed):
    on = np.concatenate([_uncertainties(env, "yaw", 0.0, seed, 12), _uncertainties(env, "lateral", 0.0, seed + 50, 4)])
    off = np.concatenate([_uncertainties(env, "yaw", lv, seed, 8) for lv in (0.8, 1.2, 1.6)])
    labels = np.r_[np.zeros(len(on)), np.ones(len(off))]
    score = auroc(np.r_[on, off], labels)
    assert score > 0.75, (score, np.median(on), np.median(off))
    assert (off > np.median(on)).mean() > 0.6


def test_uncertainty_grows_with_yaw_until_it_saturates(env):
    levels = (0.0, 0.4, 0.8, 1.2, 1.6)
    rows = [(lv, u) for lv in levels for seed in range(3) for u in _uncertainties(env, "yaw", lv, 100 + seed, 6)]
    lv, u = np.array(rows).T
    rho = spearmanr(lv, u).statistic
    assert rho > 0.3, rho
    on, far = u[lv == 0.0], u[lv >= 0.8]
    assert auroc(np.r_[on, far], np.r_[np.zeros(len(on)), np.ones(len(far))]) > 0.75


def test_distance_to_map_is_reported_and_grows(env):
    _, on = env.reset(seed=0, options={"start": "mapped"})
    _, off = env.reset(seed=0, options={"ood_family": "lateral", "level": 1.0})
    _, rot = env.reset(seed=0, options={"ood_family": "yaw", "level": 1.2})
    assert on["distance_to_map_m"] < 0.3 and off["distance_to_map_m"] > 0.8
    assert rot["distance_to_map_deg"] > 60


@pytest.mark.parametrize(("family", "far_level"), [("lateral", 1.0), ("pitch", 0.5), ("light", 0.15)])
def test_every_distinguishable_axis_is_more_uncertain_far_off_the_map(env, family, far_level):
    """3 seeds x 6 placements each side: on the map against the axis's farthest level."""
    for seed in range(3):
        on = _uncertainties(env, family, 1.0 if family == "light" else 0.0, 200 + seed, 6)
        off = _uncertainties(env, family, far_level, 200 + seed, 6)
        score = auroc(np.r_[on, off], np.r_[np.zeros(len(on)), np.ones(len(off))])
        assert score > 0.8, (family, seed, score, np.median(on), np.median(off))
