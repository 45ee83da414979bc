"""reloc/benchmark/sets.py: the rendered sets carry synth_scenes' OOD semantics; pixel novelty finds controls."""

import numpy as np
import pytest

from reloc.benchmark.sets import axis_novelty, pixel_novelty, render_sets
from synth_scenes import get_renderer, make_scene


@pytest.fixture(scope="module")
def sets(gl):
    scene = make_scene("corridor", seed=0, landmarks=0)
    return render_sets(
        scene,
        get_renderer(32, 32),
        np.random.default_rng(0),
        train_frames=80,
        test_frames=16,
        ood_frames=6,
        ood_families=("lateral", "light", "unseen"),
    )


def test_sets_skip_in_distribution_levels_and_label_every_frame(sets):
    lab = sets.frames.labels
    assert len(sets.frames) == len(lab) == sets.frames.images.shape[0]
    assert set(lab.family) == {"test", "lateral", "light", "unseen"}
    assert not np.any((lab.family == "light") & (lab.level == 1.0))  # scale 1 is the test set itself
    assert not np.any((lab.family == "lateral") & (lab.level == 0.0))
    assert lab.in_distribution[lab.family == "test"].all() and not lab.in_distribution[lab.family != "test"].any()
    light = lab.family == "light"
    np.testing.assert_allclose(lab.distance[light], np.abs(np.log(lab.level[light])))  # |ln s|
    assert np.allclose(sets.frames.light_scale[light], lab.level[light])
    lat = lab.family == "lateral"
    means = [lab.distance[lat & (lab.level == lv)].mean() for lv in np.unique(lab.level[lat])]
    assert np.all(np.diff(means) > 0)  # the mean distance grows with the level (frames jitter around it)


def test_pixel_novelty_tells_signals_from_controls(sets):
    nov = pixel_novelty(sets.train_images, sets.frames.images)
    assert nov.shape == (len(sets.frames),) and np.all(nov >= 0)
    assert np.allclose(pixel_novelty(sets.train_images, sets.train_images[:5]), 0)  # a mapped view: 0
    auroc = axis_novelty(nov, sets.frames.labels)
    assert auroc["light"] > 0.9 and auroc["lateral"] > 0.75
    # the periodic corridor beyond its mapped extent looks like the map: no image can tell
    assert auroc["unseen"] < 0.75


def test_image_families_are_sets_and_leave_the_others_alone(gl):
    """Image OOD families render test-like poses with their effect (distance = level); adding them after
    another family leaves that family's frames (poses and pixels) unchanged."""
    scene = make_scene("corridor", seed=0, landmarks=0)
    kw = dict(train_frames=8, test_frames=4, ood_frames=3)
    only = render_sets(scene, get_renderer(24, 24), np.random.default_rng(1), ood_families=("yaw",), **kw)
    both = render_sets(
        scene, get_renderer(24, 24), np.random.default_rng(1), ood_families=("yaw", "blur", "occlusion"), **kw
    )
    n = len(only.frames)
    assert both.frames.images[:n].tobytes() == only.frames.images.tobytes()
    assert np.array_equal(both.frames.world_from_cam[:n], only.frames.world_from_cam)
    lab = both.frames.labels
    for name in ("blur", "occlusion"):
        sel = lab.family == name
        assert sel.sum() == 3 * 4 and not lab.in_distribution[sel].any()
        np.testing.assert_array_equal(lab.distance[sel], lab.level[sel])
        conds = [c for c, s in zip(both.frames.conditions, sel) if s]
        assert {c.effect for c in conds} == {name} and len({c.seed for c in conds}) == len(conds)
    assert all(c.effect == "none" for c, f in zip(both.frames.conditions, lab.family) if f in ("test", "yaw"))
