"""synth_scenes/render.py: bit-exact determinism, batches, exposure, projection, depth, light scale, caching."""

import hashlib
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from synth_scenes import (
    LIGHTING_PRESETS,
    Renderer,
    get_renderer,
    intrinsics_from_fov,
    look_at,
    make_scene,
    opencv_from_opengl,
    pose_from_xyz_yaw_pitch,
)
from synth_scenes import meshes as M
from synth_scenes.pbr import pyrender_backend
from synth_scenes.raster import BACKGROUND, MAX_LAYERS, lean_rasterizer
from synth_scenes.render import BACKENDS

FAMS = ("corridor", "room", "hall")
ROOT = Path(__file__).resolve().parents[2]


def first_pose(scene):
    return scene.mapped_trajectory(8)[2]


# ------------------------------------------------------------------------------------ determinism
_HASH_SCRIPT = """
import hashlib, sys
import numpy as np
from synth_scenes import get_renderer, make_scene
backend, n = sys.argv[1], int(sys.argv[2])
scene = make_scene("corridor", landmarks=3, seed=7)
poses = scene.test_poses(n, np.random.default_rng(11))
r = get_renderer(64, 64, backend=backend)
h = hashlib.sha256(poses.tobytes())
for i, T in enumerate(poses):
    if i % 10 == 0:
        rgb, depth = r.render(scene, T, depth=True, light_scale=0.5 + 0.5 * (i % 3) / 2)
        h.update(depth.tobytes())
    else:
        rgb = r.render(scene, T)
    h.update(rgb.tobytes())
print(h.hexdigest())
"""


def _hash_in_subprocess(backend: str, n: int) -> str:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    out = subprocess.run(
        [sys.executable, "-c", _HASH_SCRIPT, backend, str(n)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("backend, n", [("lean", 300), ("pyrender", 200)])
def test_bit_exact_across_processes(gl_ok, backend, n):
    """Same seed -> byte-identical poses, images and depth in two fresh interpreters.

    (Without the node sorting of synth_scenes.pbr, pyrender gave 3 of 300 such views different.)"""
    a = _hash_in_subprocess(backend, n)
    b = _hash_in_subprocess(backend, n)
    assert len(a) == 64 and a == b


@pytest.mark.parametrize("backend", BACKENDS)
def test_bit_exact_across_renderers_and_scene_objects(gl_ok, backend):
    """Two Renderer objects, and two Scene objects of one config (each uploaded anew), give the same bytes."""
    n = 150 if backend == "lean" else 100
    a = make_scene("corridor", landmarks=3, seed=7)
    poses = a.test_poses(n, np.random.default_rng(3))
    r1, r2 = Renderer(64, 64, backend=backend), Renderer(64, 64, backend=backend)
    ref = np.stack([r1.render(a, T) for T in poses])
    np.testing.assert_array_equal(ref, np.stack([r2.render(a, T) for T in poses]))
    for _ in range(2):
        b = make_scene("corridor", landmarks=3, seed=7)  # a new upload each time
        np.testing.assert_array_equal(ref, np.stack([r2.render(b, T) for T in poses]))


@pytest.mark.parametrize("family", FAMS)
def test_same_seed_identical_different_seed_different(renderer, family, image_diff):
    a = make_scene(family, seed=5, landmarks=3)
    b = make_scene(family, seed=5, landmarks=3)
    c = make_scene(family, seed=6, landmarks=3)
    poses = a.test_poses(4, np.random.default_rng(0))
    ia = renderer.render_many(a, poses)
    np.testing.assert_array_equal(ia, renderer.render_many(b, poses))
    assert image_diff(ia, renderer.render_many(c, poses)) > 1.0


# ------------------------------------------------------------------------------------ batches
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("family", FAMS)
def test_render_many_equals_single_renders(gl_ok, backend, family):
    scene = make_scene(family, landmarks=2, seed=1)
    n = MAX_LAYERS + 5 if backend == "lean" else 6  # lean: more than one pass
    poses = scene.test_poses(n, np.random.default_rng(2))
    scales = np.linspace(0.15, 1.0, n)
    r = Renderer(40, 30, 60.0, backend=backend)
    rgb, depth = r.render_many(scene, poses, depth=True, light_scale=scales)
    assert rgb.shape == (n, 30, 40, 3) and rgb.dtype == np.uint8
    assert depth.shape == (n, 30, 40) and depth.dtype == np.float32
    for i in range(n):
        one_rgb, one_depth = r.render(scene, poses[i], depth=True, light_scale=scales[i])
        np.testing.assert_array_equal(rgb[i], one_rgb)
        np.testing.assert_array_equal(depth[i], one_depth)
    np.testing.assert_array_equal(r.render_many(scene, poses[:3], light_scale=0.5), rgb_at(r, scene, poses[:3], 0.5))


def rgb_at(r, scene, poses, s):
    return np.stack([r.render(scene, T, light_scale=s) for T in poses])


def test_render_many_validates(renderer, scenes):
    scene = scenes["room"]
    poses = scene.mapped_trajectory(3)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        renderer.render_many(scene, poses, light_scale=np.ones(2))
    with pytest.raises(ValueError, match="light_scale"):
        renderer.render_many(scene, poses, light_scale=np.array([1.0, 0.0, 0.5]))
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        renderer.render_many(scene, poses[0])
    assert renderer.render_many(scene, poses[:0]).shape == (0, 48, 48, 3)


# ------------------------------------------------------------------------------------ exposure and light scale
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("family", FAMS)
@pytest.mark.parametrize("lighting", sorted(LIGHTING_PRESETS))
def test_images_neither_blank_nor_saturated(gl_ok, backend, family, lighting):
    scene = make_scene(family, lighting=lighting, landmarks=2)
    r = get_renderer(32, 32, backend=backend)
    for T in scene.test_poses(2, np.random.default_rng(1)):
        img = r.render(scene, T)
        assert img.shape == (32, 32, 3) and img.dtype == np.uint8
        assert 40 < img.mean() < 210, (family, lighting, img.mean())
        assert img.std() > 8, (family, lighting, img.std())
        assert (img >= 254).all(axis=-1).mean() < 0.25


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("family", FAMS)
def test_light_scale_is_monotone_in_brightness(gl_ok, backend, family):
    scene = make_scene(family, landmarks=2)
    poses = scene.test_poses(3, np.random.default_rng(4))
    r = get_renderer(32, 32, backend=backend)
    levels = (1.0, 0.7, 0.5, 0.3, 0.15)
    means = [r.render_many(scene, poses, light_scale=s).astype(float).mean() for s in levels]
    assert all(a > b + 2.0 for a, b in zip(means, means[1:])), means  # graded, a margin of 2 grey levels
    assert means[-1] < 0.6 * means[0], means  # -> dark (pixel values are gamma-encoded)


@pytest.mark.parametrize("backend", BACKENDS)
def test_light_scale_dims_without_rebuilding(gl_ok, backend, scenes):
    scene = scenes["corridor"]
    T = first_pose(scene)
    r = get_renderer(48, 48, backend=backend)
    r.render(scene, T)
    cache = lean_rasterizer()._scenes if backend == "lean" else pyrender_backend()._cache
    uploaded = cache[scene]
    means = [r.render(scene, T, light_scale=s).mean() for s in (1.0, 0.5, 0.15)]
    assert means[0] > means[1] > means[2]
    r.render(scene, T, light_scale=0.3)
    assert cache[scene] is uploaded  # the upload is reused
    np.testing.assert_array_equal(r.render(scene, T), r.render(scene, T, light_scale=1.0))
    with pytest.raises(ValueError, match="light_scale"):
        r.render(scene, T, light_scale=0.0)


# ------------------------------------------------------------------------------------ projection and depth
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("width, height, yfov", [(64, 48, 70.0), (48, 64, 50.0)])
def test_marker_projects_where_the_intrinsics_say(gl_ok, backend, width, height, yfov):
    K = intrinsics_from_fov(width, height, yfov)
    r = Renderer(width, height, yfov, backend=backend)
    cam = look_at([0.2, 1.5, 3.0], [0.0, 1.2, 0.0])
    cam_cv_from_world = np.linalg.inv(opencv_from_opengl(cam))
    background = r.render(make_scene("corridor", lamps=False), cam).astype(float)
    for marker in ([0.0, 1.2, 0.5], [0.7, 1.7, 1.0], [-0.6, 0.9, 0.8], [0.5, 1.0, 1.5]):
        scene = make_scene("corridor", lamps=False)
        scene.meshes["emissive"] = M.sphere(marker, 0.05, (1.0, 1.0, 1.0), subdivisions=3)
        rgb, depth = r.render(scene, cam, depth=True)
        weight = np.clip(rgb - background, 0, None).sum(axis=-1)  # the marker's contribution
        assert weight.sum() > 0
        v, u = np.mgrid[:height, :width]
        centroid = (u * weight).sum() / weight.sum(), (v * weight).sum() / weight.sum()
        p = cam_cv_from_world @ np.append(marker, 1.0)
        uv = (K @ p[:3])[:2] / p[2]
        assert abs(centroid[0] - uv[0]) < 1.0 and abs(centroid[1] - uv[1]) < 1.0, (centroid, uv)
        # depth: z-distance along the optical axis, in metres
        assert depth.dtype == np.float32 and depth.shape == (height, width)
        assert depth[weight > 0].min() == pytest.approx(p[2] - 0.05, abs=0.03)


@pytest.mark.parametrize("backend", BACKENDS)
def test_depth_of_the_floor_matches_the_ray(gl_ok, backend):
    """Depth is z-depth in metres; the sample lies within the pixel (pyrender reads one MSAA
    sample per pixel, the lean renderer its centre)."""
    scene = make_scene("room", decor_per_wall=0)
    r = Renderer(40, 30, 60.0, backend=backend)
    cam = pose_from_xyz_yaw_pitch(0.0, 1.5, 0.0, 0.0, -0.6)
    _, depth = r.render(scene, cam, depth=True)
    K, Rcv = r.K, opencv_from_opengl(cam)[:3, :3]

    def floor_depth(u, v):
        ray = Rcv @ (np.linalg.inv(K) @ [u, v, 1.0])  # OpenCV ray with z-depth 1
        assert ray[1] < 0
        return 1.5 / -ray[1]

    for u, v in [(20, 25), (5, 28), (33, 22), (20, 18)]:
        lo, hi = floor_depth(u, v + 0.5), floor_depth(u, v - 0.5)
        assert lo <= depth[v, u] <= hi, (u, v, lo, depth[v, u], hi)
        if backend == "lean":  # the pixel centre, to float precision
            assert depth[v, u] == pytest.approx(floor_depth(u, v), rel=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nothing_hit_is_background_and_zero_depth(gl_ok, backend):
    scene = make_scene("room")
    cam = look_at([0.0, 1.5, 60.0], [0.0, 1.5, 100.0])  # far outside, looking away from the room
    rgb, depth = Renderer(24, 16, backend=backend).render(scene, cam, depth=True)
    assert np.all(depth == 0.0)
    expected = np.round(np.array(BACKGROUND[:3]) * 255)
    assert np.all(np.abs(rgb.astype(float) - expected) <= 1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_depth_does_not_change_the_image(gl_ok, backend, scenes):
    scene = scenes["hall"]
    T = first_pose(scene)
    r = get_renderer(48, 48, backend=backend)
    rgb, depth = r.render(scene, T, depth=True)
    np.testing.assert_array_equal(rgb, r.render(scene, T))
    assert depth.min() > 0 and np.all(np.isfinite(depth)) and depth.max() <= scene.params.zfar


# ------------------------------------------------------------------------------------ API
def test_renderer_api_and_validation(renderer, scenes):
    assert get_renderer(48, 48) is get_renderer(48, 48, 70.0)
    assert get_renderer(48, 48) is get_renderer(48, 48, 70.0, backend="lean")
    assert get_renderer(48, 48, backend="pyrender") is not get_renderer(48, 48)
    assert renderer.backend == "lean"
    scene = scenes["room"]
    T = first_pose(scene)
    rgb, depth = renderer.render(scene, T, depth=True)
    assert rgb.shape == (48, 48, 3) and depth.shape == (48, 48) and depth.max() > 0
    many, depths = renderer.render_many(scene, scene.mapped_trajectory(3), depth=True)
    assert many.shape == (3, 48, 48, 3) and depths.shape == (3, 48, 48)
    np.testing.assert_allclose(renderer.K, intrinsics_from_fov(48, 48, 70.0))
    bad = T.copy()
    bad[:3, :3] *= 2
    for pose in (bad, np.eye(3), np.full((4, 4), np.nan)):
        with pytest.raises(ValueError):
            renderer.render(scene, pose)
    with pytest.raises(ValueError):
        renderer.render("not a scene", T)
    with pytest.raises(ValueError):
        Renderer(0, 10)
    with pytest.raises(ValueError, match="backend"):
        Renderer(10, 10, backend="vulkan")
    with pytest.raises(ValueError, match="backend"):
        get_renderer(10, 10, backend="vulkan")


def test_images_are_fresh_arrays(renderer, scenes):
    """Returned images never alias the renderer's readback buffers."""
    scene = scenes["corridor"]
    poses = scene.mapped_trajectory(4)
    a = renderer.render(scene, poses[0])
    keep = a.copy()
    renderer.render(scene, poses[3])
    np.testing.assert_array_equal(a, keep)
    assert hashlib.sha256(a.tobytes()).hexdigest() == hashlib.sha256(keep.tobytes()).hexdigest()


def test_backends_render_from_several_threads(gl_ok, scenes):
    """The shared context is released after each call, so any thread can render next (serialised)."""
    scene = scenes["room"]
    poses = scene.mapped_trajectory(6)
    expected = {b: Renderer(32, 24, backend=b).render_many(scene, poses) for b in BACKENDS}
    results, errors = {}, []

    def work(b):
        try:
            r = Renderer(32, 24, backend=b)
            results[b] = np.stack([r.render(scene, T) for T in poses])
        except Exception as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(b,)) for b in BACKENDS]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    for b in BACKENDS:
        np.testing.assert_array_equal(results[b], expected[b])
    np.testing.assert_array_equal(Renderer(32, 24).render(scene, poses[0]), expected["lean"][0])
