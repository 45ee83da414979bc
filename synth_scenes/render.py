"""Off-screen rendering of synth scenes: the public :class:`Renderer` and its two backends.

* ``backend="lean"`` (default, :mod:`synth_scenes.raster`): flat Lambert shading (directional
  lights + ambient, emissive lamps) of the merged scene meshes, several views per pass.
* ``backend="pyrender"`` (:mod:`synth_scenes.pbr`): pyrender's PBR shader with 4x MSAA, kept
  for comparison of pixels and speed.

Both draw on the single process-wide GL context of :mod:`synth_scenes.gl` (EGL, or OSMesa with
``PYOPENGL_PLATFORM=osmesa``) and upload a scene's geometry once (cached weakly per scene
object); a frame only sets the camera and the light scale. Both are bit-exact: the same scene
config and pose give byte-identical images in every process, for every scene object built from
that config and every :class:`Renderer`; :meth:`Renderer.render_many` equals N calls of
:meth:`Renderer.render`. The two backends' pixels differ from each other (see
``examples/bench_render.py``).

Render conditions: besides the pose, a frame's pixels depend on its light scale and, optionally, an
image-space effect (:class:`~synth_scenes.image_ood.RenderConditions`, given as ``conditions=``). The
backends render the clean image with the light scale; the effect is then applied to the output image
(:func:`~synth_scenes.image_ood.apply_effect`), the same function for both backends. An effect that
needs depth gets it from the backend even when ``depth=False`` (the RGB does not depend on it).

Camera: ``world_from_cam`` (4, 4), OpenGL axes (x right, y up, looking along -z), world y up.
``depth`` is the z-depth along the optical axis in metres (0 where nothing was hit).
"""

from __future__ import annotations

import logging

import numpy as np

from .geometry import intrinsics_from_fov
from .gl import RenderingUnavailable
from .image_ood import EffectContext, RenderConditions, apply_effect
from .lighting import check_light_scale
from .pbr import pyrender_backend
from .raster import lean_rasterizer
from .scene import Scene

__all__ = ["Renderer", "get_renderer", "RenderingUnavailable", "BACKENDS"]

logger = logging.getLogger(__name__)

BACKENDS = ("lean", "pyrender")
"""Renderer backends: ``lean`` (default) and ``pyrender``."""

_BACKEND_FACTORIES = {"lean": lean_rasterizer, "pyrender": pyrender_backend}
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"unknown renderer backend {backend!r}; choose from {list(BACKENDS)}")
    return backend


def _check_poses(world_from_cam) -> np.ndarray:
    """Validate poses (N, 4, 4): finite, orthonormal rotation with det +1, last row (0, 0, 0, 1)."""
    T = np.asarray(world_from_cam, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {T.shape}")
    if len(T) == 0:
        return T
    if not np.isfinite(T).all():
        raise ValueError("world_from_cam must be finite")
    R = T[:, :3, :3]
    if np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() > 1e-5 or (np.linalg.det(R) < 0).any():
        raise ValueError("world_from_cam rotation must be orthonormal with det +1")
    if np.abs(T[:, 3] - _LAST_ROW).max() > 1e-5:
        raise ValueError("world_from_cam last row must be (0, 0, 0, 1)")
    return np.ascontiguousarray(T)


def _check_light_scales(light_scale, n: int) -> np.ndarray:
    """A float or (N,) array of light scales in (0, 1] -> (N,) float64."""
    arr = np.asarray(light_scale, dtype=float)
    if arr.ndim == 0:
        return np.full(n, check_light_scale(float(arr)))
    if arr.shape != (n,):
        raise ValueError(f"light_scale must be a float or an array of shape ({n},), got shape {arr.shape}")
    return np.array([check_light_scale(s) for s in arr])


def _check_conditions(conditions, light_scale, n: int) -> list[RenderConditions]:
    """One :class:`RenderConditions` or a sequence of N -> a list of N (``light_scale`` must stay 1.0)."""
    if np.ndim(light_scale) != 0 or float(light_scale) != 1.0:
        raise ValueError("give the light scale inside conditions (RenderConditions.light_scale), not both")
    if isinstance(conditions, RenderConditions):
        return [conditions] * n
    items = list(conditions) if isinstance(conditions, (list, tuple, np.ndarray)) else None
    if items is None or len(items) != n or not all(isinstance(c, RenderConditions) for c in items):
        got = len(items) if items is not None else type(conditions).__name__
        raise ValueError(f"conditions must be a RenderConditions or a sequence of {n} of them, got {got}")
    return items


class Renderer:
    """Renders ``width × height`` RGB (uint8) and optional depth (float32, metres) images.

    ``yfov_deg`` is the vertical field of view; :attr:`K` holds the matching intrinsics.
    ``backend`` is one of :data:`BACKENDS`. Renderers are cheap: all of them share one GL
    context per process.
    """

    def __init__(self, width: int, height: int, yfov_deg: float = 70.0, backend: str = "lean"):
        if isinstance(width, bool) or int(width) != width or int(width) < 1:
            raise ValueError(f"width must be a positive integer, got {width!r}")
        if isinstance(height, bool) or int(height) != height or int(height) < 1:
            raise ValueError(f"height must be a positive integer, got {height!r}")
        self.width, self.height = int(width), int(height)
        self.yfov_deg = float(yfov_deg)
        self.backend = _check_backend(backend)
        self.K = intrinsics_from_fov(self.width, self.height, self.yfov_deg)

    def __repr__(self) -> str:
        return f"Renderer({self.width}, {self.height}, yfov_deg={self.yfov_deg}, backend={self.backend!r})"

    def _draw(self, scene: Scene, poses: np.ndarray, light_scale, depth: bool, conditions=None):
        if not isinstance(scene, Scene):
            raise ValueError(f"render needs a synth_scenes Scene, got {type(scene).__name__}")
        if conditions is None:
            conds = None
            scales = _check_light_scales(light_scale, len(poses))
        else:
            conds = _check_conditions(conditions, light_scale, len(poses))
            scales = np.array([c.light_scale for c in conds], dtype=float)
        if len(poses) == 0:
            rgb = np.empty((0, self.height, self.width, 3), dtype=np.uint8)
            return rgb, (np.empty((0, self.height, self.width), dtype=np.float32) if depth else None)
        backend = _BACKEND_FACTORIES[self.backend]()
        if conds is None or not any(c.has_effect for c in conds):
            return backend.render(scene, poses, self.width, self.height, self.yfov_deg, scales, bool(depth))
        need_depth = bool(depth) or any(c.needs_depth for c in conds)
        rgb, z = backend.render(scene, poses, self.width, self.height, self.yfov_deg, scales, need_depth)
        for i, c in enumerate(conds):  # the image effects, on the output images
            ctx = EffectContext(None if z is None else z[i], poses[i], self.K, c.light_scale)
            rgb[i], zi = apply_effect(rgb[i], c, ctx)
            if depth and zi is not None:
                z[i] = zi
        return rgb, (z if depth else None)

    def render(
        self,
        scene: Scene,
        world_from_cam,
        depth: bool = False,
        light_scale: float = 1.0,
        conditions: RenderConditions | None = None,
    ):
        """Render ``scene`` from ``world_from_cam`` (4, 4).

        Returns ``rgb`` uint8 (H, W, 3), or ``(rgb, depth)`` with depth float32 (H, W) in
        metres if ``depth=True``. ``light_scale`` in (0, 1] dims every light; ``conditions``
        (a :class:`~synth_scenes.image_ood.RenderConditions`) replaces it and adds an image effect.
        Raises :class:`RenderingUnavailable` if no GL platform works.
        """
        T = np.asarray(world_from_cam, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"world_from_cam must have shape (4, 4), got {T.shape}")
        if conditions is None:
            light_scale = check_light_scale(light_scale)
        elif not isinstance(conditions, RenderConditions):
            raise ValueError(f"conditions must be a RenderConditions, got {type(conditions).__name__}")
        rgb, z = self._draw(scene, _check_poses(T[None]), light_scale, depth, conditions)
        return (rgb[0], z[0]) if depth else rgb[0]

    def render_many(self, scene: Scene, world_from_cam, depth: bool = False, light_scale=1.0, conditions=None):
        """Render poses (N, 4, 4) in as few passes as the backend allows.

        ``light_scale`` is a float or an (N,) array in (0, 1]; ``conditions`` (one
        :class:`~synth_scenes.image_ood.RenderConditions` or a sequence of N) replaces it and adds
        the image effects. Returns rgb uint8 (N, H, W, 3) [and depth float32 (N, H, W)],
        byte-identical to N calls of :meth:`render`.
        """
        rgb, z = self._draw(scene, _check_poses(world_from_cam), light_scale, depth, conditions)
        return (rgb, z) if depth else rgb


_renderers: dict[tuple[int, int, float, str], Renderer] = {}


def get_renderer(width: int, height: int, yfov_deg: float = 70.0, backend: str = "lean") -> Renderer:
    """The process-wide :class:`Renderer` for this size, field of view and backend (created lazily)."""
    key = (int(width), int(height), float(yfov_deg), _check_backend(backend))
    r = _renderers.get(key)
    if r is None:
        r = Renderer(width, height, yfov_deg, backend)
        _renderers[key] = r
    return r
