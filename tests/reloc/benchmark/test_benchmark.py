import numpy as np
import pytest

from reloc.benchmark import BenchmarkConfig, _saturation_level, mode_recovery


def _poses(xs):
    T = np.repeat(np.eye(4)[None], len(xs), 0)
    T[:, 0, 3] = xs
    return T


def test_mode_recovery_counts_samples_near_any_symmetric_pose():
    sym = _poses([0.0, 2.0, 4.0])
    samples = _poses([0.05, 0.1, 2.1, 3.0, 9.0])
    share, covered, k = mode_recovery(samples, sym, tol_m=0.3, tol_deg=10)
    assert share == pytest.approx(3 / 5)
    assert covered == 2 and k == 3


def test_saturation_level():
    levels = np.arange(6.0)
    assert _saturation_level(levels, np.array([0, 1, 2, 3, 3, 3.0])) == 3.0
    assert _saturation_level(levels, np.arange(6.0)) is None


def test_config_validation():
    with pytest.raises(ValueError, match="unknown benchmark families"):
        BenchmarkConfig(families=("moon",))
    with pytest.raises(ValueError, match="unknown methods"):
        BenchmarkConfig(methods=("magic",))
    q = BenchmarkConfig.quick()
    assert q.seeds == (0,) and q.families == ("corridor",)
