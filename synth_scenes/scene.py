"""``Scene``: the template every scene family fills in.

The base class owns everything that is the same for all families: seeding, landmark
objects, the mapped trajectory with jitter, in-distribution test poses, OOD pose families
with graded levels, analytic free space (an interior box minus obstacle boxes), symmetric
poses, and top-down outlines. A family (see ``corridor.py``, ``room.py``, ``hall.py``)
writes only what differs:

* ``Params`` — its frozen parameter dataclass (a :class:`~synth_scenes.params.SceneParams`);
* ``_build_geometry(rng)`` — add coloured meshes (``self._add(...)``), set the interior box
  (``self._set_interior``) and add obstacle boxes (``self._add_obstacle``);
* ``_path(s)`` — the nominal mapped path at parameters ``s`` in [0, 1] as :class:`PathPoints`;
* ``_landmark_anchor(rng)`` — where the next landmark goes (position, facing axis);
* ``_symmetry_transforms()`` — the world transforms (K, 4, 4) mapping the landmark-free
  scene onto itself, and ``_in_mapped_extent(positions)``;
* ``_unseen_path(level, n, rng)`` — poses beyond the mapped extent; plus class attributes
  ``closed_path``, ``lights_from_below``, ``light_gain`` and ``default_levels`` overrides.

OOD families (what a level means, the in-distribution level, distances) are data in
:mod:`synth_scenes.ood`; this class only turns them into poses of its scene.

Frames: world y up; poses are ``world_from_cam`` with OpenGL camera axes (see ``geometry``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import trimesh

from . import meshes as M
from .image_ood import RenderConditions
from .lighting import LIGHTING_PRESETS, LightingPreset
from .ood import get_ood_family
from .params import SceneParams
from .trajectory import PathPoints

if TYPE_CHECKING:  # config.py imports the families, which import this module: annotations only
    from .config import SceneConfig

__all__ = ["Scene", "PathPoints", "Box", "FreeSpaceError"]

logger = logging.getLogger(__name__)

_FREE_SAMPLE_BATCH = 256  # candidate positions per rejection-sampling round
_FREE_SAMPLE_MAX_DRAWS = 200_000  # give up after this many candidates without filling the request


class FreeSpaceError(RuntimeError):
    """No (or too little) free space to place cameras: the scene parameters are inconsistent."""


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``lo`` (3,) .. ``hi`` (3,) in world coordinates."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo = tuple(float(v) for v in self.lo)
        hi = tuple(float(v) for v in self.hi)
        if len(lo) != 3 or len(hi) != 3 or any(h < lo_ for lo_, h in zip(lo, hi)):
            raise ValueError(f"Box needs 3-D corners with hi >= lo, got lo={self.lo}, hi={self.hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)


class Scene:
    """Base class of the scene families; construct through :func:`synth_scenes.make_scene`.

    Attributes: ``config`` (:class:`SceneConfig`), ``params`` (the family's resolved
    ``Params``), ``lighting`` (:class:`LightingPreset`), ``meshes`` (dict ``'diffuse'`` /
    ``'emissive'`` → one merged ``trimesh.Trimesh`` or ``None``), ``obstacles`` (list of
    :class:`Box`), ``landmarks`` (list of dicts: kind, centre, colour).
    """

    family: ClassVar[str] = ""
    Params: ClassVar[type[SceneParams]] = SceneParams
    closed_path: ClassVar[bool] = False
    lights_from_below: ClassVar[bool] = False
    light_gain: ClassVar[float] = 1.0
    symmetry_description: ClassVar[str] = ""

    def __init__(self, config: SceneConfig):
        if not all(hasattr(config, a) for a in ("family", "params", "seed", "lighting", "to_dict")):
            raise ValueError(f"Scene needs a SceneConfig (build scenes with make_scene), got {type(config).__name__}")
        if config.family != self.family:
            raise ValueError(f"{type(self).__name__} is family {self.family!r}, config says {config.family!r}")
        self.config = config
        self.params = self.Params.from_dict(config.params)
        self.lighting: LightingPreset = LIGHTING_PRESETS[config.lighting]
        self._parts: dict[str, list[trimesh.Trimesh]] = {"diffuse": [], "emissive": []}
        self.obstacles: list[Box] = []
        self.landmarks: list[dict[str, Any]] = []
        self._interior: Box | None = None
        geo_seed, landmark_seed = np.random.SeedSequence([config.seed, _family_code(self.family)]).spawn(2)
        self._build_geometry(np.random.default_rng(geo_seed))
        if self._interior is None:
            raise RuntimeError(f"{type(self).__name__}._build_geometry must call _set_interior")
        self._place_landmarks(np.random.default_rng(landmark_seed))
        self.meshes: dict[str, trimesh.Trimesh | None] = {k: M.merge(v) for k, v in self._parts.items()}
        self._parts = {}
        self._obs_lo = np.array([b.lo for b in self.obstacles]).reshape(-1, 3)
        self._obs_hi = np.array([b.hi for b in self.obstacles]).reshape(-1, 3)
        self._reference: np.ndarray | None = None
        logger.debug(
            "built %s scene (seed %d): %d faces, %d obstacles",
            self.family,
            config.seed,
            sum(len(m.faces) for m in self.meshes.values() if m is not None),
            len(self.obstacles),
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r})"

    # ------------------------------------------------------------------ family hooks
    def _build_geometry(self, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _path(self, s: np.ndarray) -> PathPoints:
        raise NotImplementedError

    def _landmark_anchor(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """(position (3,) on a surface, axis name the surface faces, e.g. '+x')."""
        raise NotImplementedError

    def _symmetry_transforms(self) -> np.ndarray:
        raise NotImplementedError

    def _in_mapped_extent(self, positions: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _unseen_path(self, level: float, n: int, rng: np.random.Generator) -> PathPoints:
        raise NotImplementedError

    def max_level(self, ood_family: str) -> float | None:
        """Largest valid level of an OOD family (``None``: unbounded, clamped to free space)."""
        return None

    @property
    def mapped_extent(self) -> dict[str, Any]:
        """JSON-able description of the mapped (training) region."""
        raise NotImplementedError

    # ------------------------------------------------------------------ geometry helpers
    def _add(self, mesh: trimesh.Trimesh | list[trimesh.Trimesh], emissive: bool = False) -> None:
        items = mesh if isinstance(mesh, list) else [mesh]
        self._parts["emissive" if emissive else "diffuse"].extend(items)

    def _set_interior(self, lo, hi) -> None:
        self._interior = Box(tuple(lo), tuple(hi))

    def _add_obstacle(self, lo, hi) -> None:
        self.obstacles.append(Box(tuple(lo), tuple(hi)))

    # ------------------------------------------------------------------ landmarks
    def _place_landmarks(self, rng: np.random.Generator) -> None:
        n = self.params.landmarks
        if n == 0:
            return
        colors = M.distinct_colors(n, rng)
        for i in range(n):
            pos, facing = self._landmark_anchor(rng)
            pos = np.asarray(pos, dtype=float)
            color, second = colors[i], 1.0 - 0.8 * colors[i]
            axis = "xyz".index(facing[1])
            sign = 1.0 if facing[0] == "+" else -1.0
            normal = np.zeros(3)
            normal[axis] = sign
            kind = ("sphere", "box", "poster")[int(rng.integers(3))]
            size = float(rng.uniform(0.35, 0.55))
            if kind == "sphere":
                r = size * 0.5
                centre = pos + normal * (r + 0.02)
                self._add(M.sphere(centre, r, color))
                lo, hi = centre - r, centre + r
            elif kind == "box":  # an L-shaped pair of boxes: asymmetric under rotation
                ext = np.full(3, size)
                ext[axis] = size * 0.8
                centre = pos + normal * (ext[axis] / 2 + 0.01)
                u_ax = [a for a in range(3) if a != axis][int(rng.integers(2))]
                arm = np.array(ext) * 0.5
                arm_c = centre.copy()
                arm_c[u_ax] += (ext[u_ax] + arm[u_ax]) / 2 * rng.choice([-1.0, 1.0])
                self._add(M.box(centre - ext / 2, centre + ext / 2, color))
                self._add(M.box(arm_c - arm / 2, arm_c + arm / 2, second))
                lo = np.minimum(centre - ext / 2, arm_c - arm / 2)
                hi = np.maximum(centre + ext / 2, arm_c + arm / 2)
            else:
                w, h = size * 2.0, size * 1.4
                parts = M.poster(pos, facing, w, h, color, second, rng)
                self._add(parts)
                lo = np.min([p.bounds[0] for p in parts], axis=0)
                hi = np.max([p.bounds[1] for p in parts], axis=0)
            self._add_obstacle(lo, hi)
            self.landmarks.append({"kind": kind, "centre": ((lo + hi) / 2).tolist(), "color": color.tolist()})

    # ------------------------------------------------------------------ lights
    def directional_lights(self) -> list[tuple[np.ndarray, tuple[float, float, float], float]]:
        """World-frame (travel direction (3,), colour, intensity) of the preset's lights.

        Families with ``lights_from_below`` (the hall, whose camera looks at the ceiling)
        mirror the vertical component so the ceiling is lit (a floor-bounce stand-in);
        intensities are multiplied by the family's ``light_gain``.
        """
        out = []
        for li in self.lighting.lights:
            d = np.array(li.direction, dtype=float)
            if self.lights_from_below:
                d[1] = -d[1]
            out.append((d, li.color, li.intensity * self.light_gain))
        return out

    # ------------------------------------------------------------------ trajectories
    def _jittered(self, pts: PathPoints, rng: np.random.Generator | None) -> np.ndarray:
        n = len(pts.yaw)
        if rng is None:
            return pts.poses()
        p = self.params
        pos = pts.position + pts.lateral * rng.normal(0.0, p.jitter_lateral, (n, 1))
        pos[:, 1] += rng.normal(0.0, p.jitter_height, n)
        yaw = pts.yaw + rng.normal(0.0, p.jitter_yaw, n)
        pitch = pts.pitch + rng.normal(0.0, p.jitter_pitch, n)
        roll = rng.normal(0.0, p.jitter_roll, n)
        return PathPoints(pos, yaw, pitch, pts.lateral).poses(roll)

    def _mapped_s(self, n: int) -> np.ndarray:
        if self.closed_path:
            return np.arange(n) / n
        return np.linspace(0.0, 1.0, n) if n > 1 else np.array([0.5])

    def mapped_trajectory(self, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Training poses (n, 4, 4): ``n`` evenly spaced points of the mapped path, jittered
        with ``rng`` (``rng=None``: exactly on the nominal path)."""
        n = _check_n(n)
        return self._clamp_poses(self._jittered(self._path(self._mapped_s(n)), rng))

    def test_poses(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """In-distribution test poses (n, 4, 4): uniformly random points of the mapped path, jittered."""
        n = _check_n(n)
        rng = _check_rng(rng)
        s = np.sort(rng.uniform(0.0, 1.0, n))
        return self._clamp_poses(self._jittered(self._path(s), rng))

    def reference_trajectory(self, spacing: float = 0.02) -> np.ndarray:
        """The nominal mapped path (M, 4, 4) sampled every ~``spacing`` metres (for distances)."""
        if spacing <= 0:
            raise ValueError(f"spacing must be > 0, got {spacing}")
        if self._reference is None or getattr(self, "_reference_spacing", None) != spacing:
            dense = self._path(np.linspace(0.0, 1.0, 2001)).position
            length = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
            n = max(2, int(math.ceil(length / spacing)) + 1)
            self._reference = self._path(np.linspace(0.0, 1.0, n)).poses()
            self._reference_spacing = spacing
        return self._reference

    def default_levels(self, ood_family: str) -> tuple[float, ...]:
        """Graded levels of an OOD family for this scene (first level = in-distribution): the
        family's :attr:`~synth_scenes.ood.OODFamily.default_levels`; a scene family overrides this method
        where its geometry needs other levels (the corridor's ``unseen``)."""
        family = get_ood_family(ood_family)
        return tuple(family.default_levels)

    def ood_light_scale(self, ood_family: str, level: float) -> float:
        """Render-time light scale for an OOD condition: the level for ``light``, else 1."""
        return get_ood_family(ood_family).light_scale(level)

    def ood_conditions(self, ood_family: str, level: float, seed: int = 0) -> RenderConditions:
        """Render conditions of an OOD frame (:meth:`synth_scenes.ood.OODFamily.conditions`): the light
        scale, or the image effect at ``level`` with the frame's ``seed``."""
        return get_ood_family(ood_family).conditions(level, seed)

    def ood_poses(self, ood_family: str, level: float, n: int, rng: np.random.Generator) -> np.ndarray:
        """OOD poses (n, 4, 4) at ``level`` of ``ood_family``, always in free space.

        Offset families (lateral, height, yaw, pitch): test-path points offset by ``level`` with a
        random sign (:meth:`synth_scenes.ood.OODFamily.apply`); light and image families: in-distribution
        poses (use :meth:`ood_conditions` for the render conditions); unseen: poses beyond the mapped extent
        by ``level`` metres. The in-distribution level (0; light: 1) equals the test distribution.
        """
        family = get_ood_family(ood_family)
        n = _check_n(n)
        rng = _check_rng(rng)
        level = family.check_level(level)
        if family.kind in ("light", "image"):
            return self.test_poses(n, rng)
        cap = self.max_level(family.name)
        if cap is not None and level > cap + 1e-9:
            raise ValueError(f"{family.name} level {level} exceeds this {self.family} scene's maximum {cap:.3g}")
        if family.kind == "region":
            pts = self._unseen_path(level, n, rng)
        else:
            pts = self._path(np.sort(rng.uniform(0.0, 1.0, n)))
            sign = rng.choice([-1.0, 1.0], size=n)
            pts = family.apply(pts, sign * level)
        return self._clamp_poses(self._jittered(pts, rng))

    def _clamp_poses(self, poses: np.ndarray) -> np.ndarray:
        out = poses.copy()
        for i in range(len(out)):
            if not self.free_space_contains(out[i, :3, 3]):
                out[i, :3, 3] = self.clamp_to_free_space(out[i, :3, 3])
        return out

    # ------------------------------------------------------------------ free space
    def free_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)): the interior box shrunk by ``clearance`` (obstacles not removed;
        see :meth:`free_space_contains`)."""
        c = self.params.clearance
        return np.array(self._interior.lo) + c, np.array(self._interior.hi) - c

    def sample_free_positions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` camera centres (n, 3) drawn uniformly from free space (rejection sampling in
        :meth:`free_box`); :class:`FreeSpaceError` if free space is too small to find them."""
        n = _check_n(n)
        rng = _check_rng(rng)
        lo, hi = self.free_box()
        if np.any(hi <= lo):
            raise FreeSpaceError(
                f"{self.family} scene has no free space: clearance {self.params.clearance} m too large"
            )
        found: list[np.ndarray] = []
        have = draws = 0
        while have < n:
            if draws >= _FREE_SAMPLE_MAX_DRAWS:
                raise FreeSpaceError(
                    f"found only {have} of {n} free positions in {draws} uniform draws in the {self.family} "
                    "scene's free box: obstacles fill almost all of it (lower clearance or the obstacle sizes)"
                )
            cand = rng.uniform(lo, hi, size=(_FREE_SAMPLE_BATCH, 3))
            draws += _FREE_SAMPLE_BATCH
            ok = cand[self.free_space_contains(cand)]
            found.append(ok[: n - have])
            have += len(found[-1])
        return np.concatenate(found)

    def free_space_contains(self, position) -> bool | np.ndarray:
        """Whether camera centre(s) ``position`` (3,) or (N, 3) keep ``clearance`` from all
        surfaces: inside the shrunken interior box and outside every grown obstacle box."""
        p = np.asarray(position, dtype=float)
        single = p.ndim == 1
        p = p.reshape(-1, 3)
        lo, hi = self.free_box()
        inside = np.all((p >= lo) & (p <= hi), axis=1)
        if len(self._obs_lo):
            c = self.params.clearance
            hit = np.all(
                (p[:, None, :] > self._obs_lo[None] - c) & (p[:, None, :] < self._obs_hi[None] + c), axis=2
            ).any(axis=1)
            inside &= ~hit
        return bool(inside[0]) if single else inside

    def clamp_to_free_space(self, position) -> np.ndarray:
        """The nearest-ish free position (3,): clamp into the interior, then push out of
        grown obstacle boxes along their axis of least penetration (a few passes)."""
        p = np.asarray(position, dtype=float).reshape(3).copy()
        if not np.all(np.isfinite(p)):
            raise ValueError(f"position must be finite, got {position!r}")
        lo, hi = self.free_box()
        eps = 1e-6
        p = np.clip(p, lo + eps, hi - eps)
        c = self.params.clearance + 1e-4
        for _ in range(8):
            moved = False
            for olo, ohi in zip(self._obs_lo - c, self._obs_hi + c):
                if np.all(p > olo) and np.all(p < ohi):
                    best, best_d = None, np.inf
                    for ax in range(3):
                        for target in (olo[ax], ohi[ax]):
                            if lo[ax] <= target <= hi[ax] and abs(target - p[ax]) < best_d:
                                best, best_d = (ax, target), abs(target - p[ax])
                    if best is None:
                        raise RuntimeError("no free space next to an obstacle; scene parameters are inconsistent")
                    p[best[0]] = best[1]
                    moved = True
            if not moved:
                break
        return p

    # ------------------------------------------------------------------ symmetry
    def symmetric_poses(self, world_from_cam) -> np.ndarray:
        """All poses (K, 4, 4) that look identical to ``world_from_cam`` (4, 4) under the
        symmetry of the landmark-free scene and lie within the mapped extent; the first is the
        input itself. With ``landmarks > 0`` they differ only by the landmarks."""
        T = np.asarray(world_from_cam, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"world_from_cam must be (4, 4), got {T.shape}")
        cand = self._symmetry_transforms() @ T
        keep = self._in_mapped_extent(cand[:, :3, 3])
        keep[0] = True
        return np.concatenate([T[None], cand[1:][keep[1:]]])

    # ------------------------------------------------------------------ maps
    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((xmin, xmax), (zmin, zmax)) of the interior (world x/z, y up), for top-down maps."""
        lo, hi = self._interior.lo, self._interior.hi
        return (lo[0], hi[0]), (lo[2], hi[2])

    def top_down_outline(self) -> list[np.ndarray]:
        """2-D polylines (K, 2) in world (x, z): the interior walls, then every obstacle box."""
        (x0, x1), (z0, z1) = self.bounds
        lines = [np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1], [x0, z0]])]
        for b in self.obstacles:
            lines.append(
                np.array(
                    [[b.lo[0], b.lo[2]], [b.hi[0], b.lo[2]], [b.hi[0], b.hi[2]], [b.lo[0], b.hi[2]], [b.lo[0], b.lo[2]]]
                )
            )
        return lines


def _family_code(name: str) -> int:
    return int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little") % (2**31)


def _check_n(n) -> int:
    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise ValueError(f"number of poses must be a positive integer, got {n!r}")
    return int(n)


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng
