"""synth_scenes/scene.py: the family template — trajectories, OOD poses, free space, symmetry, maps."""

import json

import numpy as np
import pytest

from synth_scenes import FAMILIES, FreeSpaceError, Scene, distance_to_trajectory, make_scene
from synth_scenes.ood import OOD_FAMILIES

FAMS = sorted(FAMILIES)


@pytest.mark.parametrize("family", FAMS)
def test_mapped_trajectory(scenes, family):
    scene = scenes[family]
    assert isinstance(scene, Scene)
    nominal = scene.mapped_trajectory(50)
    assert nominal.shape == (50, 4, 4)
    d_m, d_deg = distance_to_trajectory(nominal, scene.reference_trajectory())
    assert d_m.max() < 0.02 and d_deg.max() < 1.0  # on the path
    a = scene.mapped_trajectory(50, np.random.default_rng(3))
    b = scene.mapped_trajectory(50, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    jitter = np.linalg.norm(a[:, :3, 3] - nominal[:, :3, 3], axis=1)
    assert 0.0 < jitter.mean() < 0.2
    R = a[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.tile(np.eye(3), (50, 1, 1)), atol=1e-9)
    assert np.all(scene.free_space_contains(a[:, :3, 3]))


@pytest.mark.parametrize("family", FAMS)
def test_test_poses_are_new_samples_of_the_same_path(scenes, family):
    scene = scenes[family]
    test = scene.test_poses(40, np.random.default_rng(1))
    train = scene.mapped_trajectory(40, np.random.default_rng(1))
    assert not np.allclose(test, train)
    d_m, _ = distance_to_trajectory(test, scene.reference_trajectory())
    assert d_m.max() < 0.3


@pytest.mark.parametrize("family", FAMS)
@pytest.mark.parametrize("ood", OOD_FAMILIES)
def test_all_ood_poses_are_in_free_space(scenes, family, ood):
    scene = scenes[family]
    levels = scene.default_levels(ood)
    assert len(levels) >= 4
    for i, level in enumerate(levels):
        poses = scene.ood_poses(ood, level, 25, np.random.default_rng(i))
        assert poses.shape == (25, 4, 4)
        assert np.all(scene.free_space_contains(poses[:, :3, 3])), (ood, level)
    assert scene.ood_light_scale(ood, levels[-1]) == (levels[-1] if ood == "light" else 1.0)


@pytest.mark.parametrize("family", FAMS)
@pytest.mark.parametrize("ood, column", [("lateral", 0), ("yaw", 1), ("unseen", 0), ("height", 0), ("pitch", 1)])
def test_ood_distance_grows_with_level(scenes, family, ood, column):
    scene = scenes[family]
    ref = scene.reference_trajectory()
    means = []
    for i, level in enumerate(scene.default_levels(ood)):
        poses = scene.ood_poses(ood, level, 60, np.random.default_rng(10 + i))
        means.append(distance_to_trajectory(poses, ref)[column].mean())
    assert means[0] < (0.12 if column == 0 else 6.0)  # level 0 = in distribution
    assert np.all(np.diff(means) > -1e-3), means
    assert means[-1] > means[0] + (0.3 if column == 0 else 10.0), means


def test_light_ood_and_bad_levels(scenes):
    scene = scenes["corridor"]
    assert scene.ood_light_scale("light", 0.3) == 0.3
    with pytest.raises(ValueError, match="unknown OOD family"):
        scene.ood_poses("weather", 1.0, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="light_scale"):
        scene.ood_poses("light", 0.0, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match=">= 0"):
        scene.ood_poses("yaw", -0.1, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="maximum"):
        scene.ood_poses("unseen", 1e3, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="Generator"):
        scene.test_poses(3, 0)
    with pytest.raises(ValueError, match="positive integer"):
        scene.mapped_trajectory(0)


@pytest.mark.parametrize("family", FAMS)
def test_free_space_and_clamp(scenes, family):
    scene = scenes[family]
    (x0, x1), (z0, z1) = scene.bounds
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(x0 - 1, x1 + 1, 300), rng.uniform(-1, 6, 300), rng.uniform(z0 - 1, z1 + 1, 300)]
    inside = scene.free_space_contains(pts)
    assert inside.dtype == bool and 0 < inside.sum() < len(pts)
    assert not scene.free_space_contains([x0 - 0.5, 1.0, (z0 + z1) / 2])
    assert not scene.free_space_contains([(x0 + x1) / 2, -0.1, (z0 + z1) / 2])  # below the floor
    for p in pts[:80]:
        q = scene.clamp_to_free_space(p)
        assert scene.free_space_contains(q)
        if scene.free_space_contains(p):
            np.testing.assert_allclose(q, p, atol=1e-5)
    for b in scene.obstacles[:20]:  # inside an obstacle → pushed out
        centre = (np.array(b.lo) + np.array(b.hi)) / 2
        assert not scene.free_space_contains(centre)
        assert scene.free_space_contains(scene.clamp_to_free_space(centre))


@pytest.mark.parametrize("family", FAMS)
def test_maps_and_extent(scenes, family):
    scene = scenes[family]
    (x0, x1), (z0, z1) = scene.bounds
    assert x0 < x1 and z0 < z1
    outline = scene.top_down_outline()
    assert all(line.ndim == 2 and line.shape[1] == 2 for line in outline)
    np.testing.assert_allclose(outline[0].min(axis=0), [x0, z0])
    extent = scene.mapped_extent
    json.dumps(extent)
    assert extent["description"] and extent["length_m"] > 0
    ref = scene.reference_trajectory()
    assert np.all(ref[:, 0, 3] >= extent["x"][0] - 1e-6) and np.all(ref[:, 0, 3] <= extent["x"][1] + 1e-6)


@pytest.mark.parametrize("family", FAMS)
def test_symmetric_poses_structure(scenes, family):
    scene = scenes[family]
    T = scene.mapped_trajectory(9)[4]
    S = scene.symmetric_poses(T)
    assert S.ndim == 3 and S.shape[1:] == (4, 4) and len(S) >= 2
    np.testing.assert_array_equal(S[0], T)
    # every symmetric pose is a rigid copy: same height, rotation differs only about the vertical
    np.testing.assert_allclose(S[:, 1, 3], T[1, 3])
    np.testing.assert_allclose(S[:, 1, :3], np.tile(T[1, :3], (len(S), 1)), atol=1e-9)
    with pytest.raises(ValueError):
        scene.symmetric_poses(np.eye(3))


@pytest.mark.parametrize("family", FAMS)
def test_landmarks_depend_on_seed(family):
    a = make_scene(family, seed=1, landmarks=4)
    b = make_scene(family, seed=1, landmarks=4)
    c = make_scene(family, seed=2, landmarks=4)
    assert len(a.landmarks) == 4
    assert a.landmarks == b.landmarks
    assert a.landmarks != c.landmarks
    base = make_scene(family, seed=1)
    assert len(a.obstacles) == len(base.obstacles) + 4
    # landmarks keep the mapped path free
    assert np.all(a.free_space_contains(a.mapped_trajectory(30)[:, :3, 3]))


@pytest.mark.parametrize("family", FAMS)
def test_free_box_and_uniform_free_positions(scenes, family):
    scene = scenes[family]
    lo, hi = scene.free_box()
    assert lo.shape == hi.shape == (3,) and np.all(lo < hi)
    c = scene.params.clearance
    (x0, x1), (z0, z1) = scene.bounds
    np.testing.assert_allclose([lo[0], hi[0], lo[2], hi[2]], [x0 + c, x1 - c, z0 + c, z1 - c])
    p = scene.sample_free_positions(2000, np.random.default_rng(0))
    assert p.shape == (2000, 3) and np.all(scene.free_space_contains(p))
    assert np.all(p >= lo) and np.all(p <= hi)
    np.testing.assert_array_equal(p, scene.sample_free_positions(2000, np.random.default_rng(0)))
    # uniform: the mean of each axis lies near the middle of the free box (obstacles shift it a little)
    width = hi - lo
    assert np.all(np.abs(p.mean(axis=0) - (lo + hi) / 2) < 0.1 * width), (p.mean(axis=0), (lo + hi) / 2)
    # and the spread matches a uniform distribution's width / sqrt(12) within 15 %
    np.testing.assert_allclose(p.std(axis=0), width / np.sqrt(12), rtol=0.15)


def test_sample_free_positions_errors(scenes, monkeypatch):
    scene = make_scene("room", decor_per_wall=0)
    with pytest.raises(ValueError, match="positive integer"):
        scene.sample_free_positions(0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="Generator"):
        scene.sample_free_positions(3, 0)
    monkeypatch.setattr(scene, "free_space_contains", lambda p: np.zeros(len(p), dtype=bool))
    with pytest.raises(FreeSpaceError, match=r"found only 0 of 3 free positions in \d+ uniform draws"):
        scene.sample_free_positions(3, np.random.default_rng(0))


def test_scene_needs_a_config():
    with pytest.raises(ValueError, match="Scene needs a SceneConfig"):
        FAMILIES["room"]({"family": "room"})
