"""The pyrender backend: pyrender's PBR shader on the shared context, made deterministic.

One pyrender scene is built per synth :class:`~synth_scenes.scene.Scene` and cached (weakly,
keyed by the scene object); a frame only moves the camera node and, for a new ``light_scale``,
rescales the light intensities. Kept for comparison with the lean renderer
(:mod:`synth_scenes.raster`), which is the default.

Determinism: pyrender 0.1.45 keeps nodes in Python sets (hashed by ``id``, so ordered by memory
address): it binds lights in set order (the shader's float sums then differ from one process
or scene upload to the next) and draws meshes sorted by distance with set order deciding ties
(our two meshes sit at the same pose). The scenes built here are a :class:`pyrender.Scene`
subclass whose ``mesh_nodes`` / ``light_nodes`` (and per-type light nodes) are lists sorted by
node name (every node added here has a unique name), so the light order and the draw order
(diffuse mesh, then lamps) are fixed.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import gl as G
from .scene import Scene

__all__ = ["PyrenderBackend", "pyrender_backend", "LAMP_EMISSION"]

LAMP_EMISSION = 1.6
"""pyrender ``emissiveFactor`` of lamps at ``preset.emission = 1`` (its shader squares it)."""

_BACKGROUND = (0.03, 0.03, 0.035, 1.0)


def _node_key(node) -> str:
    return node.name or ""


_sorted_scene_class: type | None = None


def _sorted_scene_cls() -> type:
    """A ``pyrender.Scene`` subclass whose node collections iterate in name order (built once)."""
    global _sorted_scene_class
    if _sorted_scene_class is not None:
        return _sorted_scene_class
    pyrender = G.import_pyrender()

    class SortedScene(pyrender.Scene):
        @property
        def mesh_nodes(self):
            return sorted(self._mesh_nodes, key=_node_key)

        @property
        def point_light_nodes(self):
            return sorted(self._point_light_nodes, key=_node_key)

        @property
        def spot_light_nodes(self):
            return sorted(self._spot_light_nodes, key=_node_key)

        @property
        def directional_light_nodes(self):
            return sorted(self._directional_light_nodes, key=_node_key)

        @property
        def light_nodes(self):
            return self.point_light_nodes + self.spot_light_nodes + self.directional_light_nodes

    _sorted_scene_class = SortedScene
    return SortedScene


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


def _light_pose(direction: np.ndarray) -> np.ndarray:
    """Node pose (4, 4) whose -z axis is the light's travel ``direction`` (3,)."""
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
    pyrender = G.import_pyrender()
    preset = scene.lighting
    ambient = np.array(preset.ambient, dtype=float)
    ps = _sorted_scene_cls()(bg_color=np.array(_BACKGROUND), ambient_light=ambient.copy())
    gl = _GLScene(scene=ps, camera_node=None, ambient=ambient)
    for kind in ("diffuse", "emissive"):
        mesh = scene.meshes.get(kind)
        if mesh is None:
            continue
        pm = pyrender.Mesh.from_trimesh(mesh, smooth=False)  # no material=: it would drop the face colours
        emission = LAMP_EMISSION * preset.emission if kind == "emissive" else 0.0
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
        ps.add(pm, name=f"mesh_{kind}")
    for i, (direction, color, intensity) in enumerate(scene.directional_lights()):
        light = pyrender.DirectionalLight(color=np.array(color), intensity=float(intensity))
        ps.add(light, pose=_light_pose(direction), name=f"light_{i}")
        gl.lights.append((light, float(intensity)))
    cam = pyrender.PerspectiveCamera(yfov=math.radians(70.0), znear=scene.params.znear, zfar=scene.params.zfar)
    gl.camera_node = ps.add(cam, pose=np.eye(4), name="camera")
    return gl


class PyrenderBackend:
    """Renders with ``pyrender.OffscreenRenderer`` (PBR shader, 4x MSAA), one view at a time."""

    def __init__(self):
        self._cache: weakref.WeakKeyDictionary[Scene, _GLScene] = weakref.WeakKeyDictionary()

    def gl_scene(self, scene: Scene) -> _GLScene:
        """The cached pyrender scene of ``scene`` (built on first use)."""
        gl = self._cache.get(scene)
        if gl is None:
            gl = _build_gl_scene(scene)
            self._cache[scene] = gl
        return gl

    def cached(self, scene: Scene) -> bool:
        """Whether ``scene`` already has a pyrender scene."""
        return scene in self._cache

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
        """Views (N, 4, 4) -> rgb uint8 (N, H, W, 3) and depth float32 (N, H, W) or None."""
        n = len(world_from_cam)
        rgb = np.empty((n, height, width, 3), dtype=np.uint8)
        z = np.empty((n, height, width), dtype=np.float32) if depth else None
        with G.context_lock:
            offscreen = G.shared_offscreen_renderer(width, height)
            try:
                gl = self.gl_scene(scene)
                cam = gl.camera_node.camera
                cam.yfov = math.radians(yfov_deg)
                cam.znear, cam.zfar = scene.params.znear, scene.params.zfar
                for i in range(n):
                    gl.scene.set_pose(gl.camera_node, world_from_cam[i])
                    gl.set_light_scale(float(light_scale[i]))
                    color, zi = offscreen.render(gl.scene)
                    rgb[i] = color[..., :3]
                    if depth:
                        z[i] = zi
            finally:
                G.release_context()  # another thread may render next
        return rgb, z


_backend: PyrenderBackend | None = None


def pyrender_backend() -> PyrenderBackend:
    """The process-wide :class:`PyrenderBackend`."""
    global _backend
    if _backend is None:
        _backend = PyrenderBackend()
    return _backend
