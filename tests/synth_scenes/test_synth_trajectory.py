"""synth_scenes/trajectory.py: PathPoints."""

import numpy as np
import pytest

from synth_scenes import pose_from_xyz_yaw_pitch
from synth_scenes.trajectory import PathPoints


def test_poses_match_pose_from_xyz_yaw_pitch():
    rng = np.random.default_rng(0)
    n = 6
    pos, yaw, pitch, roll = rng.normal(size=(n, 3)), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    pts = PathPoints(pos, yaw, pitch, np.tile([1.0, 0.0, 0.0], (n, 1)))
    T = pts.poses(roll)
    assert len(pts) == n and T.shape == (n, 4, 4)
    for i in range(n):
        np.testing.assert_allclose(T[i], pose_from_xyz_yaw_pitch(*pos[i], yaw[i], pitch[i], roll[i]), atol=1e-12)


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="PathPoints needs"):
        PathPoints(np.zeros((2, 3)), np.zeros(3), np.zeros(3), np.zeros((3, 3)))
