"""synth_scenes/culling.py: face runs, the conservative frustum test, range merging (pure NumPy)."""

import numpy as np
import pytest

from synth_scenes.culling import face_runs, merge_ranges, visible_runs
from synth_scenes.geometry import cam_from_world, look_at
from synth_scenes.raster import clip_from_cam


def _clip_from_world(world_from_cam, yfov=1.2, aspect=1.3, znear=0.05, zfar=10.0):
    return clip_from_cam(yfov, aspect, znear, zfar) @ cam_from_world(world_from_cam)


def test_face_runs_partition_the_faces_in_order():
    rng = np.random.default_rng(0)
    tri = rng.normal(size=(1000, 3, 3))
    runs = face_runs(tri, 64)
    assert len(runs) == 16
    assert runs.first[0] == 0 and np.all(runs.first[1:] == runs.first[:-1] + runs.count[:-1])
    assert runs.count.sum() == 1000 and runs.count.max() == 64
    for f, c, lo, hi in zip(runs.first, runs.count, runs.lo, runs.hi):
        pts = tri[f : f + c].reshape(-1, 3)
        np.testing.assert_array_equal(lo, pts.min(axis=0))
        np.testing.assert_array_equal(hi, pts.max(axis=0))
    assert len(face_runs(np.zeros((0, 3, 3)), 8)) == 0
    with pytest.raises(ValueError, match="shape"):
        face_runs(np.zeros((4, 3)), 8)
    with pytest.raises(ValueError, match="run_faces"):
        face_runs(tri, 0)


def test_visible_runs_never_drops_a_box_with_a_point_in_view():
    """Conservative: any box holding a point that projects inside the view volume is kept."""
    rng = np.random.default_rng(1)
    for trial in range(20):
        eye = rng.uniform(-3, 3, 3)
        cam = look_at(eye, eye + rng.normal(size=3))
        M = _clip_from_world(cam)
        centre = rng.uniform(-12, 12, (300, 3))
        half = rng.uniform(0.01, 1.5, (300, 3))
        lo, hi = centre - half, centre + half
        keep = visible_runs(M, lo, hi)
        pts = lo[:, None, :] + rng.uniform(size=(300, 64, 3)) * (hi - lo)[:, None, :]  # samples in each box
        clip = pts @ M[:3, :3].T + M[:3, 3]
        w = pts @ M[3, :3] + M[3, 3]
        inside = (np.abs(clip) <= w[..., None]).all(axis=-1).any(axis=-1)
        assert not np.any(inside & ~keep), trial
        assert (~keep).sum() > 50  # and it does cull


def test_visible_runs_culls_what_is_behind_and_batches():
    cam = look_at([0.0, 1.5, 0.0], [0.0, 1.5, -1.0])  # looking along -z
    lo = np.array([[-1.0, 1.0, -5.0], [-1.0, 1.0, 3.0], [-1.0, 1.0, -30.0], [40.0, 1.0, -5.0]])
    hi = lo + 0.5
    M = _clip_from_world(cam)
    np.testing.assert_array_equal(visible_runs(M, lo, hi), [True, False, False, False])  # ahead, behind, far, aside
    cam2 = look_at([0.0, 1.5, 0.0], [0.0, 1.5, 1.0])
    both = visible_runs(np.stack([M, _clip_from_world(cam2)]), lo, hi)
    assert both.shape == (2, 4)
    np.testing.assert_array_equal(both[1], visible_runs(_clip_from_world(cam2), lo, hi))
    np.testing.assert_array_equal(both[1], [False, True, False, False])
    with pytest.raises(ValueError, match="4, 4"):
        visible_runs(np.eye(3), lo, hi)


def test_merge_ranges_joins_touching_kept_ranges():
    first = np.array([0, 10, 20, 30, 40])
    count = np.array([10, 10, 10, 10, 5])
    f, c = merge_ranges(first, count, np.array([True, True, False, True, True]))
    np.testing.assert_array_equal(f, [0, 30])
    np.testing.assert_array_equal(c, [20, 15])
    f, c = merge_ranges(first, count, np.zeros(5, dtype=bool))
    assert len(f) == 0 and len(c) == 0
    f, c = merge_ranges(first, count, np.ones(5, dtype=bool))
    np.testing.assert_array_equal(f, [0])
    np.testing.assert_array_equal(c, [45])
