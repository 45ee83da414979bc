"""Off-screen rendering of synth scenes with pyrender (EGL by default, OSMesa as fallback).

One pyrender scene is built per synth :class:`~synth_scenes.scene.Scene` and cached (weakly,
keyed by the scene object); rendering a frame only moves the camera node and, for a new
``light_scale``, rescales the light intensities — geometry is never rebuilt. All
:class:`Renderer` objects share the single process-wide GL context of
:func:`synth_scenes.gl.shared_offscreen_renderer`.

Camera: ``world_from_cam`` (4, 4), OpenGL axes (x right, y up, looking along −z), world y up.
``depth`` is the z-depth along the optical axis in metres (0 where nothing was hit).
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import intrinsics_from_fov
from .gl import RenderingUnavailable, import_pyrender, shared_offscreen_renderer
from .lighting import check_light_scale
from .scene import Scene

__all__ = ["Renderer", "get_renderer", "RenderingUnavailable"]

logger = logging.getLogger(__name__)

_BACKGROUND = (0.03, 0.03, 0.035, 1.0)
_LAMP_EMISSION = 1.6


@dataclass
class _GLScene:
    """A cached pyrender scene for one synth scene, with handles on what a frame changes."""

    scene: Any
    camera_node: Any
    lights: list[tuple[Any, float]] = field(default_factory=list)  # (light, base intensity)
    ambient: np.ndarray = field(default_factory=lambda: np.zeros(3))
    emissive: list[tuple[Any, np.ndarray]] = field(default_factory=list)  # (material, base factor)
    light_scale: float = 1.0

    def set_light_scale(self, s: float) -> None:
        if s == self.light_scale:
            return
        for light, base in self.lights:
            light.intensity = base * s
        self.scene.ambient_light = self.ambient * s
        for mat, base in self.emissive:
            # pyrender's shader applies emissiveFactor twice (e * e): scale by sqrt(s) for a linear dim.
            mat.emissiveFactor = base * math.sqrt(s)
        self.light_scale = s


_cache: weakref.WeakKeyDictionary[Scene, _GLScene] = weakref.WeakKeyDictionary()


def _light_pose(direction: np.ndarray) -> np.ndarray:
    """Node pose whose −z axis is the light's travel ``direction`` (3,)."""
    z = -np.asarray(direction, dtype=float)
    z /= np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    return T


def _build_gl_scene(scene: Scene) -> _GLScene:
    pyrender = import_pyrender()
    preset = scene.lighting
    ambient = np.array(preset.ambient, dtype=float)
    ps = pyrender.Scene(bg_color=np.array(_BACKGROUND), ambient_light=ambient.copy())
    gl = _GLScene(scene=ps, camera_node=None, ambient=ambient)
    for kind, mesh in scene.meshes.items():
        if mesh is None:
            continue
        pm = pyrender.Mesh.from_trimesh(mesh, smooth=False)  # no material=: it would drop the face colours
        emission = _LAMP_EMISSION * preset.emission if kind == "emissive" else 0.0
        for prim in pm.primitives:
            mat = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                metallicFactor=0.0,
                roughnessFactor=0.9,
                alphaMode="OPAQUE",
                emissiveFactor=[emission] * 3,
            )
            prim.material = mat
            if kind == "emissive":
                gl.emissive.append((mat, np.array([emission] * 3)))
        ps.add(pm)
    for direction, color, intensity in scene.directional_lights():
        light = pyrender.DirectionalLight(color=np.array(color), intensity=float(intensity))
        ps.add(light, pose=_light_pose(direction))
        gl.lights.append((light, float(intensity)))
    cam = pyrender.PerspectiveCamera(yfov=math.radians(70.0), znear=scene.params.znear, zfar=scene.params.zfar)
    gl.camera_node = ps.add(cam, pose=np.eye(4))
    return gl


def _gl_scene(scene: Scene) -> _GLScene:
    gl = _cache.get(scene)
    if gl is None:
        gl = _build_gl_scene(scene)
        _cache[scene] = gl
    return gl


def _check_pose(world_from_cam) -> np.ndarray:
    T = np.asarray(world_from_cam, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"world_from_cam must have shape (4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError("world_from_cam must be finite")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise ValueError("world_from_cam rotation must be orthonormal with det +1")
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0)):
        raise ValueError("world_from_cam last row must be (0, 0, 0, 1)")
    return T


class Renderer:
    """Renders ``width × height`` RGB (uint8) and optional depth (float32, metres) images.

    ``yfov_deg`` is the vertical field of view; :attr:`K` holds the matching intrinsics.
    Renderers are cheap: all of them share one GL context per process.
    """

    def __init__(self, width: int, height: int, yfov_deg: float = 70.0):
        if isinstance(width, bool) or int(width) != width or int(width) < 1:
            raise ValueError(f"width must be a positive integer, got {width!r}")
        if isinstance(height, bool) or int(height) != height or int(height) < 1:
            raise ValueError(f"height must be a positive integer, got {height!r}")
        self.width, self.height = int(width), int(height)
        self.yfov_deg = float(yfov_deg)
        self.K = intrinsics_from_fov(self.width, self.height, self.yfov_deg)

    def __repr__(self) -> str:
        return f"Renderer({self.width}, {self.height}, yfov_deg={self.yfov_deg})"

    def render(self, scene: Scene, world_from_cam, depth: bool = False, light_scale: float = 1.0):
        """Render ``scene`` from ``world_from_cam`` (4, 4).

        Returns ``rgb`` uint8 (H, W, 3), or ``(rgb, depth)`` with depth float32 (H, W) in
        metres if ``depth=True``. ``light_scale`` in (0, 1] dims every light.
        Raises :class:`RenderingUnavailable` if no GL platform works.
        """
        if not isinstance(scene, Scene):
            raise ValueError(f"render needs a synth_scenes Scene, got {type(scene).__name__}")
        T = _check_pose(world_from_cam)
        s = check_light_scale(light_scale)
        offscreen = shared_offscreen_renderer(self.width, self.height)
        gl = _gl_scene(scene)
        cam = gl.camera_node.camera
        cam.yfov = math.radians(self.yfov_deg)
        cam.znear, cam.zfar = scene.params.znear, scene.params.zfar
        gl.scene.set_pose(gl.camera_node, T)
        gl.set_light_scale(s)
        color, z = offscreen.render(gl.scene)
        rgb = np.ascontiguousarray(color[..., :3], dtype=np.uint8)
        if depth:
            return rgb, np.asarray(z, dtype=np.float32)
        return rgb

    def render_many(self, scene: Scene, world_from_cam, depth: bool = False, light_scale: float = 1.0):
        """Render poses (N, 4, 4): rgb (N, H, W, 3) uint8 [and depth (N, H, W) float32]."""
        poses = np.asarray(world_from_cam, dtype=float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {poses.shape}")
        rgbs = np.empty((len(poses), self.height, self.width, 3), np.uint8)
        depths = np.empty((len(poses), self.height, self.width), np.float32) if depth else None
        for i, T in enumerate(poses):
            out = self.render(scene, T, depth=depth, light_scale=light_scale)
            if depth:
                rgbs[i], depths[i] = out
            else:
                rgbs[i] = out
        return (rgbs, depths) if depth else rgbs


_renderers: dict[tuple[int, int, float], Renderer] = {}


def get_renderer(width: int, height: int, yfov_deg: float = 70.0) -> Renderer:
    """The process-wide :class:`Renderer` for this size and field of view (created lazily)."""
    key = (int(width), int(height), float(yfov_deg))
    r = _renderers.get(key)
    if r is None:
        r = Renderer(width, height, yfov_deg)
        _renderers[key] = r
    return r
