"""synth_scenes/gl.py: platform choice, the NumPy 2 shim, RenderingUnavailable, the shared context, fork safety."""

import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from synth_scenes import Renderer, RenderingUnavailable, gl, make_scene


def test_platform_is_set_before_opengl_is_imported():
    assert os.environ.get("PYOPENGL_PLATFORM")  # synth_scenes sets "egl" when unset
    assert gl.gl_platform() == os.environ["PYOPENGL_PLATFORM"]


def test_numpy_infty_shim(monkeypatch):
    if hasattr(np, "infty"):
        monkeypatch.delattr(np, "infty")
    assert not hasattr(np, "infty")
    gl.ensure_numpy_compat()
    assert np.infty == np.inf


def test_rendering_unavailable_is_runtime_error_with_install_hint(monkeypatch):
    assert issubclass(RenderingUnavailable, RuntimeError)
    monkeypatch.setattr(gl, "_pyrender", None)
    monkeypatch.setattr(gl, "_import_error", None)
    monkeypatch.setenv("PYOPENGL_PLATFORM", "no-such-platform")
    with pytest.raises(RenderingUnavailable, match="apt-get install") as info:
        gl.import_pyrender()
    assert "osmesa" in str(info.value).lower()
    # the failure is remembered, with the same message
    with pytest.raises(RenderingUnavailable, match="no-such-platform"):
        gl.import_pyrender()


def test_failed_context_creation_raises_rendering_unavailable(monkeypatch):
    class Boom:
        def OffscreenRenderer(self, *a):  # noqa: N802 - mimics pyrender
            raise OSError("no display")

    monkeypatch.setattr(gl, "_offscreen", None)
    monkeypatch.setattr(gl, "_offscreen_error", None)
    monkeypatch.setattr(gl, "import_pyrender", lambda: Boom())
    with pytest.raises(RenderingUnavailable, match="libegl1"):
        gl.shared_offscreen_renderer(16, 16)


def test_one_shared_offscreen_renderer(gl_ok):
    a = gl.shared_offscreen_renderer(16, 16)
    b = gl.shared_offscreen_renderer(24, 20)
    assert a is b
    assert (b.viewport_width, b.viewport_height) == (24, 20)
    with pytest.raises(ValueError):
        gl.shared_offscreen_renderer(0, 10)


def test_renderers_drawing_in_turns_on_the_shared_context_give_the_images_they_give_alone(gl_ok):
    """Every renderer shares the process's one GL context: the lean renderer at two sizes and pyrender,
    drawing in turns, each set its own state again (viewport, program, buffers) and give, bit for bit,
    the images they give when each draws all of its views in a row."""
    scene = make_scene("corridor", landmarks=2, seed=3)
    poses = scene.test_poses(3, np.random.default_rng(5))
    renderers = [
        Renderer(24, 16, backend="lean"),
        Renderer(16, 16, backend="pyrender"),
        Renderer(20, 12, backend="lean"),
    ]
    in_a_row = [[r.render(scene, T, depth=True) for T in poses] for r in renderers]
    in_turns = [[None] * len(poses) for _ in renderers]
    for j, T in enumerate(poses):
        for i, r in enumerate(renderers):
            in_turns[i][j] = r.render(scene, T, depth=True)
    for i in range(len(renderers)):
        for (rgb_a, depth_a), (rgb_b, depth_b) in zip(in_a_row[i], in_turns[i]):
            np.testing.assert_array_equal(rgb_a, rgb_b)
            np.testing.assert_array_equal(depth_a, depth_b)
    assert not np.array_equal(in_a_row[0][0][0], in_a_row[0][1][0])  # the views differ: a real comparison


def test_gl_strings_name_the_drawing_device_and_leave_the_users_state_alone(gl_ok):
    me = object()
    gl.make_context_current(me)
    strings = gl.gl_strings()
    assert set(strings) == {"vendor", "renderer", "version"} and all(strings.values())
    if gl.gl_platform() == "egl" and "llvmpipe" in strings["renderer"]:
        assert "Mesa" in strings["version"]  # Mesa's CPU rasteriser, as on this project's CI
    assert gl.make_context_current(me) is False  # reading the strings is not drawing
    assert gl.gl_strings() == strings


@pytest.mark.parametrize("backend", ["lean", "pyrender"])
def test_forked_child_gets_rendering_unavailable(gl_ok, backend):
    """A child forked after the context exists gets a clear error instead of a hang."""
    scene = make_scene("room", decor_per_wall=0)
    r = Renderer(8, 8, backend=backend)
    T = scene.mapped_trajectory(1)[0]
    r.render(scene, T)  # the context exists in this process
    pid = os.fork()
    if pid == 0:  # child: exit code 0 only for the expected error
        code = 1
        try:
            r.render(scene, T)
        except RenderingUnavailable as exc:
            code = 0 if "spawn" in str(exc) else 2
        except BaseException:
            code = 3
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


_PLATFORM_SCRIPT = """
import hashlib, sys
import numpy as np
from synth_scenes import get_renderer, make_scene
from synth_scenes.gl import gl_platform
scene = make_scene("corridor", landmarks=2, seed=3)
poses = scene.test_poses(12, np.random.default_rng(5))
h = hashlib.sha256()
for backend in ("lean", "pyrender"):
    rgb, depth = get_renderer(48, 40, backend=backend).render_many(scene, poses, depth=True)
    h.update(rgb.tobytes())
    h.update(depth.tobytes())
print(gl_platform(), h.hexdigest())
"""


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="libOSMesa is not installed (libosmesa6)")
def test_osmesa_fallback_renders_the_same_bytes_as_egl(gl_ok):
    outs = {}
    for platform in ("egl", "osmesa"):
        env = dict(os.environ, PYOPENGL_PLATFORM=platform)
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        proc = subprocess.run(
            [sys.executable, "-c", _PLATFORM_SCRIPT], capture_output=True, text=True, env=env, timeout=300
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        name, digest = proc.stdout.split()[-2:]
        assert name == platform
        outs[platform] = digest
    assert outs["egl"] == outs["osmesa"]
