"""The lean renderer: flat Lambert shading of the merged scene meshes on the shared GL context.

What a frame costs here (see ``examples/bench_render.py`` for the measured split): one clear,
two multi-draws (diffuse faces, then lamp faces) of the face runs that reach the view frustum,
and one readback of the colour layers (the depth layers only when depth is asked for).

* **Geometry**: per scene, once, the two merged meshes (``scene.meshes``) go into ONE indexed
  vertex buffer (position, face normal, linear face colour; identical vertices shared, so a
  quad costs 4 vertex-shader runs, not 6), faces in their original order;
  :mod:`synth_scenes.culling` splits them into runs that are skipped per view when outside the
  frustum (this never changes a pixel).
* **Shading** (vertex shader, one colour per face, ``flat`` to the fragment shader)::

      linear = base * s * (ambient + emission + sum_i gain * colour_i * intensity_i * max(n . l_i, 0))
      pixel  = clamp(linear, 0, 1) ** (1 / 2.2)

  with ``s`` the ``light_scale``, ``l_i`` the direction towards light ``i``,
  ``gain = DIFFUSE_GAIN`` (pyrender's Lambert lobe, ``0.96 * 0.96 / pi``) and
  ``emission = LAMP_RADIANCE * preset.emission`` on lamp faces (0 elsewhere). ``linear`` is
  proportional to ``s``, so brightness is monotone in the light scale.
* **Targets**: a 2-D texture array (RGBA8 colour, 32-bit float depth) with one layer per view;
  :meth:`LeanRasterizer.render` draws N views (one draw per view and mesh, the layer chosen in
  the vertex shader with ``GL_ARB_shader_viewport_layer_array``, else by attaching the layer)
  and reads all layers back with one ``glGetTexImage``. Every view is drawn with the same
  state into a layer of the same size, so view ``i`` of a batch is byte-identical to the same
  view rendered alone.
* **Determinism**: fixed draw order (diffuse then lamps, faces in mesh order), fixed light order
  and summation, no Python set iteration; the depth test keeps the first of equal depths.

Camera: ``world_from_cam`` with OpenGL axes (x right, y up, looking along -z); the projection is
pyrender's ``PerspectiveCamera`` (same ``yfov``, aspect = width / height, ``znear``/``zfar`` of the
scene), so :func:`synth_scenes.geometry.intrinsics_from_fov` describes both backends.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import math
import threading
import time
import weakref

import numpy as np

from . import gl as G
from .culling import FaceRuns, box_corners, face_runs, merge_ranges, visible_boxes
from .geometry import cam_from_world
from .lighting import MAX_DIRECTIONAL_LIGHTS
from .scene import Scene

__all__ = [
    "LeanRasterizer",
    "lean_rasterizer",
    "clip_from_cam",
    "metric_depth",
    "BACKGROUND",
    "DIFFUSE_GAIN",
    "LAMP_RADIANCE",
    "RUN_FACES",
    "MAX_LAYERS",
]

logger = logging.getLogger(__name__)

BACKGROUND = (0.03, 0.03, 0.035, 1.0)
"""Clear colour (RGBA in [0, 1], written as is: no gamma) where nothing was hit."""

DIFFUSE_GAIN = 0.96 * 0.96 / math.pi
"""Lambert gain of a directional light: pyrender's diffuse lobe for a dielectric
(``c_diff = 0.96 base``, ``1 - F0 = 0.96``, ``/ pi``)."""

LAMP_RADIANCE = 2.56
"""Emitted radiance of lamp faces at ``preset.emission = 1`` (what pyrender showed: 1.6 squared)."""

RUN_FACES = 192
"""Faces per culling run (see :mod:`synth_scenes.culling`)."""

MAX_LAYERS = 64
"""Views per pass of :meth:`LeanRasterizer.render` (more are rendered in several passes)."""

_TIMING_KEYS = ("draw", "raster", "readback", "numpy")
_MAX_TARGETS = 6  # framebuffer sets (width, height, layers) kept alive
_MAX_CACHED_MASKS = 256  # per scene: culling masks whose draw arguments are kept

_VERTEX_DTYPE = np.dtype([("position", "<f4", 3), ("normal", "<f4", 3), ("color", "u1", 4)])

_VERTEX_SHADER = """
#version 330 core
{layer_extension}
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 base_color;   // linear RGB (unorm8)
uniform mat4 clip_from_world;
uniform vec3 ambient;                       // ambient RGB of the preset
uniform vec3 emission;                      // lamp radiance of this draw (0 for diffuse faces)
uniform vec3 light_to[4];                   // unit vectors towards the lights
uniform vec3 light_rgb[4];                  // gain * colour * intensity (0 for unused slots)
uniform float light_scale;
uniform int layer;
flat out vec3 face_rgb;
void main() {{
    gl_Position = clip_from_world * vec4(position, 1.0);
    vec3 irradiance = ambient + emission;
    irradiance += light_rgb[0] * max(dot(normal, light_to[0]), 0.0);
    irradiance += light_rgb[1] * max(dot(normal, light_to[1]), 0.0);
    irradiance += light_rgb[2] * max(dot(normal, light_to[2]), 0.0);
    irradiance += light_rgb[3] * max(dot(normal, light_to[3]), 0.0);
    vec3 linear_rgb = base_color.rgb * (irradiance * light_scale);
    face_rgb = pow(clamp(linear_rgb, 0.0, 1.0), vec3(1.0 / 2.2));
    {layer_statement}
}}
"""

_FRAGMENT_SHADER = """
#version 330 core
flat in vec3 face_rgb;
out vec4 frag_color;
void main() {
    frag_color = vec4(face_rgb, 1.0);
}
"""

_LAYER_EXTENSIONS = ("GL_ARB_shader_viewport_layer_array", "GL_AMD_vertex_shader_layer")


def clip_from_cam(yfov_rad: float, aspect: float, znear: float, zfar: float) -> np.ndarray:
    """OpenGL perspective projection (4, 4), as pyrender's ``PerspectiveCamera.get_projection_matrix``."""
    t = math.tan(yfov_rad / 2.0)
    P = np.zeros((4, 4))
    P[0, 0] = 1.0 / (aspect * t)
    P[1, 1] = 1.0 / t
    P[2, 2] = (zfar + znear) / (znear - zfar)
    P[2, 3] = 2.0 * zfar * znear / (znear - zfar)
    P[3, 2] = -1.0
    return P


def _cat(arrays: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
    return np.concatenate(arrays) if arrays else empty


def metric_depth(window_depth: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """Window depth in [0, 1] (...) -> z-depth along the optical axis in metres, float32 (...); 1 -> 0."""
    d = np.asarray(window_depth, dtype=np.float64)
    ndc = 2.0 * d - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = 2.0 * znear * zfar / (zfar + znear - ndc * (zfar - znear))
    return np.where(d >= 1.0, 0.0, z).astype(np.float32)


# ---------------------------------------------------------------------------------------- GL objects
def _gl():
    """PyOpenGL's GL namespace (imported only after the platform is chosen, see :mod:`synth_scenes.gl`)."""
    from OpenGL import GL  # noqa: PLC0415 - deferred: PYOPENGL_PLATFORM must be set first (gl.py)

    return GL


def _compile(GL, source: str, kind) -> int:
    shader = GL.glCreateShader(kind)
    GL.glShaderSource(shader, source)
    GL.glCompileShader(shader)
    if not GL.glGetShaderiv(shader, GL.GL_COMPILE_STATUS):
        log = GL.glGetShaderInfoLog(shader)
        GL.glDeleteShader(shader)
        raise G.RenderingUnavailable(f"the lean renderer's shader did not compile: {log!r}")
    return shader


class _Program:
    """The linked lean shader program and its uniform locations."""

    def __init__(self, layer_extension: str | None):
        """``layer_extension``: the GL extension that lets the vertex shader set ``gl_Layer`` (or None)."""
        GL = _gl()
        vs_src = _VERTEX_SHADER.format(
            layer_extension=f"#extension {layer_extension} : require" if layer_extension else "",
            layer_statement="gl_Layer = layer;" if layer_extension else "",
        )
        vs = _compile(GL, vs_src, GL.GL_VERTEX_SHADER)
        fs = _compile(GL, _FRAGMENT_SHADER, GL.GL_FRAGMENT_SHADER)
        prog = GL.glCreateProgram()
        GL.glAttachShader(prog, vs)
        GL.glAttachShader(prog, fs)
        GL.glLinkProgram(prog)
        GL.glDeleteShader(vs)
        GL.glDeleteShader(fs)
        if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
            raise G.RenderingUnavailable(f"the lean renderer's shader did not link: {GL.glGetProgramInfoLog(prog)!r}")
        self.id = prog
        self.loc = {
            name: GL.glGetUniformLocation(prog, name)
            for name in (
                "clip_from_world",
                "ambient",
                "emission",
                "light_to",
                "light_rgb",
                "light_scale",
                "layer",
            )
        }


class _GpuScene:
    """A scene's vertex and index buffers, culling runs and light uniforms (uploaded once).

    ``parts``: (first run, stop run, emission (3,)) per drawn mesh, in draw order (diffuse, lamps);
    ``runs``: all parts' runs, in faces from the start of the index buffer; ``corners``: their
    boxes' homogeneous corners for :func:`~synth_scenes.culling.visible_boxes`.
    """

    def __init__(self, scene: Scene):
        GL = _gl()
        preset = scene.lighting
        chunks, parts, run_list, offset, n_runs = [], [], [], 0, 0
        for kind in ("diffuse", "emissive"):  # fixed draw order: walls first, lamps last
            mesh = scene.meshes.get(kind)
            if mesh is None or len(mesh.faces) == 0:
                continue
            tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]  # (F, 3, 3)
            verts = np.empty((len(tri), 3), dtype=_VERTEX_DTYPE)
            verts["position"] = tri.astype(np.float32)
            verts["normal"] = np.asarray(mesh.face_normals, dtype=np.float32)[:, None, :]
            verts["color"] = np.asarray(mesh.visual.face_colors, dtype=np.uint8)[:, None, :4]
            chunks.append(verts.reshape(-1))
            runs = face_runs(tri, RUN_FACES)
            runs.first = runs.first + offset
            run_list.append(runs)
            e = LAMP_RADIANCE * preset.emission if kind == "emissive" else 0.0
            parts.append((n_runs, n_runs + len(runs), np.full(3, e, dtype=np.float32)))
            offset += len(tri)
            n_runs += len(runs)
        self.parts = parts
        self.faces = offset
        self.runs = FaceRuns(
            _cat([r.first for r in run_list], np.zeros(0, np.int64)),
            _cat([r.count for r in run_list], np.zeros(0, np.int64)),
            _cat([r.lo for r in run_list], np.zeros((0, 3))),
            _cat([r.hi for r in run_list], np.zeros((0, 3))),
        )
        self.corners = box_corners(self.runs.lo, self.runs.hi)
        self._ranges: collections.OrderedDict[bytes, list] = collections.OrderedDict()
        self.ambient = np.asarray(preset.ambient, dtype=np.float32)
        lights = scene.directional_lights()
        if len(lights) > MAX_DIRECTIONAL_LIGHTS:
            raise ValueError(f"at most {MAX_DIRECTIONAL_LIGHTS} directional lights, got {len(lights)}")
        self.light_to = np.zeros((4, 3), dtype=np.float32)
        self.light_rgb = np.zeros((4, 3), dtype=np.float32)
        for i, (direction, color, intensity) in enumerate(lights):
            d = np.asarray(direction, dtype=np.float64)
            self.light_to[i] = -d / np.linalg.norm(d)
            self.light_rgb[i] = DIFFUSE_GAIN * float(intensity) * np.asarray(color, dtype=np.float64)
        # identical vertices (position, normal, colour) are shared through the index buffer: fewer
        # vertex-shader runs, the same pixels (a face's three vertices keep its own normal and colour)
        data = _cat(chunks, np.zeros(0, dtype=_VERTEX_DTYPE))
        unique, inverse = np.unique(data.view(np.dtype((np.void, _VERTEX_DTYPE.itemsize))), return_inverse=True)
        indices = inverse.reshape(-1).astype(np.uint32)
        data = unique.view(_VERTEX_DTYPE).reshape(-1)
        self.vertices = len(data)
        self.vao = int(GL.glGenVertexArrays(1))
        self.vbo, self.ibo = (int(b) for b in GL.glGenBuffers(2))
        GL.glBindVertexArray(self.vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ibo)  # recorded in the vertex array
        if len(data):
            GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_STATIC_DRAW)
            GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, indices.nbytes, indices, GL.GL_STATIC_DRAW)
        stride = _VERTEX_DTYPE.itemsize
        for loc, name, size, gltype, normalized in (
            (0, "position", 3, GL.GL_FLOAT, GL.GL_FALSE),
            (1, "normal", 3, GL.GL_FLOAT, GL.GL_FALSE),
            (2, "color", 4, GL.GL_UNSIGNED_BYTE, GL.GL_TRUE),
        ):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(
                loc, size, gltype, normalized, stride, ctypes.c_void_p(_VERTEX_DTYPE.fields[name][1])
            )
        GL.glBindVertexArray(0)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, 0)

    def handles(self) -> tuple[int, int, int]:
        return self.vao, self.vbo, self.ibo

    def draws(self, keep: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Multi-draw arguments for the runs in ``keep`` (R,) bool, per part in draw order:
        (emission (3,) float32, byte offsets into the index buffer (D,) uint64, index counts (D,) int32).
        Cached by mask (consecutive views mostly see the same runs)."""
        key = keep.tobytes()
        out = self._ranges.get(key)
        if out is not None:
            self._ranges.move_to_end(key)
            return out
        out = []
        for r0, r1, emission in self.parts:
            first, count = merge_ranges(self.runs.first[r0:r1], self.runs.count[r0:r1], keep[r0:r1])
            if len(first):
                out.append((emission, (first * 12).astype(np.uint64), (count * 3).astype(np.int32)))
        self._ranges[key] = out
        if len(self._ranges) > _MAX_CACHED_MASKS:
            self._ranges.popitem(last=False)
        return out


class _Targets:
    """A layered framebuffer: colour (RGBA8) and depth (float) 2-D texture arrays, ``layers`` deep."""

    def __init__(self, width: int, height: int, layers: int, vertex_layer: bool):
        GL = _gl()
        self.width, self.height, self.layers = width, height, layers
        self.color, self.depth = GL.glGenTextures(2)
        for tex, fmt, ext_fmt, ext_type in (
            (self.color, GL.GL_RGBA8, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE),
            (self.depth, GL.GL_DEPTH_COMPONENT32F, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT),
        ):
            GL.glBindTexture(GL.GL_TEXTURE_2D_ARRAY, tex)
            GL.glTexParameteri(GL.GL_TEXTURE_2D_ARRAY, GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST)
            GL.glTexParameteri(GL.GL_TEXTURE_2D_ARRAY, GL.GL_TEXTURE_MAG_FILTER, GL.GL_NEAREST)
            GL.glTexImage3D(GL.GL_TEXTURE_2D_ARRAY, 0, fmt, width, height, layers, 0, ext_fmt, ext_type, None)
        GL.glBindTexture(GL.GL_TEXTURE_2D_ARRAY, 0)
        # layered: one framebuffer with whole arrays attached; else one framebuffer per layer
        n_fbo = 1 if vertex_layer else layers
        fbos = GL.glGenFramebuffers(n_fbo)
        self.fbos = [int(f) for f in np.atleast_1d(fbos)]
        for i, fbo in enumerate(self.fbos):
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
            if vertex_layer:
                GL.glFramebufferTexture(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, self.color, 0)
                GL.glFramebufferTexture(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, self.depth, 0)
            else:
                GL.glFramebufferTextureLayer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, self.color, 0, i)
                GL.glFramebufferTextureLayer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, self.depth, 0, i)
            status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
            if status != GL.GL_FRAMEBUFFER_COMPLETE:
                GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
                raise G.RenderingUnavailable(f"the lean renderer's framebuffer is incomplete (status {int(status)})")
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        self.rgb = np.empty((layers, height, width, 3), dtype=np.uint8)  # readback (rows bottom-up)
        self.zbuf = np.empty((layers, height, width), dtype=np.float32)

    def delete(self) -> None:
        GL = _gl()
        GL.glDeleteFramebuffers(len(self.fbos), self.fbos)
        GL.glDeleteTextures([self.color, self.depth])


# ---------------------------------------------------------------------------------------- renderer
class _Raw:
    """PyOpenGL's unwrapped entry points for the calls made per pass and per view
    (no argument conversion; pointers passed as ``c_void_p``)."""

    def __init__(self):
        from OpenGL.raw.GL.VERSION import GL_1_0, GL_1_1, GL_1_4, GL_2_0, GL_3_0  # noqa: PLC0415 - as _gl()

        self.bind_framebuffer = GL_3_0.glBindFramebuffer
        self.bind_vertex_array = GL_3_0.glBindVertexArray
        self.bind_texture = GL_1_1.glBindTexture
        self.use_program = GL_2_0.glUseProgram
        self.viewport = GL_1_0.glViewport
        self.clear = GL_1_0.glClear
        self.uniform_matrix4fv = GL_2_0.glUniformMatrix4fv
        self.uniform3fv = GL_2_0.glUniform3fv
        self.uniform1f = GL_2_0.glUniform1f
        self.uniform1i = GL_2_0.glUniform1i
        self.multi_draw_elements = GL_1_4.glMultiDrawElements
        self.get_tex_image = GL_1_1.glGetTexImage


class LeanRasterizer:
    """Renders views of synth scenes with the lean shader (see the module docstring).

    ``vertex_layer=None`` picks the layer in the vertex shader when the GL has
    ``GL_ARB_shader_viewport_layer_array`` (or ``GL_AMD_vertex_shader_layer``) and attaches one
    layer per view otherwise; ``vertex_layer=False`` always attaches;
    ``cull=False`` draws every face (for tests: it must give the same pixels).
    GL objects are created on first use, in the shared context of :mod:`synth_scenes.gl`.
    With ``profile = True`` each pass waits for the rasteriser (``glFinish``) and adds its
    time split to :attr:`timings` (seconds): ``draw`` (Python, GL calls, llvmpipe's vertex
    stage and binning), ``raster`` (fragments), ``readback`` and ``numpy`` (flip, depth).
    """

    def __init__(self, vertex_layer: bool | None = None, cull: bool = True):
        self._want_vertex_layer = vertex_layer
        self.cull = bool(cull)
        self._program: _Program | None = None
        self._raw: _Raw | None = None
        self.vertex_layer: bool | None = None
        self._scenes: weakref.WeakKeyDictionary[Scene, _GpuScene] = weakref.WeakKeyDictionary()
        self._targets: collections.OrderedDict[tuple[int, int, int], _Targets] = collections.OrderedDict()
        self._garbage: list[tuple[int, int, int]] = []  # (vao, vbo, ibo) of collected scenes, freed in the GL thread
        self._garbage_lock = threading.Lock()
        self._uniform_scene: _GpuScene | None = None  # whose light uniforms the program holds
        self.profile = False
        self.timings: dict[str, float] = dict.fromkeys(_TIMING_KEYS, 0.0)

    # -- GL resources
    def _setup(self) -> None:
        GL = _gl()
        if self._program is None:
            n = GL.glGetIntegerv(GL.GL_NUM_EXTENSIONS)
            exts = {GL.glGetStringi(GL.GL_EXTENSIONS, i).decode() for i in range(int(n))}
            ext = next((e for e in _LAYER_EXTENSIONS if e in exts), None)
            if self._want_vertex_layer is False:
                ext = None
            self.vertex_layer = ext is not None
            self._program = _Program(ext)
            self._raw = _Raw()
            logger.debug("lean renderer ready (layer from the vertex shader: %s)", self.vertex_layer)
        if self._garbage:
            with self._garbage_lock:
                garbage, self._garbage = self._garbage, []
            for vao, vbo, ibo in garbage:
                GL.glDeleteVertexArrays(1, [vao])
                GL.glDeleteBuffers(2, [vbo, ibo])

    def _gpu_scene(self, scene: Scene) -> _GpuScene:
        gs = self._scenes.get(scene)
        if gs is None:
            gs = _GpuScene(scene)
            self._scenes[scene] = gs
            weakref.finalize(scene, self._collect, gs.handles())
        return gs

    def _collect(self, handles: tuple[int, int, int]) -> None:
        with self._garbage_lock:
            self._garbage.append(handles)

    def _target(self, width: int, height: int, layers: int) -> _Targets:
        key = (width, height, layers)
        tg = self._targets.get(key)
        if tg is None:
            tg = _Targets(width, height, layers, bool(self.vertex_layer))
            self._targets[key] = tg
            while len(self._targets) > _MAX_TARGETS:
                _, old = self._targets.popitem(last=False)
                old.delete()
        else:
            self._targets.move_to_end(key)
        return tg

    def cached(self, scene: Scene) -> bool:
        """Whether ``scene`` is already uploaded."""
        return scene in self._scenes

    # -- drawing
    def render(
        self,
        scene: Scene,
        world_from_cam: np.ndarray,
        width: int,
        height: int,
        yfov_deg: float,
        light_scale: np.ndarray,
        depth: bool,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Views (N, 4, 4) (validated) -> rgb uint8 (N, H, W, 3) and depth float32 (N, H, W) or None.

        ``light_scale`` (N,) in (0, 1] (validated). Raises :class:`RenderingUnavailable`.
        """
        n = len(world_from_cam)
        rgb = np.empty((n, height, width, 3), dtype=np.uint8)
        z = np.empty((n, height, width), dtype=np.float32) if depth else None
        P = clip_from_cam(math.radians(yfov_deg), width / height, scene.params.znear, scene.params.zfar)
        clip_from_world = P @ cam_from_world(world_from_cam)  # (N, 4, 4) float64
        with G.context_lock:
            fresh_state = G.make_context_current(self)
            try:
                self._draw_passes(scene, clip_from_world, light_scale, width, height, depth, fresh_state, rgb, z)
            finally:
                G.release_context()  # another thread may render next
        return rgb, z

    def _draw_passes(self, scene, clip_from_world, light_scale, width, height, depth, fresh_state, rgb, z) -> None:
        """All passes of :meth:`render` (the context is current), filling ``rgb`` and ``z``."""
        self._setup()
        gs = self._gpu_scene(scene)
        n = len(clip_from_world)
        for start in range(0, n, MAX_LAYERS):
            stop = min(n, start + MAX_LAYERS)
            tg = self._pass(gs, clip_from_world[start:stop], light_scale[start:stop], width, height, depth, fresh_state)
            fresh_state = False
            t0 = time.perf_counter()
            rgb[start:stop] = tg.rgb[:, ::-1]  # GL rows run bottom-up
            if depth:
                z[start:stop] = metric_depth(tg.zbuf[:, ::-1], scene.params.znear, scene.params.zfar)
            if self.profile:
                self.timings["numpy"] += time.perf_counter() - t0

    def _set_state(self, GL) -> None:
        """The fixed-function state of every pass (set again after another user of the context drew)."""
        GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glDisable(GL.GL_BLEND)
        GL.glDisable(GL.GL_MULTISAMPLE)
        GL.glColorMask(GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE)
        GL.glDepthMask(GL.GL_TRUE)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glEnable(GL.GL_CULL_FACE)
        GL.glCullFace(GL.GL_BACK)
        GL.glFrontFace(GL.GL_CCW)
        GL.glClearColor(*BACKGROUND)
        GL.glClearDepth(1.0)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        GL.glBindBuffer(GL.GL_PIXEL_PACK_BUFFER, 0)

    def _pass(self, gs: _GpuScene, clip_from_world, light_scale, width, height, depth, fresh_state) -> _Targets:
        GL, raw = _gl(), self._raw
        t0 = time.perf_counter()
        n = len(clip_from_world)
        tg = self._target(width, height, n)
        loc = self._program.loc
        if fresh_state:
            self._set_state(GL)
            self._uniform_scene = None
        raw.bind_framebuffer(GL.GL_FRAMEBUFFER, tg.fbos[0])
        raw.viewport(0, 0, width, height)
        raw.use_program(self._program.id)
        if self._uniform_scene is not gs:
            GL.glUniform3fv(loc["ambient"], 1, gs.ambient)
            GL.glUniform3fv(loc["light_to"], 4, gs.light_to)
            GL.glUniform3fv(loc["light_rgb"], 4, gs.light_rgb)
            self._uniform_scene = gs
        raw.bind_vertex_array(gs.vao)
        mvp = np.ascontiguousarray(np.swapaxes(clip_from_world, 1, 2), dtype=np.float32)  # column-major (n, 4, 4)
        if self.cull:
            keep = visible_boxes(clip_from_world, gs.corners)  # (n, R)
        else:
            keep = np.ones((n, len(gs.runs)), dtype=bool)
        if self.vertex_layer:
            raw.clear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)  # all layers
        base, last_emission = mvp.ctypes.data, None
        for i in range(n):
            if not self.vertex_layer:
                raw.bind_framebuffer(GL.GL_FRAMEBUFFER, tg.fbos[i])
                raw.clear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
            raw.uniform_matrix4fv(loc["clip_from_world"], 1, GL.GL_FALSE, ctypes.c_void_p(base + 64 * i))
            raw.uniform1f(loc["light_scale"], float(light_scale[i]))
            raw.uniform1i(loc["layer"], i)
            for emission, offsets, counts in gs.draws(keep[i]):
                if emission is not last_emission:
                    raw.uniform3fv(loc["emission"], 1, ctypes.c_void_p(emission.ctypes.data))
                    last_emission = emission
                raw.multi_draw_elements(
                    GL.GL_TRIANGLES,
                    ctypes.c_void_p(counts.ctypes.data),
                    GL.GL_UNSIGNED_INT,
                    ctypes.c_void_p(offsets.ctypes.data),
                    len(counts),
                )
        raw.bind_vertex_array(0)
        raw.bind_framebuffer(GL.GL_FRAMEBUFFER, 0)
        if self.profile:  # split the submission from llvmpipe's rasterisation (which the readback waits for)
            t1 = time.perf_counter()
            GL.glFinish()
            t2 = time.perf_counter()
            self.timings["draw"] += t1 - t0
            self.timings["raster"] += t2 - t1
        t2 = time.perf_counter()
        self._read(GL, tg.color, GL.GL_RGB, GL.GL_UNSIGNED_BYTE, tg.rgb)
        if depth:
            self._read(GL, tg.depth, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, tg.zbuf)
        if self.profile:
            self.timings["readback"] += time.perf_counter() - t2
        return tg

    def _read(self, GL, texture: int, fmt, gltype, out: np.ndarray) -> None:
        """All layers of a 2-D array texture into ``out`` (layers, H, W[, 3]) with one ``glGetTexImage``."""
        raw = self._raw
        raw.bind_texture(GL.GL_TEXTURE_2D_ARRAY, texture)
        raw.get_tex_image(GL.GL_TEXTURE_2D_ARRAY, 0, fmt, gltype, ctypes.c_void_p(out.ctypes.data))
        raw.bind_texture(GL.GL_TEXTURE_2D_ARRAY, 0)


_lean: LeanRasterizer | None = None


def lean_rasterizer() -> LeanRasterizer:
    """The process-wide :class:`LeanRasterizer` (GL objects created on first render)."""
    global _lean
    if _lean is None:
        _lean = LeanRasterizer()
    return _lean
