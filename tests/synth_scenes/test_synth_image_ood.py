"""synth_scenes/image_ood.py: render conditions, the image effects (one test block per kind), the renderer's use."""

import os
import subprocess
import sys

import numpy as np
import pytest

from synth_scenes import get_ood_family, get_renderer
from synth_scenes.image_ood import (
    IMAGE_EFFECTS,
    EffectContext,
    RenderConditions,
    apply_effect,
    as_conditions,
    frame_seed,
)
from synth_scenes.render import BACKENDS

KINDS = list(IMAGE_EFFECTS)


def _diff(a, b) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


@pytest.fixture(scope="module")
def clean(gl_ok, scenes):
    """A corridor view (48 px): pose, rgb and depth, clean."""
    scene = scenes["corridor"]
    T = scene.test_poses(1, np.random.default_rng(0))[0]
    rgb, depth = get_renderer(48, 48).render(scene, T, depth=True)
    return scene, T, rgb, depth


# ------------------------------------------------------------------------------------ conditions
def test_conditions_defaults_and_record():
    c = RenderConditions()
    assert (c.light_scale, c.effect, c.level, c.seed) == (1.0, "none", 0.0, 0)
    assert not c.has_effect and c.record() == {}
    assert RenderConditions(0.5).record() == {}
    assert as_conditions(np.array([1.0, 0.5])) == [RenderConditions(), RenderConditions(0.5)]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"light_scale": 0.0}, r"light_scale must be in \(0, 1\]"),
        ({"effect": "castle", "level": 1.0}, "unknown image effect 'castle'"),
        ({"effect": "none", "level": 1.0}, "effect 'none' takes level 0"),
        ({"seed": -1}, r"render seed must be an integer in \[0, 2\*\*63\)"),
        ({"seed": 1.5}, r"render seed must be an integer"),
    ],
)
def test_conditions_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RenderConditions(**kwargs)


def test_frame_seed_is_stable_and_spreads():
    assert frame_seed(0, 1, 2) == frame_seed(0, 1, 2)
    assert len({frame_seed(0, 1, j) for j in range(100)}) == 100
    assert all(0 <= frame_seed(7, j) < 2**63 for j in range(20))


def test_renderer_conditions_match_light_scale(gl_ok, scenes):
    """Conditions without an effect render exactly what ``light_scale`` renders, on both backends."""
    scene = scenes["room"]
    T = scene.test_poses(3, np.random.default_rng(1))
    for backend in BACKENDS:
        r = get_renderer(24, 24, backend=backend)
        want = r.render_many(scene, T, light_scale=np.array([1.0, 0.5, 0.3]))
        got = r.render_many(scene, T, conditions=as_conditions([1.0, 0.5, 0.3]))
        assert got.tobytes() == want.tobytes()
        assert r.render(scene, T[1], conditions=RenderConditions(0.5)).tobytes() == want[1].tobytes()


def test_renderer_bad_conditions(gl_ok, scenes):
    scene = scenes["room"]
    T = scene.test_poses(2, np.random.default_rng(1))
    r = get_renderer(8, 8)
    with pytest.raises(ValueError, match="give the light scale inside conditions"):
        r.render_many(scene, T, light_scale=0.5, conditions=RenderConditions())
    with pytest.raises(ValueError, match="a sequence of 2 of them, got 3"):
        r.render_many(scene, T, conditions=[RenderConditions()] * 3)
    with pytest.raises(ValueError, match="conditions must be a RenderConditions, got dict"):
        r.render(scene, T[0], conditions={})


# ------------------------------------------------------------------------------------ every kind
@pytest.mark.parametrize("kind", KINDS)
def test_kind_is_an_ood_family(kind):
    fam = get_ood_family(kind)
    assert fam.kind == "image" and fam.effect == kind and fam.unit == IMAGE_EFFECTS[kind].unit
    assert fam.is_in_distribution(fam.default_levels[0]) and len(fam.default_levels) >= 3
    lv = np.array(fam.default_levels)
    assert np.array_equal(fam.distance(distance_m=0, distance_deg=0, light_scale=1, level=lv), lv)
    c = fam.conditions(fam.default_levels[2], seed=5)
    assert (c.effect, c.level, c.seed, c.light_scale) == (kind, fam.default_levels[2], 5, 1.0)


@pytest.mark.parametrize("kind", KINDS)
def test_kind_level_zero_is_the_clean_render(kind, clean):
    scene, T, rgb, depth = clean
    for backend in BACKENDS:
        r = get_renderer(48, 48, backend=backend)
        ref, ref_d = r.render(scene, T, depth=True)
        got, got_d = r.render(scene, T, depth=True, conditions=RenderConditions(effect=kind, level=0.0, seed=3))
        assert got.tobytes() == ref.tobytes() and got_d.tobytes() == ref_d.tobytes()


@pytest.mark.parametrize("kind", KINDS)
def test_kind_grows_with_level(kind, clean):
    """Mean absolute difference to the clean image increases strictly over the default levels."""
    scene, T, rgb, _ = clean
    r = get_renderer(48, 48)
    levels = get_ood_family(kind).default_levels
    conds = [RenderConditions(effect=kind, level=lv, seed=11) for lv in levels]
    images = r.render_many(scene, np.repeat(T[None], len(levels), 0), conditions=conds)
    d = [_diff(im, rgb) for im in images]
    assert d[0] == 0.0 and all(b > a for a, b in zip(d, d[1:])), d


@pytest.mark.parametrize("kind", KINDS)
def test_kind_is_seeded_and_backend_independent(kind, clean):
    """Same seed -> same bytes (render and render_many); the effect is one function on any backend's output."""
    scene, T, rgb, depth = clean
    level = get_ood_family(kind).default_levels[-1]
    c = RenderConditions(effect=kind, level=level, seed=123)
    for backend in BACKENDS:
        r = get_renderer(48, 48, backend=backend)
        base, base_d = r.render(scene, T, depth=True)
        a = r.render(scene, T, conditions=c)
        b = r.render_many(scene, T[None], conditions=[c])[0]
        want, _ = apply_effect(base, c, EffectContext(base_d, T, r.K))
        assert a.tobytes() == b.tobytes() == want.tobytes()


@pytest.mark.parametrize("kind", KINDS)
def test_kind_bad_levels(kind):
    fam = get_ood_family(kind)
    top = IMAGE_EFFECTS[kind].max_level
    for bad in (-0.1, float("nan"), float("inf"), top * 2 + 1):
        with pytest.raises(ValueError, match=f"^{kind} level must be a finite number in") as err:
            fam.check_level(bad)
        assert "\n" not in str(err.value)
        with pytest.raises(ValueError, match=f"^{kind} level must be"):
            RenderConditions(effect=kind, level=bad)
    with pytest.raises(ValueError, match=f"^{kind} level must be a number, got 'x'"):
        fam.check_level("x")


_EFFECTS_HASH = """
import hashlib
import numpy as np
from synth_scenes import get_ood_family, get_renderer, make_scene
from synth_scenes.image_ood import IMAGE_EFFECTS, RenderConditions
scene = make_scene("corridor")
T = scene.test_poses(1, np.random.default_rng(0))[0]
r = get_renderer(48, 48)
h = hashlib.sha256()
for kind in IMAGE_EFFECTS:
    c = RenderConditions(effect=kind, level=get_ood_family(kind).default_levels[-1], seed=9)
    h.update(r.render(scene, T, conditions=c).tobytes())
print(h.hexdigest())
"""


def test_effects_do_not_depend_on_threads_or_process(gl_ok):
    """Every effect's bytes are the same in a fresh process with 1 and with 4 BLAS / OpenMP threads."""
    digests = []
    for threads in ("1", "4"):
        env = {**os.environ, "OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
        out = subprocess.run([sys.executable, "-c", _EFFECTS_HASH], env=env, capture_output=True, text=True, check=True)
        digests.append(out.stdout.strip())
    assert digests[0] == digests[1] and len(digests[0]) == 64


# ------------------------------------------------------------------------------------ blur
def test_blur_keeps_mean_and_smooths():
    """A Gaussian preserves the mean (reflected edges) and flattens a checkerboard more at larger sigma."""
    yy, xx = np.mgrid[:16, :16]
    board = np.repeat((((yy + xx) % 2) * 200 + 20).astype(np.uint8)[..., None], 3, 2)
    ctx = EffectContext(None, np.eye(4), np.eye(3))
    spread = []
    for sigma in (0.5, 1.0, 2.0):
        out, depth = apply_effect(board, RenderConditions(effect="blur", level=sigma), ctx)
        assert depth is None and abs(out.mean() - board.mean()) < 0.5
        spread.append(out.std())
    assert spread[0] > spread[1] > spread[2] and spread[2] < 5.0


# ------------------------------------------------------------------------------------ noise
def test_noise_sigma_and_seed():
    """On mid grey (no clipping) the noise has mean 0 and std sigma * sqrt(1 + I/255); seeds differ."""
    grey = np.full((64, 64, 3), 128, np.uint8)
    ctx = EffectContext(None, np.eye(4), np.eye(3))
    a, _ = apply_effect(grey, RenderConditions(effect="noise", level=10.0, seed=1), ctx)
    b, _ = apply_effect(grey, RenderConditions(effect="noise", level=10.0, seed=2), ctx)
    again, _ = apply_effect(grey, RenderConditions(effect="noise", level=10.0, seed=1), ctx)
    e = a.astype(float) - 128
    assert abs(e.mean()) < 0.3 and abs(e.std() - 10.0 * np.sqrt(1 + 128 / 255)) < 0.3
    assert a.tobytes() == again.tobytes() and a.tobytes() != b.tobytes()


# ------------------------------------------------------------------------------------ occlusion
def test_occlusion_covers_the_fraction(clean):
    """The occluder covers round(level * side) rows or columns from one side, with its colour and depth."""
    scene, T, rgb, depth = clean
    r = get_renderer(48, 48)
    for seed in range(6):
        c = RenderConditions(light_scale=0.5, effect="occlusion", level=0.25, seed=seed)
        out, d = r.render(scene, T, depth=True, conditions=c)
        covered = d == np.float32(0.15)
        assert covered.sum() == 12 * 48
        assert (covered.all(0) | covered.all(1)).any()  # full rows or full columns
        assert np.array_equal(out[covered], np.broadcast_to([46, 40, 34], (12 * 48, 3)))
        assert out[~covered].tobytes() == r.render(scene, T, light_scale=0.5)[~covered].tobytes()


# ------------------------------------------------------------------------------------ appearance
def test_appearance_recolours_only_the_floor(clean):
    """Only floor pixels (back-projected to y = 0: below the horizon here) change, more at a larger strength."""
    scene, T, rgb, depth = clean
    r = get_renderer(48, 48)
    out = r.render(scene, T, conditions=RenderConditions(effect="appearance", level=1.0))
    changed = np.abs(out.astype(int) - rgb).sum(-1) > 0
    rows = np.nonzero(changed)[0]
    assert changed.sum() > 48 * 4 and rows.min() > 24  # floor pixels only, in the lower half
    half, _ = apply_effect(rgb, RenderConditions(effect="appearance", level=0.5), EffectContext(depth, T, r.K))
    assert _diff(half[changed], rgb[changed]) < _diff(out[changed], rgb[changed])
    with pytest.raises(ValueError, match="needs the depth"):
        apply_effect(rgb, RenderConditions(effect="appearance", level=0.5), EffectContext(None, T, r.K))
