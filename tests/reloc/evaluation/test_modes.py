"""reloc/evaluation/modes.py: mode recovery counts samples near any look-alike pose."""

import numpy as np
import pytest

from reloc.evaluation.modes import mode_recovery


def _poses(xs):
    T = np.repeat(np.eye(4)[None], len(xs), 0)
    T[:, 0, 3] = xs
    return T


def test_mode_recovery_counts_samples_near_any_symmetric_pose():
    sym = _poses([0.0, 2.0, 4.0])
    samples = _poses([0.05, 0.1, 2.1, 3.0, 9.0])
    share, covered, k = mode_recovery(samples, sym, tol_m=0.3, tol_deg=10)
    assert share == pytest.approx(3 / 5) and covered == 2 and k == 3


def test_rotation_tolerance_and_shapes():
    sym = _poses([0.0])
    turned = sym.copy()
    a = np.deg2rad(20)
    turned[0, :3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    assert mode_recovery(turned, sym, 0.3, 10)[0] == 0.0 and mode_recovery(turned, sym, 0.3, 30)[0] == 1.0
    with pytest.raises(ValueError, match=r"samples \(S, 4, 4\)"):
        mode_recovery(np.zeros((4, 4)), sym, 0.3, 10)
