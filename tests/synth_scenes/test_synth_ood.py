"""synth_scenes/ood.py: OOD families as data — labels, distances, levels, seeds, pose offsets."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from synth_scenes import (
    FAMILIES,
    OOD_FAMILIES,
    OODFamily,
    axis_distance,
    distance_to_trajectory,
    get_ood_family,
    ood_labels,
)
from synth_scenes.image_ood import IMAGE_EFFECTS
from synth_scenes.ood import NOT_OOD, name_code
from synth_scenes.trajectory import PathPoints


def test_registry_order_and_names():
    assert list(OOD_FAMILIES) == ["lateral", "height", "yaw", "pitch", "light", "unseen", *IMAGE_EFFECTS]
    assert list(IMAGE_EFFECTS) == ["blur", "noise", "occlusion", "appearance"]
    for name, fam in OOD_FAMILIES.items():
        assert isinstance(fam, OODFamily) and fam.name == name
        assert fam.default_levels[0] == fam.in_distribution_level
    with pytest.raises(ValueError, match=r"unknown OOD family 'fog'; choose from \['lateral'"):
        get_ood_family("fog")


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("ood", list(OOD_FAMILIES))
def test_every_family_labels_in_distribution_levels_and_distance_grows(scenes, family, ood):
    """The property the evaluation relies on, for every registered OOD family (light included):
    the in-distribution level is labelled in distribution, the others OOD, and the per-frame
    distance along the family's own axis grows with the level.

    The same random stream at every level (common random numbers) isolates the effect of the
    level. Growth is asserted per step up to a small margin: in the room the mapped loop turns by
    ~14 deg within ``ANGLE_RADIUS_M`` + jitter, so yaw levels 0.1 and 0.2 rad measure no farther than
    level 0 (a plateau, measured: 1.094 / 1.094 / 1.148 deg mean); the overall growth must be clear."""
    scene = scenes[family]
    fam = get_ood_family(ood)
    ref = scene.reference_trajectory()
    levels = scene.default_levels(ood)
    assert fam.is_in_distribution(levels[0])
    means, labels = [], []
    for level in levels:
        poses = scene.ood_poses(ood, level, 100, np.random.default_rng(name_code(f"{family}{ood}")))
        d_m, d_deg = distance_to_trajectory(poses, ref)
        ls = np.full(len(poses), scene.ood_light_scale(ood, level))
        labels.append(ood_labels([ood] * len(poses), [level] * len(poses)))
        lv = np.full(len(poses), level)
        d_fam = fam.distance(distance_m=d_m, distance_deg=d_deg, light_scale=ls, level=lv)
        np.testing.assert_array_equal(d_fam, axis_distance([ood] * len(poses), d_m, d_deg, ls, lv))
        means.append(d_fam.mean())
    assert not labels[0].any()
    assert all(lab.all() for lab in labels[1:])
    nominal = fam.level_distance(np.array(levels))
    assert nominal[0] == 0 and np.all(np.diff(nominal) > 0)
    margin = {"m": 1e-3, "deg": 0.05, "|ln s|": 1e-9}.get(fam.distance_unit, 1e-9)
    assert np.all(np.diff(means) > -margin), means  # sampled distance grows (jitter: small margin)
    assert means[-1] > means[0] + {"m": 0.3, "deg": 10.0, "|ln s|": 1.0}.get(fam.distance_unit, 0.0), means


def test_labels_and_axis_distance_for_mixed_frames():
    fams = ["none", "test", "", "light", "light", "yaw", "yaw", "lateral"]
    levels = [0.0, 0.5, 3.0, 1.0, 0.3, 0.0, 0.2, 0.25]
    assert ood_labels(fams, levels).tolist() == [False, False, False, False, True, False, True, True]
    d = axis_distance(fams, distance_m=np.arange(8.0), distance_deg=10 * np.arange(8.0), light_scale=np.full(8, 0.5))
    np.testing.assert_allclose(d, [0, 0, 0, np.log(2), np.log(2), 50, 60, 7])
    with pytest.raises(ValueError, match="unknown OOD family 'weather'"):
        ood_labels(["weather"], [1.0])
    with pytest.raises(ValueError, match="same length"):
        ood_labels(["yaw", "yaw"], [1.0])
    assert "none" in NOT_OOD


def test_seed_codes_come_from_names_not_positions():
    """A family's seed code is a function of its name alone: the same in fresh interpreters with other
    string-hash seeds, distinct across the registered names, a seed numpy takes, kept by a redefined family."""
    codes = {name: fam.seed_code for name, fam in OOD_FAMILIES.items()}
    script = "import json; from synth_scenes import OOD_FAMILIES as F; print(json.dumps({n: f.seed_code for n, f in F.items()}))"
    for hash_seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        r = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        assert json.loads(r.stdout.splitlines()[-1]) == codes
    assert len(set(codes.values())) == len(codes)
    for code in codes.values():
        np.random.default_rng(code)  # a valid seed: a non-negative int
        assert isinstance(code, int) and code >= 0
    moved = OODFamily("yaw", "offset", "rad", "copy", 0.0, (0.0, 1.0), "deg", "yaw")
    assert moved.seed_code == OOD_FAMILIES["yaw"].seed_code


def test_light_scale_levels_and_far_levels():
    light, yaw = get_ood_family("light"), get_ood_family("yaw")
    assert light.light_scale(0.3) == 0.3 and yaw.light_scale(0.3) == 1.0
    assert light.is_in_distribution(1.0) and not light.is_in_distribution(0.7)
    assert yaw.is_in_distribution(np.array([0.0, 0.1])).tolist() == [True, False]
    # the benchmark's rule: the farther ceil(k/2) of the k OOD levels, nearest first
    assert yaw.far_levels([0.0, 0.1, 0.2, 0.4, 0.8]) == (0.4, 0.8)
    assert yaw.far_levels([0.8, 0.1, 0.2, 0.4, 1.6]) == (0.4, 0.8, 1.6)
    assert light.far_levels([1.0, 0.7, 0.5, 0.3, 0.15]) == (0.3, 0.15)
    np.testing.assert_allclose(yaw.level_distance(0.5), np.rad2deg(0.5))
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="light_scale must be in"):
            light.check_level(bad)
    with pytest.raises(ValueError, match=r"yaw level must be a finite number >= 0 \(rad\)"):
        yaw.check_level(-0.1)
    with pytest.raises(ValueError, match="must be a number"):
        yaw.check_level("0.1")


def test_apply_offsets_along_the_axis():
    n = 3
    pts = PathPoints(np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.tile([1.0, 0.0, 0.0], (n, 1)))
    signed = np.array([-0.5, 0.0, 0.5])
    np.testing.assert_allclose(get_ood_family("lateral").apply(pts, signed).position[:, 0], signed)
    np.testing.assert_allclose(get_ood_family("height").apply(pts, signed).position[:, 1], signed)
    np.testing.assert_allclose(get_ood_family("yaw").apply(pts, signed).yaw, signed)
    np.testing.assert_allclose(get_ood_family("pitch").apply(pts, 0.2).pitch, 0.2)
    assert np.all(pts.position == 0)  # the input is not modified
    with pytest.raises(ValueError, match="offset families"):
        get_ood_family("unseen").apply(pts, 1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kind="blur"), "kind must be one of"),
        (dict(unit="ft"), "unit must be one of"),
        (dict(distance_unit="px"), "distance_unit must be one of"),
        (dict(offset_axis=None), "offset_axis"),
        (dict(kind="image", unit="px", distance_unit="px", offset_axis=None), "effect must name one of"),
        (dict(kind="image", unit="m", distance_unit="m", offset_axis=None, effect="blur"), "unit must be one of"),
        (dict(kind="image", unit="px", distance_unit="px", offset_axis=None, effect="castle"), "effect must name"),
        (dict(default_levels=(0.5, 1.0)), "must start with"),
        (dict(name="none"), "reserved"),
        (dict(name="not a name"), "identifier"),
    ],
)
def test_family_validation(kwargs, match):
    base = dict(
        name="roll",
        kind="offset",
        unit="rad",
        description="d",
        in_distribution_level=0.0,
        default_levels=(0.0, 0.1),
        distance_unit="deg",
        offset_axis="yaw",
    )
    with pytest.raises(ValueError, match=match):
        OODFamily(**{**base, **kwargs})
