"""synth_scenes/raster.py: the lean renderer's projection, depth, shading, culling, layers and GL lifetime."""

import gc
import math

import numpy as np
import pytest

from synth_scenes import gl, look_at, make_scene
from synth_scenes import meshes as M
from synth_scenes.gl import import_pyrender
from synth_scenes.raster import (
    DIFFUSE_GAIN,
    LAMP_RADIANCE,
    LeanRasterizer,
    clip_from_cam,
    lean_rasterizer,
    metric_depth,
)

FAMS = ("corridor", "room", "hall")


def test_projection_is_pyrenders(gl_ok):
    pyrender = import_pyrender()
    for yfov, w, h, n, f in [(70.0, 64, 48, 0.05, 14.0), (50.0, 48, 64, 0.1, 9.0)]:
        cam = pyrender.PerspectiveCamera(yfov=math.radians(yfov), znear=n, zfar=f)
        np.testing.assert_allclose(
            clip_from_cam(math.radians(yfov), w / h, n, f), cam.get_projection_matrix(w, h), rtol=1e-12
        )


def test_metric_depth_inverts_the_projection():
    n, f = 0.05, 14.0
    P = clip_from_cam(1.2, 1.0, n, f)
    z = np.array([n, 0.3, 1.0, 5.0, 0.999 * f])  # window depth 1 (z = zfar) is never drawn: GL_LESS
    clip = P @ np.stack([np.zeros_like(z), np.zeros_like(z), -z, np.ones_like(z)])
    window = (clip[2] / clip[3] + 1.0) / 2.0
    np.testing.assert_allclose(metric_depth(window, n, f), z, rtol=1e-6)
    assert metric_depth(np.ones((2, 3)), n, f).dtype == np.float32
    assert np.all(metric_depth(np.ones((2, 3)), n, f) == 0.0)  # nothing hit


def _wall_scene(rgb=(0.6, 0.4, 0.2), lighting="default", family="room"):
    """A room preset's lights around one big wall facing +z at z = -2 (nothing else)."""
    scene = make_scene(family, lighting=lighting)
    scene.meshes = {"diffuse": M.quad((0.0, 1.5, -2.0), "+z", 40.0, 40.0, rgb), "emissive": None}
    return scene


@pytest.mark.parametrize("lighting", ["default", "warm", "moved"])
@pytest.mark.parametrize("s", [1.0, 0.4])
def test_flat_lambert_shading_matches_the_formula(gl_ok, lighting, s):
    """Every pixel of a lit wall is base * s * (ambient + sum gain I c max(n.l, 0)), gamma 1/2.2."""
    scene = _wall_scene(lighting=lighting)
    cam = look_at([0.0, 1.5, 0.0], [0.0, 1.5, -1.0])
    rgb, _ = lean_rasterizer().render(scene, cam[None], 32, 24, 70.0, np.array([s]), False)
    base = scene.meshes["diffuse"].visual.face_colors[0, :3] / 255.0  # linear, as stored
    irradiance = np.array(scene.lighting.ambient, dtype=float)
    for direction, color, intensity in scene.directional_lights():
        irradiance += DIFFUSE_GAIN * intensity * np.array(color) * max(np.dot([0.0, 0.0, 1.0], -direction), 0.0)
    expected = 255.0 * np.clip(base * s * irradiance, 0.0, 1.0) ** (1 / 2.2)
    assert np.all(rgb[0] == rgb[0, 0])  # flat: one colour per face
    assert np.all(np.abs(rgb[0, 0].astype(float) - expected) <= 1.0), (rgb[0, 0], expected)


def test_lamps_emit_and_dim_with_the_light_scale(gl_ok):
    scene = _wall_scene(rgb=(0.5, 0.5, 0.5))
    lamp = M.quad((0.0, 1.5, -1.9), "+z", 1.0, 1.0, (0.5, 0.5, 0.5))
    scene.meshes["emissive"] = lamp
    cam = look_at([0.0, 1.5, 0.0], [0.0, 1.5, -1.0])
    rgb, _ = lean_rasterizer().render(scene, np.stack([cam, cam]), 32, 32, 70.0, np.array([1.0, 0.25]), False)
    centre, corner = rgb[:, 16, 16].astype(float), rgb[:, 1, 1].astype(float)
    assert np.all(centre[0] > corner[0] + 40)  # the lamp outshines the wall of the same colour
    base = lamp.visual.face_colors[0, :3] / 255.0
    for k, s in enumerate((1.0, 0.25)):
        irradiance = np.array(scene.lighting.ambient) + LAMP_RADIANCE * scene.lighting.emission
        for direction, color, intensity in scene.directional_lights():
            irradiance += DIFFUSE_GAIN * intensity * np.array(color) * max(-direction[2], 0.0)
        expected = 255.0 * np.clip(base * s * irradiance, 0, 1) ** (1 / 2.2)
        assert np.all(np.abs(centre[k] - expected) <= 1.0), (centre[k], expected)


@pytest.mark.parametrize("family", FAMS)
def test_culling_and_layer_fallback_change_no_pixel(gl_ok, family):
    scene = make_scene(family, landmarks=3)
    poses = scene.test_poses(24, np.random.default_rng(5))
    scales = np.linspace(0.2, 1.0, 24)
    ref_rgb, ref_z = lean_rasterizer().render(scene, poses, 40, 32, 70.0, scales, True)
    no_cull, per_layer = LeanRasterizer(cull=False), LeanRasterizer(vertex_layer=False)
    for variant in (no_cull, per_layer):
        rgb, z = variant.render(scene, poses, 40, 32, 70.0, scales, True)
        np.testing.assert_array_equal(rgb, ref_rgb)
        np.testing.assert_array_equal(z, ref_z)
    assert per_layer.vertex_layer is False  # one framebuffer per layer


def test_gl_buffers_of_collected_scenes_are_freed(gl_ok):
    from OpenGL import GL  # noqa: PLC0415 - only once gl_ok says a GL platform works

    def live(buffers):
        with gl.context_lock:
            gl.make_context_current(object())
            try:
                return [bool(GL.glIsBuffer(b)) for b in buffers]
            finally:
                gl.release_context()

    lean = lean_rasterizer()
    scene = make_scene("room", seed=123)
    lean.render(scene, scene.mapped_trajectory(1), 16, 16, 70.0, np.ones(1), False)
    assert lean.cached(scene)
    handles = lean._scenes[scene].handles()
    assert live(handles[1:]) == [True, True]
    del scene
    gc.collect()
    assert handles in lean._garbage
    other = make_scene("room", seed=124)
    lean.render(other, other.mapped_trajectory(1), 16, 16, 70.0, np.ones(1), False)
    assert handles not in lean._garbage
    reused = set(lean._scenes[other].handles()[1:])
    assert all(not alive or b in reused for b, alive in zip(handles[1:], live(handles[1:])))  # freed or reused


def test_profile_splits_the_frame_time(gl_ok):
    lean = LeanRasterizer()
    scene = make_scene("corridor")
    lean.profile = True
    lean.render(scene, scene.mapped_trajectory(4), 32, 32, 70.0, np.ones(4), True)
    assert set(lean.timings) == {"draw", "raster", "readback", "numpy"}
    assert all(v > 0 for v in lean.timings.values())
