"""synth_scenes/geometry.py: conventions, conversions, intrinsics, quaternions."""

import numpy as np
import pytest

from synth_scenes import geometry as G
from synth_scenes import intrinsics_from_fov, look_at, opencv_from_opengl, opengl_from_opencv, pose_from_xyz_yaw_pitch


def random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = G.rotation_from_quat_wxyz(q)
    T[:, :3, 3] = rng.normal(size=(n, 3))
    return T


def test_intrinsics_from_fov():
    K = intrinsics_from_fov(64, 48, 90.0)
    assert K.shape == (3, 3)
    assert K[0, 0] == pytest.approx(24.0) and K[1, 1] == pytest.approx(24.0)
    assert (K[0, 2], K[1, 2]) == (31.5, 23.5)
    with pytest.raises(ValueError):
        intrinsics_from_fov(0, 10, 70)
    with pytest.raises(ValueError):
        intrinsics_from_fov(10, 10, 180)


def test_pose_from_xyz_yaw_pitch_axes():
    T = pose_from_xyz_yaw_pitch(1, 2, 3, 0.0, 0.0)
    np.testing.assert_allclose(-T[:3, 2], [0, 0, -1], atol=1e-12)  # looks along world -z
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    T = pose_from_xyz_yaw_pitch(0, 0, 0, np.pi / 2, 0.0)
    np.testing.assert_allclose(-T[:3, 2], [-1, 0, 0], atol=1e-12)  # yaw +90 deg looks along -x
    T = pose_from_xyz_yaw_pitch(0, 0, 0, 0.0, 0.3)
    assert -T[1, 2] > 0  # positive pitch looks up
    T = pose_from_xyz_yaw_pitch(0, 0, 0, 0.4, 0.2, 0.1)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_look_at():
    T = look_at([1, 1.5, 2], [1, 1.5, -3])
    np.testing.assert_allclose(T, pose_from_xyz_yaw_pitch(1, 1.5, 2, 0, 0), atol=1e-12)
    T = look_at([0, 0, 0], [3, 4, 0])
    np.testing.assert_allclose(-T[:3, 2], [0.6, 0.8, 0], atol=1e-12)
    assert T[1, 1] > 0  # image up roughly world up
    with pytest.raises(ValueError, match="coincide"):
        look_at([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="parallel"):
        look_at([0, 0, 0], [0, 5, 0])


def test_opencv_opengl_round_trip_and_meaning():
    T = random_poses(10)
    cv = opencv_from_opengl(T)
    np.testing.assert_allclose(opengl_from_opencv(cv), T, atol=1e-12)
    np.testing.assert_allclose(cv[:, :3, 2], -T[:, :3, 2])  # OpenCV z = viewing direction
    np.testing.assert_allclose(cv[:, :3, 1], -T[:, :3, 1])  # OpenCV y = image down
    np.testing.assert_allclose(cv[:, :3, 0], T[:, :3, 0])
    np.testing.assert_allclose(cv[:, :3, 3], T[:, :3, 3])
    with pytest.raises(ValueError):
        opencv_from_opengl(np.eye(3))


def test_quaternion_round_trip():
    T = random_poses(50, seed=1)
    q = G.quat_wxyz_from_rotation(T[:, :3, :3])
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    np.testing.assert_allclose(G.rotation_from_quat_wxyz(q), T[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(G.quat_wxyz_from_rotation(np.eye(3)), [1, 0, 0, 0])
    # 180-degree rotations (trace = -1) take the other branches
    for R in (G.rot_x(np.pi), G.rot_y(np.pi), G.rot_z(np.pi)):
        np.testing.assert_allclose(G.rotation_from_quat_wxyz(G.quat_wxyz_from_rotation(R)), R, atol=1e-12)


def test_cam_from_world_and_angles():
    T = random_poses(5, seed=2)
    np.testing.assert_allclose(G.cam_from_world(T) @ T, np.tile(np.eye(4), (5, 1, 1)), atol=1e-12)
    assert G.rotation_angle_rad(G.rot_y(0.3), G.rot_y(-0.2)) == pytest.approx(0.5)
    for pitch in (0.0, 0.7, np.pi / 2):
        assert G.yaw_of(pose_from_xyz_yaw_pitch(0, 0, 0, 1.1, pitch)) == pytest.approx(1.1)
    R = G.rotate_about_vertical(pose_from_xyz_yaw_pitch(1, 0, 0, 0, 0), np.pi, centre=(0, 0, 0))
    np.testing.assert_allclose(R[:3, 3], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(G.translate_pose(np.eye(4), [1, 2, 3])[:3, 3], [1, 2, 3])
