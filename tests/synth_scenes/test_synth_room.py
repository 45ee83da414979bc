"""synth_scenes/room.py: rotational symmetry (180° and 90°)."""

import numpy as np
import pytest

from synth_scenes import make_scene
from synth_scenes.geometry import rotate_about_vertical


def test_identical_under_180_degree_rotation(renderer, scenes, image_diff):
    scene = scenes["room"]
    for T in scene.test_poses(3, np.random.default_rng(2)):
        a = renderer.render(scene, T)
        b = renderer.render(scene, rotate_about_vertical(T, np.pi))
        assert image_diff(a, b) < 0.5
        assert image_diff(a, renderer.render(scene, rotate_about_vertical(T, np.pi / 2))) > 3.0


def test_symmetric_poses_render_identically_90(renderer, image_diff):
    scene = make_scene("room", symmetry=90, width=7.0, length=7.0)
    T = scene.test_poses(1, np.random.default_rng(4))[0]
    S = scene.symmetric_poses(T)
    assert len(S) == 4
    ref = renderer.render(scene, T)
    for pose in S[1:]:
        assert image_diff(ref, renderer.render(scene, pose)) < 0.5


def test_symmetric_poses_180_and_landmarks_break_it(renderer, scenes, image_diff):
    T = scenes["room"].mapped_trajectory(8)[3]
    S = scenes["room"].symmetric_poses(T)
    assert len(S) == 2
    np.testing.assert_allclose(S[1][:3, 3], [-T[0, 3], T[1, 3], -T[2, 3]], atol=1e-9)
    marked = make_scene("room", landmarks=6, seed=1)
    diffs = [
        image_diff(renderer.render(marked, P), renderer.render(marked, marked.symmetric_poses(P)[1]))
        for P in marked.mapped_trajectory(8)
    ]
    assert max(diffs) > 1.0


def test_validation():
    with pytest.raises(ValueError, match="180 or 90"):
        make_scene("room", symmetry=120)
    with pytest.raises(ValueError, match="too large"):
        make_scene("room", loop_radius=3.0)
