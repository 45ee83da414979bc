"""Mean pose and pass uncertainty (reloc.baselines.passes): known values and invariances."""

import math

import numpy as np
import pytest
import torch

from reloc.geometry import make_pose, pose_compose, rotation_error_deg, se3_exp, so3_exp, translation_error
from reloc.methods.passes import mean_pose, pass_uncertainty, tangent_gaussian

_LOG_2PI = math.log(2 * math.pi)


def _random_pose(g, n=()):
    return se3_exp(torch.randn(*n, 6, generator=g, dtype=torch.float64))


def _cloud(g, B=3, T=40, scale=0.05):
    centre = _random_pose(g, (B,))
    xi = scale * torch.randn(B, T, 6, generator=g, dtype=torch.float64)
    return pose_compose(centre[:, None], se3_exp(xi)), centre


def test_mean_of_identical_passes_is_that_pose():
    g = torch.Generator().manual_seed(0)
    T0 = _random_pose(g, (2,))
    passes = T0[:, None].expand(2, 5, 4, 4)
    torch.testing.assert_close(mean_pose(passes), T0, atol=1e-10, rtol=0)
    u, _ = pass_uncertainty(passes, "nll", ridge=1e-6)
    torch.testing.assert_close(u, torch.full((2,), 0.5 * (6 * _LOG_2PI + 6 * math.log(1e-6)), dtype=u.dtype))
    assert torch.all(pass_uncertainty(passes, "variance")[0] == 0)


def test_mean_of_symmetric_rotations_is_the_centre():
    g = torch.Generator().manual_seed(1)
    centre = _random_pose(g, (1,))
    omega = 0.4 * torch.randn(1, 10, 3, generator=g, dtype=torch.float64)
    R = torch.cat([so3_exp(omega), so3_exp(-omega)], 1)
    passes = pose_compose(centre[:, None], make_pose(R, torch.zeros(1, 20, 3, dtype=torch.float64)))
    m = mean_pose(passes)
    assert rotation_error_deg(m, centre).item() < 1e-6
    assert translation_error(m, centre).item() < 1e-9


def test_nll_formula_against_numpy():
    g = torch.Generator().manual_seed(2)
    passes, _ = _cloud(g)
    mu, cov, mean = tangent_gaussian(passes, ridge=1e-6)
    u, m = pass_uncertainty(passes, "nll", ridge=1e-6)
    torch.testing.assert_close(m, mean)
    for b in range(passes.shape[0]):
        xi = torch.linalg.matrix_power(mean[b], -1)[None] @ passes[b]
        from reloc.geometry import se3_log

        xi = se3_log(xi).numpy()
        C = np.cov(xi.T) + 1e-6 * np.eye(6)
        np.testing.assert_allclose(cov[b].numpy(), C, rtol=1e-8, atol=1e-12)
        d = xi.mean(0)
        expected = 0.5 * (6 * _LOG_2PI + np.linalg.slogdet(C)[1] + d @ np.linalg.solve(C, d))
        assert abs(u[b].item() - expected) < 1e-8
        assert abs(d @ np.linalg.solve(C, d)) < 1e-3  # the mean pose sits at the centre of the cloud


def test_translation_scaling_adds_three_log_k():
    g = torch.Generator().manual_seed(3)
    d = 0.1 * torch.randn(1, 50, 3, generator=g, dtype=torch.float64)
    R = so3_exp(torch.randn(1, 1, 3, generator=g, dtype=torch.float64)).expand(1, 50, 3, 3)
    u1, _ = pass_uncertainty(make_pose(R, d + 1.0), "nll", ridge=1e-12)
    u3, _ = pass_uncertainty(make_pose(R, 3 * d + 1.0), "nll", ridge=1e-12)
    assert abs((u3 - u1).item() - 3 * math.log(3)) < 1e-6
    v1, _ = pass_uncertainty(make_pose(R, d), "variance")
    torch.testing.assert_close(v1, d[0].var(0).sum()[None])
    assert pass_uncertainty(make_pose(R, d), "rotation_variance")[0].item() < 1e-5  # ridge only


def test_invariant_to_a_change_of_world_frame():
    g = torch.Generator().manual_seed(4)
    passes, _ = _cloud(g, scale=0.2)
    A = _random_pose(g)
    moved = pose_compose(A, passes)
    for mode in ("nll", "variance", "rotation_variance"):
        u, m = pass_uncertainty(passes, mode)
        u2, m2 = pass_uncertainty(moved, mode)
        torch.testing.assert_close(u2, u, atol=1e-8, rtol=1e-8)
        torch.testing.assert_close(m2, pose_compose(A, m), atol=1e-9, rtol=0)


def test_wider_cloud_is_more_uncertain():
    g = torch.Generator().manual_seed(5)
    narrow, _ = _cloud(g, scale=0.01)
    wide, _ = _cloud(torch.Generator().manual_seed(5), scale=0.1)
    for mode in ("nll", "variance", "rotation_variance"):
        assert torch.all(pass_uncertainty(wide, mode)[0] > pass_uncertainty(narrow, mode)[0])


def test_bad_inputs():
    T = torch.eye(4).expand(2, 3, 4, 4)
    with pytest.raises(ValueError, match=r"\(B, T, 4, 4\)"):
        pass_uncertainty(torch.eye(4).expand(2, 4, 4))
    with pytest.raises(ValueError, match="at least 2 passes"):
        pass_uncertainty(T[:, :1])
    with pytest.raises(ValueError, match="unknown pass uncertainty"):
        pass_uncertainty(T, "entropy")
    bad = T.clone()
    bad[0, 0, 0, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        pass_uncertainty(bad)
