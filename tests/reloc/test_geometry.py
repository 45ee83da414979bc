"""Property tests for :mod:`reloc.geometry` (SO(3)/SE(3) maps, rotation parametrizations, pose errors).

Reference values come from scipy (``Rotation``, ``expm``, ``logm``) or from closed-form identities,
never from the function under test. Every random input uses a fixed-seed ``torch.Generator``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation

from reloc import geometry as G

F32, F64 = torch.float32, torch.float64
DTYPES = [pytest.param(F32, id="f32"), pytest.param(F64, id="f64")]
DEVICES = [
    pytest.param("cpu", id="cpu"),
    pytest.param(
        "cuda", id="cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA not available")
    ),
]
PI = math.pi


# --------------------------------------------------------------------------------------------
# helpers (all random data is generated in float64 on the CPU, then cast)


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def randn(*shape: int, g: torch.Generator) -> torch.Tensor:
    return torch.randn(*shape, generator=g, dtype=F64)


def rand_axes(n: int, g: torch.Generator) -> torch.Tensor:
    a = randn(n, 3, g=g)
    return a / a.norm(dim=-1, keepdim=True)


def rand_rotvecs(n: int, g: torch.Generator, max_angle: float = PI - 1e-3) -> torch.Tensor:
    angles = torch.rand(n, 1, generator=g, dtype=F64) * max_angle
    return rand_axes(n, g) * angles


def rand_rotations(shape: tuple[int, ...], g: torch.Generator) -> torch.Tensor:
    """Uniform rotations built by scipy (independent of the code under test), float64."""
    n = int(np.prod(shape)) if shape else 1
    q = randn(n, 4, g=g).numpy()
    R = torch.from_numpy(Rotation.from_quat(q).as_matrix())
    return R.reshape(*shape, 3, 3)


def rand_poses(shape: tuple[int, ...], g: torch.Generator, t_scale: float = 3.0) -> torch.Tensor:
    R = rand_rotations(shape, g)
    t = t_scale * randn(*shape, 3, g=g)
    T = torch.zeros(*shape, 4, 4, dtype=F64)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1
    return T


def hat_np(w: np.ndarray) -> np.ndarray:
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def twist_matrix(xi: np.ndarray) -> np.ndarray:
    """4x4 twist [[hat(phi), rho], [0, 0]] with xi = (rho, phi), translation first."""
    m = np.zeros((4, 4))
    m[:3, :3] = hat_np(xi[3:])
    m[:3, 3] = xi[:3]
    return m


def canonical_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    return np.where(q_xyzw[..., 3:] < 0, -q_xyzw, q_xyzw)


def assert_close(actual: torch.Tensor, expected, atol: float, rtol: float = 0.0) -> None:
    expected = torch.as_tensor(expected, dtype=F64)
    err = (actual.detach().to("cpu", F64) - expected).abs()
    bound = atol + rtol * expected.abs()
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    assert bool((err <= bound).all()), f"max abs err {err.max().item():.3e} (atol {atol:g}, rtol {rtol:g})"


def assert_rel_close(actual: torch.Tensor, expected: torch.Tensor, rel: float) -> None:
    """|actual - expected| <= rel * |expected| per vector (meaningful for tiny vectors too)."""
    err = (actual.detach().to("cpu", F64) - expected).norm(dim=-1)
    bound = rel * expected.norm(dim=-1) + 1e-300
    assert bool((err <= bound).all()), f"max rel err {(err / (bound / rel)).max().item():.3e} > {rel:g}"


def assert_orthonormal(R: torch.Tensor, atol: float) -> None:
    R = R.detach().to("cpu", F64)
    eye = torch.eye(3, dtype=F64).expand_as(R)
    assert_close(R.transpose(-1, -2) @ R, eye, atol=atol)
    assert_close(torch.linalg.det(R), torch.ones(R.shape[:-2], dtype=F64), atol=atol)


# Angles exercising both sides of the Taylor thresholds (1e-2 in f64, 1e-1 in f32), both sides of
# the near-pi branch switch of so3_log (sin(theta) = 0.5 <=> theta = 150 deg = 2.618 rad) and the
# limits at 0 and pi.
ANGLES_F64 = [
    0.0,
    1e-9,
    1e-6,
    1e-4,
    1e-3,
    0.0099,
    0.0101,
    0.099,
    0.101,
    0.5,
    1.0,
    2.0,
    2.61,
    2.63,
    PI - 1e-2,
    PI - 1e-3,
    PI - 1e-6,
]
# float32 cannot resolve the sign of the axis at pi - 1e-6 (sin ~ 1e-6 vs eps ~ 6e-8): stop at pi - 1e-3.
ANGLES_F32 = [
    0.0,
    1e-9,
    1e-6,
    1e-4,
    1e-3,
    0.0099,
    0.0101,
    0.099,
    0.101,
    0.5,
    1.0,
    2.0,
    2.61,
    2.63,
    PI - 1e-2,
    PI - 1e-3,
]
ANGLE_CASES = [pytest.param(F64, a, id=f"f64-{a:.6g}") for a in ANGLES_F64] + [
    pytest.param(F32, a, id=f"f32-{a:.6g}") for a in ANGLES_F32
]
# relative accuracy of rotation vectors, absolute accuracy of matrices / translations
ROT_REL = {F64: 1e-12, F32: 2e-6}
MAT_ATOL = {F64: 1e-12, F32: 2e-6}
TRANS_ATOL = {F64: 1e-11, F32: 1e-5}


# --------------------------------------------------------------------------------------------
# hat / vee


def test_hat_is_cross_product_and_vee_inverts_it():
    g = gen(0)
    a, b = randn(50, 3, g=g), randn(50, 3, g=g)
    K = G.so3_hat(a)
    assert_close(K, -K.transpose(-1, -2), atol=0)
    assert_close((K @ b[..., None]).squeeze(-1), torch.linalg.cross(a, b, dim=-1), atol=1e-12)
    assert_close(G.so3_vee(K), a, atol=0)
    # vee uses the antisymmetric part: adding a symmetric matrix does not change it
    S = randn(50, 3, 3, g=g)
    assert_close(G.so3_vee(K + S + S.transpose(-1, -2)), a, atol=1e-12)


# --------------------------------------------------------------------------------------------
# exp / log round trips


@pytest.mark.parametrize("dtype,angle", ANGLE_CASES)
def test_so3_log_of_exp_is_identity(dtype, angle):
    w = rand_axes(64, gen(1)) * angle
    out = G.so3_log(G.so3_exp(w.to(dtype)))
    assert out.dtype == dtype and out.shape == w.shape
    assert_rel_close(out, w.to(dtype).to(F64), rel=ROT_REL[dtype])


@pytest.mark.parametrize(
    "dtype,angle", ANGLE_CASES + [pytest.param(F64, PI, id="f64-pi"), pytest.param(F32, PI, id="f32-pi")]
)
def test_so3_exp_of_log_is_identity(dtype, angle):
    axes = rand_axes(64, gen(2))
    R = torch.from_numpy(Rotation.from_rotvec((axes * angle).numpy()).as_matrix())
    w = G.so3_log(R.to(dtype))
    assert_close(G.so3_exp(w), R.to(dtype), atol=MAT_ATOL[dtype])
    # the angle is recovered exactly, in [0, pi]; the axis up to sign only at exactly pi
    assert_close(
        w.norm(dim=-1), torch.full((64,), float(torch.tensor(angle, dtype=dtype)), dtype=F64), atol=MAT_ATOL[dtype]
    )
    if angle > 0:
        cos = (w.to(F64) / w.to(F64).norm(dim=-1, keepdim=True) * axes).sum(-1)
        assert_close(cos.abs() if angle == PI else cos, torch.ones(64, dtype=F64), atol=MAT_ATOL[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("signs", [(1, -1, -1), (-1, 1, -1), (-1, -1, 1)])
def test_so3_log_of_exact_half_turns(dtype, signs):
    """diag(+-1) rotations are exactly pi about a coordinate axis: s = vee(R) is exactly zero."""
    R = torch.diag(torch.tensor(signs, dtype=dtype))
    w = G.so3_log(R)
    expected = torch.tensor([PI * (s > 0) for s in signs], dtype=F64)
    assert_close(w.abs(), expected, atol=MAT_ATOL[dtype])
    assert_close(G.so3_exp(w), R, atol=MAT_ATOL[dtype])


@pytest.mark.parametrize("dtype,angle", ANGLE_CASES)
def test_se3_log_of_exp_is_identity(dtype, angle):
    g = gen(3)
    phi = rand_axes(64, g) * angle
    rho = 2 * randn(64, 3, g=g)
    xi = torch.cat([rho, phi], -1).to(dtype)
    out = G.se3_log(G.se3_exp(xi))
    assert out.dtype == dtype and out.shape == xi.shape
    assert_close(out[:, :3], xi[:, :3].to(F64), atol=TRANS_ATOL[dtype])
    if dtype == F64:  # V(phi)^-1 is accurate to a few ulps; this catches e.g. a wrong Taylor term
        assert_rel_close(out[:, :3], xi[:, :3], rel=1e-13)
    assert_rel_close(out[:, 3:], xi[:, 3:].to(F64), rel=ROT_REL[dtype])


@pytest.mark.parametrize(
    "dtype,angle", ANGLE_CASES + [pytest.param(F64, PI, id="f64-pi"), pytest.param(F32, PI, id="f32-pi")]
)
def test_se3_exp_of_log_is_identity(dtype, angle):
    g = gen(4)
    R = torch.from_numpy(Rotation.from_rotvec((rand_axes(32, g) * angle).numpy()).as_matrix())
    T = G.make_pose(R, 2 * randn(32, 3, g=g)).to(dtype)
    assert_close(G.se3_exp(G.se3_log(T)), T, atol=TRANS_ATOL[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
def test_round_trips_on_random_poses(dtype):
    g = gen(5)
    T = rand_poses((200,), g).to(dtype)
    assert_close(G.se3_exp(G.se3_log(T)), T, atol=TRANS_ATOL[dtype])
    R = T[:, :3, :3]
    assert_close(G.so3_exp(G.so3_log(R)), R, atol=MAT_ATOL[dtype] * 2)
    xi = torch.cat([randn(200, 3, g=g), rand_rotvecs(200, g)], -1).to(dtype)
    assert_close(G.se3_log(G.se3_exp(xi)), xi, atol=TRANS_ATOL[dtype])


# --------------------------------------------------------------------------------------------
# agreement with scipy (float64)


def test_so3_exp_matches_scipy():
    g = gen(6)
    w = torch.cat(
        [
            rand_rotvecs(300, g, max_angle=PI),
            rand_axes(len(ANGLES_F64), g) * torch.tensor(ANGLES_F64)[:, None],
            3.0 * randn(20, 3, g=g),
        ]
    )  # the last block has angles beyond pi: exp is defined everywhere
    expected = Rotation.from_rotvec(w.numpy()).as_matrix()
    assert_close(G.so3_exp(w), expected, atol=1e-12)


def test_so3_log_matches_scipy():
    g = gen(7)
    R = torch.cat(
        [
            rand_rotations((300,), g),
            torch.from_numpy(
                Rotation.from_rotvec(
                    (rand_axes(len(ANGLES_F64), g) * torch.tensor(ANGLES_F64)[:, None]).numpy()
                ).as_matrix()
            ),
        ]
    )
    expected = torch.from_numpy(Rotation.from_matrix(R.numpy()).as_rotvec())
    out = G.so3_log(R)
    assert_close(out, expected, atol=1e-10)
    assert_rel_close(out, expected, rel=1e-9)  # relative accuracy, down to the tiny angles
    assert bool((out.norm(dim=-1) <= PI + 1e-12).all())


def test_quaternion_to_matrix_matches_scipy_both_orders():
    g = gen(8)
    q_wxyz = randn(300, 4, g=g) * torch.rand(300, 1, generator=g, dtype=F64).add(0.1)  # not unit
    q_xyzw = q_wxyz[:, [1, 2, 3, 0]]
    expected = Rotation.from_quat(q_xyzw.numpy()).as_matrix()
    assert_close(G.quaternion_wxyz_to_matrix(q_wxyz), expected, atol=1e-12)
    assert_close(G.quaternion_xyzw_to_matrix(q_xyzw), expected, atol=1e-12)
    # q and -q are the same rotation
    assert_close(G.quaternion_wxyz_to_matrix(-q_wxyz), expected, atol=1e-12)


def _quaternions_with_each_dominant_component(g: torch.Generator, n: int = 40) -> torch.Tensor:
    """xyzw quaternions whose largest |component| is w, x, y and z in turn (all Shepperd branches)."""
    out = []
    for k in range(4):
        q = 0.3 * randn(n, 4, g=g)
        q[:, k] = torch.where(q[:, k] < 0, -1.0, 1.0) * (1.0 + torch.rand(n, generator=g, dtype=F64))
        out.append(q)
    return torch.cat(out)


def test_matrix_to_quaternion_matches_scipy_canonical_both_orders():
    g = gen(9)
    q = torch.cat([_quaternions_with_each_dominant_component(g), randn(200, 4, g=g)]).numpy()
    rot = Rotation.from_quat(q)
    R = torch.from_numpy(rot.as_matrix())
    expected_xyzw = canonical_xyzw(rot.as_quat())
    assert bool((expected_xyzw[:, 3] > 1e-6).all())  # away from w = 0, the canonical form is unique
    out_xyzw = G.matrix_to_quaternion_xyzw(R)
    out_wxyz = G.matrix_to_quaternion_wxyz(R)
    assert_close(out_xyzw, expected_xyzw, atol=1e-12)
    assert_close(out_wxyz, expected_xyzw[:, [3, 0, 1, 2]], atol=1e-12)
    assert bool((out_wxyz[:, 0] >= 0).all()) and bool((out_xyzw[:, 3] >= 0).all())
    assert_close(out_wxyz.norm(dim=-1), np.ones(len(q)), atol=1e-12)


@pytest.mark.parametrize("angle", [PI - 1e-3, PI - 1e-6, PI])
def test_matrix_to_quaternion_near_half_turn(angle):
    """At pi, w = 0 and q is only defined up to sign; just below, w = cos(theta/2) > 0 fixes it."""
    axes = rand_axes(64, gen(10))
    rot = Rotation.from_rotvec((axes * angle).numpy())
    R = torch.from_numpy(rot.as_matrix())
    q = G.matrix_to_quaternion_wxyz(R)
    expected = torch.cat([torch.full((64, 1), math.cos(angle / 2), dtype=F64), axes * math.sin(angle / 2)], -1)
    if angle == PI:
        sign = torch.where((q * expected).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(F64)
        assert_close(q.abs()[:, 0], torch.zeros(64), atol=1e-12)
        assert_close(q * sign, expected, atol=1e-12)
    else:
        assert bool((q[:, 0] > 0).all())
        assert_close(q, expected, atol=1e-12)
    assert_close(G.quaternion_wxyz_to_matrix(q), R, atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_quaternion_round_trip_and_sign_convention(dtype):
    g = gen(11)
    q = _quaternions_with_each_dominant_component(g)[:, [3, 0, 1, 2]]  # wxyz
    q = q / q.norm(dim=-1, keepdim=True)
    canonical = torch.where(q[:, :1] < 0, -q, q)
    assert bool((q[:, 0] < 0).any()) and bool((q[:, 0] > 0).any())  # both signs are exercised
    atol = 1e-12 if dtype == F64 else 2e-6
    out = G.matrix_to_quaternion_wxyz(G.quaternion_wxyz_to_matrix(q.to(dtype)))
    assert out.dtype == dtype
    assert_close(out, canonical, atol=atol)
    q_xyzw = q[:, [1, 2, 3, 0]]
    out_xyzw = G.matrix_to_quaternion_xyzw(G.quaternion_xyzw_to_matrix(q_xyzw.to(dtype)))
    assert_close(out_xyzw, canonical[:, [1, 2, 3, 0]], atol=atol)


def test_known_quaternions():
    """90 deg about z: q = (cos 45, 0, 0, sin 45) in wxyz."""
    c = math.sqrt(0.5)
    Rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=F64)
    assert_close(G.matrix_to_quaternion_wxyz(Rz), [c, 0, 0, c], atol=1e-15)
    assert_close(G.matrix_to_quaternion_xyzw(Rz), [0, 0, c, c], atol=1e-15)
    assert_close(G.quaternion_wxyz_to_matrix(torch.tensor([c, 0, 0, c], dtype=F64)), Rz, atol=1e-15)
    assert_close(G.quaternion_xyzw_to_matrix(torch.tensor([0, 0, c, c], dtype=F64)), Rz, atol=1e-15)


def test_se3_exp_matches_expm_of_twist_matrix():
    g = gen(12)
    phi = torch.cat(
        [
            rand_rotvecs(100, g, max_angle=PI),
            rand_axes(len(ANGLES_F64), g) * torch.tensor(ANGLES_F64)[:, None],
            3.0 * randn(10, 3, g=g),
        ]
    )
    xi = torch.cat([3.0 * randn(len(phi), 3, g=g), phi], -1)
    expected = np.stack([expm(twist_matrix(x)) for x in xi.numpy()])
    assert_close(G.se3_exp(xi), expected, atol=1e-10)


def test_se3_log_matches_logm():
    g = gen(13)
    T = rand_poses((100,), g)
    keep = G.rotation_angle(T[:, :3, :3]) < PI - 0.05  # logm's principal branch is unique away from pi
    T = T[keep]
    xi = G.se3_log(T)
    for x, Ti in zip(xi.numpy(), T.numpy()):
        L = logm(Ti).real
        np.testing.assert_allclose(twist_matrix(x), L, atol=1e-9)


def test_se3_twist_is_translation_first():
    rho = torch.tensor([1.0, -2.0, 3.0], dtype=F64)
    T = G.se3_exp(torch.cat([rho, torch.zeros(3, dtype=F64)]))
    assert_close(T, G.make_pose(torch.eye(3, dtype=F64), rho), atol=0)
    phi = torch.tensor([0.0, 0.0, PI / 2], dtype=F64)
    T = G.se3_exp(torch.cat([torch.zeros(3, dtype=F64), phi]))
    assert_close(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    assert_close(T[:3, 3], torch.zeros(3), atol=0)
    assert_close(G.se3_log(T), torch.cat([torch.zeros(3, dtype=F64), phi]), atol=1e-15)


# --------------------------------------------------------------------------------------------
# 6-d rotation representation


@pytest.mark.parametrize("dtype", DTYPES)
def test_matrix_to_6d_to_matrix_is_identity(dtype):
    R = rand_rotations((4, 25), gen(14)).to(dtype)
    r6 = G.matrix_to_rotation_6d(R)
    assert r6.shape == (4, 25, 6)
    assert_close(r6, torch.cat([R[..., :, 0], R[..., :, 1]], -1), atol=0)  # first two columns
    assert_close(G.rotation_6d_to_matrix(r6), R, atol=MAT_ATOL[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
def test_gram_schmidt_output_is_a_rotation(dtype):
    g = gen(15)
    r6 = (randn(500, 6, g=g) * torch.exp(randn(500, 1, g=g))).to(dtype)  # arbitrary scales, not orthogonal
    R = G.rotation_6d_to_matrix(r6)
    assert R.dtype == dtype
    assert_orthonormal(R, atol=MAT_ATOL[dtype] * 2)
    a1, a2 = r6[:, :3].to(F64), r6[:, 3:].to(F64)
    R = R.to(F64)
    # b1 = a1 / |a1|; b2 lies in span(a1, a2) on the side of a2; b3 is normal to both inputs
    assert_close(R[:, :, 0], a1 / a1.norm(dim=-1, keepdim=True), atol=MAT_ATOL[dtype])
    assert bool(((R[:, :, 1] * a2).sum(-1) > 0).all())
    assert_close((R[:, :, 2] * a1).sum(-1), torch.zeros(500), atol=MAT_ATOL[dtype] * 10 * a1.norm(dim=-1).max().item())
    assert_close((R[:, :, 2] * a2).sum(-1), torch.zeros(500), atol=MAT_ATOL[dtype] * 10 * a2.norm(dim=-1).max().item())


def test_gram_schmidt_is_rotation_equivariant_and_scale_invariant():
    g = gen(16)
    r6 = randn(100, 6, g=g)
    Q = rand_rotations((100,), g)
    rotated = torch.cat([(Q @ r6[:, :3, None]).squeeze(-1), (Q @ r6[:, 3:, None]).squeeze(-1)], -1)
    R = G.rotation_6d_to_matrix(r6)
    assert_close(G.rotation_6d_to_matrix(rotated), Q @ R, atol=1e-12)
    scales = torch.rand(100, 2, generator=g, dtype=F64) * 10 + 0.1
    scaled = torch.cat([r6[:, :3] * scales[:, :1], r6[:, 3:] * scales[:, 1:]], -1)
    assert_close(G.rotation_6d_to_matrix(scaled), R, atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_vec9_round_trip(dtype):
    T = rand_poses((3, 7), gen(17)).to(dtype)
    v = G.pose_to_vec9(T)
    assert v.shape == (3, 7, 9)
    assert_close(v[..., :3], T[..., :3, 3], atol=0)  # camera centre first
    assert_close(G.vec9_to_pose(v), T, atol=MAT_ATOL[dtype] * 10)


# --------------------------------------------------------------------------------------------
# poses


@pytest.mark.parametrize("dtype", DTYPES)
def test_pose_inverse(dtype):
    T = rand_poses((2, 50), gen(18)).to(dtype)
    Ti = G.pose_inverse(T)
    eye = torch.eye(4, dtype=F64).expand(2, 50, 4, 4)
    atol = TRANS_ATOL[dtype]
    assert_close(G.pose_compose(T, Ti), eye, atol=atol)
    assert_close(G.pose_compose(Ti, T), eye, atol=atol)
    assert_close(Ti, torch.linalg.inv(T.to(F64)), atol=atol)
    assert_close(Ti[..., 3, :], torch.tensor([0.0, 0, 0, 1]).expand(2, 50, 4), atol=0)
    assert_close(G.pose_inverse(Ti), T, atol=atol)


def test_pose_compose_associative_and_broadcasting():
    g = gen(19)
    A, B, C = rand_poses((5, 1), g), rand_poses((1, 4), g), rand_poses((4,), g)
    left = G.pose_compose(G.pose_compose(A, B), C)
    right = G.pose_compose(A, G.pose_compose(B, C))
    assert left.shape == (5, 4, 4, 4)
    assert_close(left, right, atol=1e-12)
    assert_close(left, A @ B @ C, atol=1e-12)
    # inverse of a composition reverses the order
    assert_close(G.pose_inverse(G.pose_compose(A, B)), G.pose_compose(G.pose_inverse(B), G.pose_inverse(A)), atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_transform_points(dtype):
    g = gen(20)
    A, B = rand_poses((3,), g), rand_poses((3,), g)
    p = randn(3, 17, 3, g=g)
    homog = torch.cat([p, torch.ones(3, 17, 1, dtype=F64)], -1)
    expected = (A @ homog.transpose(-1, -2)).transpose(-1, -2)[..., :3]
    atol = TRANS_ATOL[dtype]
    out = G.transform_points(A.to(dtype), p.to(dtype))
    assert out.shape == (3, 17, 3) and out.dtype == dtype
    assert_close(out, expected, atol=atol)
    assert_close(
        G.transform_points(G.pose_compose(A, B), p), G.transform_points(A, G.transform_points(B, p)), atol=1e-12
    )
    assert_close(G.transform_points(G.pose_inverse(A), G.transform_points(A, p)), p, atol=1e-12)
    # one pose applied to an unbatched point cloud, and a batch of poses to a shared cloud
    assert_close(G.transform_points(A[0], p[0]), expected[0], atol=1e-12)
    assert_close(G.transform_points(A, p[0]), (A @ homog[0].T).transpose(-1, -2)[..., :3], atol=1e-12)


def test_make_pose_layout():
    g = gen(21)
    R, t = rand_rotations((6,), g), randn(6, 3, g=g)
    T = G.make_pose(R, t)
    assert T.shape == (6, 4, 4)
    assert_close(T[:, :3, :3], R, atol=0)
    assert_close(T[:, :3, 3], t, atol=0)
    assert_close(T[:, 3], torch.tensor([0.0, 0, 0, 1]).expand(6, 4), atol=0)


# --------------------------------------------------------------------------------------------
# pose errors


def test_translation_error():
    g = gen(22)
    est, gt = rand_poses((40,), g), rand_poses((40,), g)
    err = G.translation_error(est, gt)
    assert err.shape == (40,)
    assert_close(err, (est[:, :3, 3] - gt[:, :3, 3]).norm(dim=-1), atol=1e-12)
    assert_close(G.translation_error(gt, est), err, atol=0)
    # a shared change of world frame (left-composition) and a camera rotation (right) leave it unchanged
    W = rand_poses((40,), g)
    assert_close(G.translation_error(W @ est, W @ gt), err, atol=1e-12)
    Rc = G.make_pose(rand_rotations((40,), g), torch.zeros(40, 3, dtype=F64))
    assert_close(G.translation_error(est @ Rc, gt), err, atol=1e-12)
    # a known displacement
    shifted = gt.clone()
    shifted[:, :3, 3] += torch.tensor([3.0, 4.0, 0.0], dtype=F64)
    assert_close(G.translation_error(shifted, gt), torch.full((40,), 5.0), atol=1e-12)
    assert_close(G.translation_error(gt, gt), torch.zeros(40), atol=0)


@pytest.mark.parametrize("deg", [0.0, 1e-6, 1e-3, 0.5, 30.0, 90.0, 150.0, 179.9, 180.0])
def test_rotation_error_exact_for_known_axis_angle(deg):
    g = gen(23)
    est = rand_rotations((32,), g)
    delta = torch.from_numpy(Rotation.from_rotvec((rand_axes(32, g) * math.radians(deg)).numpy()).as_matrix())
    expected = torch.full((32,), deg, dtype=F64)
    tol = 1e-9 if deg < 179 else 1e-6  # the angle is ill-conditioned at pi (d cos / d theta = 0)
    assert_close(G.rotation_error_deg(est, est @ delta), expected, atol=tol)  # right perturbation
    assert_close(G.rotation_error_deg(delta @ est, est), expected, atol=tol)  # left perturbation
    assert_close(G.rotation_angle(delta), expected * (PI / 180), atol=tol * PI / 180)


def test_rotation_error_properties():
    g = gen(24)
    est, gt = rand_poses((2, 30), g), rand_poses((2, 30), g)
    err = G.rotation_error_deg(est, gt)
    assert err.shape == (2, 30)
    assert bool(((err >= 0) & (err <= 180)).all())
    assert_close(G.rotation_error_deg(gt, est), err, atol=1e-9)  # symmetric
    Q = rand_rotations((2, 30), g)
    assert_close(G.rotation_error_deg(Q @ est[..., :3, :3], Q @ gt[..., :3, :3]), err, atol=1e-9)  # shared left rot.
    # 4x4 poses and 3x3 rotations give the same result, and translations are ignored
    assert_close(G.rotation_error_deg(est[..., :3, :3], gt), err, atol=0)
    assert_close(G.rotation_error_deg(est, gt[..., :3, :3]), err, atol=0)
    moved = est.clone()
    moved[..., :3, 3] += 10.0
    assert_close(G.rotation_error_deg(moved, gt), err, atol=0)
    # it is the geodesic angle of R_est^T R_gt, i.e. the norm of its log
    rel = est[..., :3, :3].transpose(-1, -2) @ gt[..., :3, :3]
    expected = np.degrees(np.linalg.norm(Rotation.from_matrix(rel.reshape(-1, 3, 3).numpy()).as_rotvec(), axis=-1))
    assert_close(err.reshape(-1), expected, atol=1e-9)
    assert_close(G.rotation_error_deg(est, est), torch.zeros(2, 30), atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_rotation_angle_is_norm_of_rotvec(dtype):
    g = gen(25)
    w = torch.cat(
        [rand_rotvecs(200, g, max_angle=PI), rand_axes(len(ANGLES_F64), g) * torch.tensor(ANGLES_F64)[:, None]]
    )
    ang = G.rotation_angle(G.so3_exp(w.to(dtype)))
    assert ang.dtype == dtype
    assert_close(ang, w.norm(dim=-1), atol=1e-12 if dtype == F64 else 2e-6, rtol=1e-12 if dtype == F64 else 1e-6)


# --------------------------------------------------------------------------------------------
# gradients


def _gradcheck(fn, x):
    assert torch.autograd.gradcheck(fn, (x.clone().requires_grad_(True),), eps=1e-6, atol=1e-6, rtol=1e-5)


def test_gradcheck_se3_log_at_identity():
    _gradcheck(G.se3_log, torch.eye(4, dtype=F64).expand(2, 4, 4))


def test_gradcheck_se3_exp_at_zero():
    _gradcheck(G.se3_exp, torch.zeros(2, 6, dtype=F64))


def test_gradcheck_so3_exp_and_log_at_identity():
    _gradcheck(G.so3_exp, torch.zeros(2, 3, dtype=F64))
    _gradcheck(G.so3_log, torch.eye(3, dtype=F64).expand(2, 3, 3))


def test_gradcheck_rotation_6d_to_matrix():
    _gradcheck(G.rotation_6d_to_matrix, randn(4, 6, g=gen(26)))


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 0.5])
def test_gradcheck_log_of_exp(scale):
    g = gen(27)
    _gradcheck(lambda x: G.se3_log(G.se3_exp(x)), scale * randn(3, 6, g=g))
    _gradcheck(lambda x: G.so3_log(G.so3_exp(x)), scale * randn(3, 3, g=g))


@pytest.mark.parametrize("scale", [0.0, 1e-6, 1e-3, 0.5])
def test_jacobian_of_log_of_exp_is_identity(scale):
    x = scale * randn(6, g=gen(28))
    J = torch.autograd.functional.jacobian(lambda v: G.se3_log(G.se3_exp(v)), x)
    assert_close(J, torch.eye(6), atol=1e-9)


def test_gradcheck_so3_log_near_pi():
    R = torch.from_numpy(Rotation.from_rotvec((rand_axes(3, gen(29)) * (PI - 1e-3)).numpy()).as_matrix())
    _gradcheck(G.so3_log, R)
    _gradcheck(G.se3_log, G.make_pose(R, randn(3, 3, g=gen(30))))


def test_gradients_finite_in_mixed_batch():
    """Identity, tiny, generic and near-pi poses in one batch: no branch leaks NaN/inf into another."""
    g = gen(31)
    angles = torch.tensor([0.0, 1e-9, 1e-4, 1.0, 2.7, PI - 1e-3], dtype=F64)
    R = torch.from_numpy(Rotation.from_rotvec((rand_axes(6, g) * angles[:, None]).numpy()).as_matrix())
    T = G.make_pose(R, randn(6, 3, g=g)).requires_grad_(True)
    G.se3_log(T).square().sum().backward()
    assert bool(torch.isfinite(T.grad).all())
    xi = torch.cat([randn(6, 3, g=g), rand_axes(6, g) * angles[:, None]], -1).requires_grad_(True)
    G.se3_exp(xi).sum().backward()
    assert bool(torch.isfinite(xi.grad).all())


@pytest.mark.parametrize("dtype", [F32, F64], ids=["f32", "f64"])
def test_near_pi_branch_leaves_the_other_rows_bits(dtype):
    """so3_log runs its near-pi branch for the whole batch when one row needs it (and always off a CPU,
    so as not to wait for the device): the other rows must come out bit for bit as without it."""
    g = gen(36)
    angles = torch.tensor([0.0, 1e-9, 1e-4, 0.5, 1.0, 2.0, 2.61], dtype=F64)
    R = torch.from_numpy(Rotation.from_rotvec((rand_axes(7, g) * angles[:, None]).numpy()).as_matrix()).to(dtype)
    R_pi = torch.from_numpy(Rotation.from_rotvec((rand_axes(1, g) * (PI - 1e-3)).numpy()).as_matrix()).to(dtype)
    alone, with_pi = G.so3_log(R), G.so3_log(torch.cat([R, R_pi]))
    assert torch.equal(with_pi[:-1], alone)
    T = G.make_pose(torch.cat([R, R_pi]), randn(8, 3, g=g).to(dtype))
    assert torch.equal(G.se3_log(T)[:-1], G.se3_log(T[:-1]))


def test_so3_log_off_the_cpu_reads_no_value():
    """Off a CPU the near-pi branch runs unconditionally, so so3_log (and se3_log) never asks the device
    for a value: on the "meta" device, which has none, both run and keep the shapes."""
    R = torch.eye(3).expand(5, 3, 3).to("meta")
    assert G.so3_log(R).shape == (5, 3) and G.so3_log(R).device.type == "meta"
    assert G.se3_log(torch.eye(4).expand(2, 5, 4, 4).to("meta")).shape == (2, 5, 6)


# --------------------------------------------------------------------------------------------
# float32 accuracy, dtype and device preservation


def test_float32_matches_float64_on_moderate_angles():
    g = gen(32)
    w = rand_rotvecs(500, g, max_angle=3.0)
    xi = torch.cat([2 * randn(500, 3, g=g), w], -1)
    R = rand_rotations((500,), g)
    T = G.make_pose(R, 2 * randn(500, 3, g=g))
    r6 = randn(500, 6, g=g)
    q = randn(500, 4, g=g)
    for fn, x in [
        (G.so3_exp, w),
        (G.so3_log, R),
        (G.se3_exp, xi),
        (G.se3_log, T),
        (lambda v: G.se3_log(G.se3_exp(v)), xi),
        (lambda v: G.so3_log(G.so3_exp(v)), w),
        (G.rotation_6d_to_matrix, r6),
        (G.matrix_to_quaternion_wxyz, R),
        (G.quaternion_wxyz_to_matrix, q),
        (G.pose_inverse, T),
        (G.rotation_angle, R),
    ]:
        assert_close(fn(x.float()), fn(x), atol=1e-5)
    assert_close(G.se3_log(G.se3_exp(xi.float())), xi, atol=1e-5)
    assert_close(G.so3_log(G.so3_exp(w.float())), w, atol=1e-5)


def _inputs(g: torch.Generator) -> dict:
    T = rand_poses((2,), g)
    return {
        "so3_hat": (G.so3_hat, (randn(2, 3, g=g),)),
        "so3_vee": (G.so3_vee, (randn(2, 3, 3, g=g),)),
        "so3_exp": (G.so3_exp, (rand_rotvecs(2, g),)),
        "so3_log": (G.so3_log, (T[:, :3, :3],)),
        "so3_log_near_pi": (G.so3_log, (G.so3_exp(rand_axes(2, g) * (PI - 1e-3)),)),
        "se3_exp": (G.se3_exp, (randn(2, 6, g=g),)),
        "se3_log": (G.se3_log, (T,)),
        "rotation_6d_to_matrix": (G.rotation_6d_to_matrix, (randn(2, 6, g=g),)),
        "matrix_to_rotation_6d": (G.matrix_to_rotation_6d, (T[:, :3, :3],)),
        "quaternion_wxyz_to_matrix": (G.quaternion_wxyz_to_matrix, (randn(2, 4, g=g),)),
        "matrix_to_quaternion_wxyz": (G.matrix_to_quaternion_wxyz, (T[:, :3, :3],)),
        "quaternion_xyzw_to_matrix": (G.quaternion_xyzw_to_matrix, (randn(2, 4, g=g),)),
        "matrix_to_quaternion_xyzw": (G.matrix_to_quaternion_xyzw, (T[:, :3, :3],)),
        "make_pose": (G.make_pose, (T[:, :3, :3], randn(2, 3, g=g))),
        "pose_inverse": (G.pose_inverse, (T,)),
        "pose_compose": (G.pose_compose, (T, rand_poses((2,), g))),
        "transform_points": (G.transform_points, (T, randn(2, 5, 3, g=g))),
        "pose_to_vec9": (G.pose_to_vec9, (T,)),
        "vec9_to_pose": (G.vec9_to_pose, (randn(2, 9, g=g),)),
        "translation_error": (G.translation_error, (T, rand_poses((2,), g))),
        "rotation_error_deg": (G.rotation_error_deg, (T, rand_poses((2,), g))),
        "rotation_angle": (G.rotation_angle, (T[:, :3, :3],)),
        "medoid_pose": (G.medoid_pose, (rand_poses((2, 5), g),)),
    }


FUNCTIONS = list(_inputs(gen(0)))
TESTED_ON_THEIR_OWN = {"medoid_index", "check_world_from_cam"}  # integer output; any array-like input


def test_every_public_function_is_covered():
    assert set(G.__all__) - TESTED_ON_THEIR_OWN <= set(FUNCTIONS)


# --------------------------------------------------------------------------------------------
# the one pose validator and the one medoid


def test_check_world_from_cam_accepts_poses_and_names_each_problem():
    T = rand_poses((3,), gen(40))
    assert_close(G.check_world_from_cam(T.numpy()), T, atol=0)  # numpy in, the same poses out
    assert G.check_world_from_cam(T.tolist()).shape == (3, 4, 4)
    cases = []
    bad = T.clone()
    bad[1, 0, 3] = float("nan")
    cases.append((bad, r"contains NaN or inf \(poses \[1\]\)"))
    bad = T.clone()
    bad[2, 3] = torch.tensor([0.0, 0.0, 1.0, 1.0], dtype=F64)
    cases.append((bad, r"bottom row of a pose must be \[0, 0, 0, 1\] \(poses \[2\]\)"))
    bad = T.clone()
    bad[0, :3, :3] *= 1.1
    cases.append((bad, r"proper rotation matrices .* \(poses \[0\]\)"))
    bad = T.clone()
    bad[0, :3, 0] *= -1  # a reflection: orthonormal, det -1
    cases.append((bad, r"proper rotation"))
    cases.append((T[:, :3], r"must have shape \(N, 4, 4\), got \(3, 3, 4\)"))
    cases.append((T.to(torch.complex128), "real-valued"))
    cases.append((np.array([["a"]]), "numeric"))
    for value, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            G.check_world_from_cam(value, "poses")
    with pytest.raises(ValueError, match="need at least 4 poses, got 3"):
        G.check_world_from_cam(T, min_count=4)
    scaled = T.clone()
    scaled[0, :3, :3] *= 1.1
    G.check_world_from_cam(scaled, rigid=False)  # shape and finiteness only (e.g. network outputs)


def test_medoid_is_the_sample_closest_to_the_others_and_uses_the_geodesic_angle():
    g = gen(41)
    centre = rand_poses((1,), g)[0]
    near = torch.stack([G.pose_compose(centre, G.se3_exp(0.01 * randn(6, g=g))) for _ in range(6)])
    far = G.pose_compose(centre, G.se3_exp(torch.tensor([5.0, 0, 0, 0, 0, 2.5], dtype=F64)))
    samples = torch.cat([far[None], near])[None]  # (1, 7, 4, 4): one outlier first
    idx = int(G.medoid_index(samples)[0])
    d = [
        float(
            sum(
                G.translation_error(samples[0, i], samples[0, j])
                + G.rotation_angle(samples[0, i, :3, :3].T @ samples[0, j, :3, :3])
                for j in range(7)
            )
        )
        for i in range(7)
    ]
    assert idx == int(np.argmin(d)) and idx != 0
    assert_close(G.medoid_pose(samples)[0], samples[0, idx], atol=0)
    # near pi the atan2 angle stays exact where arccos((tr - 1) / 2) loses digits
    R = G.so3_exp(torch.tensor([[0.0, 0.0, PI - 1e-7]], dtype=F64))[0]
    assert abs(float(G.rotation_angle(R)) - (PI - 1e-7)) < 1e-12


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("device", DEVICES)
def test_dtype_and_device_are_preserved(name, dtype, device):
    fn, args = _inputs(gen(33))[name]
    out = fn(*(a.to(device, dtype) for a in args))
    assert out.dtype == dtype
    assert out.device.type == device
    assert bool(torch.isfinite(out).all())
    assert_close(out, fn(*args), atol=1e-5 if dtype == F32 else 1e-12)


# --------------------------------------------------------------------------------------------
# batching


def _batched_inputs(g: torch.Generator, shape: tuple[int, ...]) -> dict:
    T = rand_poses(shape, g)
    T2 = rand_poses(shape, g)
    R = T[..., :3, :3]
    return {
        "so3_hat": (G.so3_hat, (randn(*shape, 3, g=g),)),
        "so3_vee": (G.so3_vee, (randn(*shape, 3, 3, g=g),)),
        "so3_exp": (G.so3_exp, (rand_rotvecs(int(np.prod(shape)), g).reshape(*shape, 3),)),
        "so3_log": (G.so3_log, (R,)),
        "se3_exp": (G.se3_exp, (randn(*shape, 6, g=g),)),
        "se3_log": (G.se3_log, (T,)),
        "rotation_6d_to_matrix": (G.rotation_6d_to_matrix, (randn(*shape, 6, g=g),)),
        "matrix_to_rotation_6d": (G.matrix_to_rotation_6d, (R,)),
        "quaternion_wxyz_to_matrix": (G.quaternion_wxyz_to_matrix, (randn(*shape, 4, g=g),)),
        "matrix_to_quaternion_wxyz": (G.matrix_to_quaternion_wxyz, (R,)),
        "quaternion_xyzw_to_matrix": (G.quaternion_xyzw_to_matrix, (randn(*shape, 4, g=g),)),
        "matrix_to_quaternion_xyzw": (G.matrix_to_quaternion_xyzw, (R,)),
        "make_pose": (G.make_pose, (R, randn(*shape, 3, g=g))),
        "pose_inverse": (G.pose_inverse, (T,)),
        "pose_compose": (G.pose_compose, (T, T2)),
        "transform_points": (G.transform_points, (T, randn(*shape, 5, 3, g=g))),
        "pose_to_vec9": (G.pose_to_vec9, (T,)),
        "vec9_to_pose": (G.vec9_to_pose, (randn(*shape, 9, g=g),)),
        "translation_error": (G.translation_error, (T, T2)),
        "rotation_error_deg": (G.rotation_error_deg, (T, T2)),
        "rotation_angle": (G.rotation_angle, (R,)),
    }


@pytest.mark.parametrize("name", list(_batched_inputs(gen(0), (1,))))
def test_batched_leading_dims_match_elementwise(name):
    shape = (2, 3)
    fn, args = _batched_inputs(gen(34), shape)[name]
    out = fn(*args)
    assert out.shape[:2] == shape
    for i in range(shape[0]):
        for j in range(shape[1]):
            single = fn(*(a[i, j] for a in args))  # no leading dims at all
            assert single.shape == out.shape[2:]
            assert_close(out[i, j], single.to(F64), atol=1e-12)


def test_batched_so3_log_mixed_branches():
    """Shape (2, 3, 4, 4) with identity, tiny, generic and near-pi rotations in one batch."""
    g = gen(35)
    angles = torch.tensor([0.0, 1e-7, 0.3, 2.0, PI - 1e-4, PI], dtype=F64)
    w = rand_axes(6, g) * angles[:, None]
    R = torch.from_numpy(Rotation.from_rotvec(w.numpy()).as_matrix())
    T = G.make_pose(R, randn(6, 3, g=g)).reshape(2, 3, 4, 4)
    xi = G.se3_log(T)
    assert xi.shape == (2, 3, 6)
    for i, j in [(i, j) for i in range(2) for j in range(3)]:
        assert_close(xi[i, j], G.se3_log(T[i, j]), atol=1e-12)
    assert_close(G.se3_exp(xi), T, atol=1e-12)
    assert_close(xi.reshape(6, 6)[:-1, 3:], w[:-1], atol=1e-12)  # the last one is exactly pi (sign-ambiguous)


# --------------------------------------------------------------------------------------------
# input validation


BAD_SHAPES = [
    (G.so3_hat, [(4,)]),
    (G.so3_vee, [(3, 4)]),
    (G.so3_exp, [(4,)]),
    (G.so3_exp, [()]),
    (G.so3_log, [(4, 4)]),
    (G.so3_log, [(9,)]),
    (G.se3_exp, [(2, 3)]),
    (G.se3_log, [(3, 3)]),
    (G.se3_log, [(5, 3, 4)]),
    (G.rotation_6d_to_matrix, [(2, 9)]),
    (G.matrix_to_rotation_6d, [(4, 4)]),
    (G.quaternion_wxyz_to_matrix, [(3,)]),
    (G.quaternion_xyzw_to_matrix, [(2, 3)]),
    (G.matrix_to_quaternion_wxyz, [(4, 4)]),
    (G.matrix_to_quaternion_xyzw, [(2, 4, 4)]),
    (G.make_pose, [(3, 4), (3,)]),
    (G.make_pose, [(3, 3), (4,)]),
    (G.pose_inverse, [(3, 4)]),
    (G.pose_compose, [(4, 4), (3, 3)]),
    (G.transform_points, [(4, 4), (10, 2)]),
    (G.transform_points, [(3, 3), (10, 3)]),
    (G.pose_to_vec9, [(3, 3)]),
    (G.vec9_to_pose, [(2, 6)]),
    (G.translation_error, [(4, 4), (3, 3)]),
    (G.rotation_error_deg, [(2, 2), (3, 3)]),
    (G.rotation_error_deg, [(4, 4), (3, 4)]),
    (G.rotation_angle, [(4, 4)]),
]


@pytest.mark.parametrize(
    "fn,shapes", [pytest.param(f, s, id=f"{f.__name__}-{'-'.join(map(str, s))}") for f, s in BAD_SHAPES]
)
def test_bad_shape_raises_value_error_with_shape(fn, shapes):
    args = [torch.zeros(s, dtype=F64) for s in shapes]
    # the offending argument is the first one whose trailing dims are wrong; its shape must be quoted
    with pytest.raises(ValueError) as info:
        fn(*args)
    quoted = [str(tuple(s)) for s in shapes]
    assert any(q in str(info.value) for q in quoted), str(info.value)


def test_se3_log_bad_shape_message():
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        G.se3_log(torch.eye(3))


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("bad_dtype", [torch.int64, torch.int32, torch.bool])
def test_non_float_input_raises_type_error(name, bad_dtype):
    fn, args = _inputs(gen(36))[name]
    for k in range(len(args)):  # each argument in turn is the non-float one
        bad = [a.to(bad_dtype) if i == k else a for i, a in enumerate(args)]
        with pytest.raises(TypeError):
            fn(*bad)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_non_tensor_input_raises_type_error(name):
    fn, args = _inputs(gen(37))[name]
    for k in range(len(args)):
        bad = [a.tolist() if i == k else a for i, a in enumerate(args)]
        with pytest.raises(TypeError):
            fn(*bad)
