"""``room``: a room symmetric under a 180° (option: 90°) rotation about the vertical axis.

Rotational ambiguity. The room is centred at the origin (x: width, z: length, floor y = 0).
Walls, furniture, pictures, floor tiles and lamps are generated for a fundamental domain
(two adjacent walls for 180°, one wall for 90°) and copied by the rotations, so with
``landmarks=0`` a camera and its rotated copies see identical images. The mapped trajectory
is ``loops`` revolutions of a circle of ``loop_radius`` around the centre, looking outward
on even revolutions and inward on odd ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import meshes as M
from .geometry import rot_y
from .params import SceneParams, param
from .scene import Scene
from .trajectory import PathPoints

__all__ = ["RoomParams", "Room"]

_DECOR_DEPTH = 0.45  # deepest furniture (m)


@dataclass(frozen=True)
class RoomParams(SceneParams):
    width: float = param(9.0, "inner size along x (m)")
    length: float = param(7.0, "inner size along z (m); must equal width for symmetry=90")
    height: float = param(3.0, "inner height (m)")
    symmetry: int = param(180, "rotational symmetry in degrees: 180 or 90")
    loop_radius: float = param(1.2, "radius of the mapped circular trajectory (m)")
    loops: int = param(2, "revolutions of the mapped trajectory (even: outward, odd: inward looking)")
    decor_per_wall: int = param(3, "furniture/pictures/doors per wall of the fundamental domain")
    floor_tile: float = param(0.5, "floor tile size (m)")
    lamps: bool = param(True, "emissive ceiling lamps (symmetric)")
    wall_color: tuple[float, float, float] = param((0.55, 0.62, 0.70), "RGB of the walls facing ±z")
    wall_color_b: tuple[float, float, float] = param((0.72, 0.64, 0.50), "RGB of the walls facing ±x (180° only)")
    floor_color: tuple[float, float, float] = param((0.46, 0.38, 0.30), "floor RGB")
    ceiling_color: tuple[float, float, float] = param((0.82, 0.82, 0.80), "ceiling RGB")
    zfar: float = param(20.0, "far clipping plane (m)")

    PRESETS = {
        "default": {},
        "square90": {"symmetry": 90, "width": 7.0, "length": 7.0},
        "small": {"width": 6.0, "length": 5.0, "loop_radius": 0.9, "decor_per_wall": 2},
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("width", "length", "height", "loop_radius", "floor_tile"):
            if getattr(self, name) <= 0:
                raise ValueError(f"room {name} must be > 0, got {getattr(self, name)}")
        if self.symmetry not in (90, 180):
            raise ValueError(f"room symmetry must be 180 or 90, got {self.symmetry}")
        if self.symmetry == 90 and abs(self.width - self.length) > 1e-9:
            raise ValueError(f"room symmetry=90 needs width == length, got {self.width} and {self.length}")
        if self.loops < 1:
            raise ValueError(f"room loops must be >= 1, got {self.loops}")
        if self.decor_per_wall < 0:
            raise ValueError(f"room decor_per_wall must be >= 0, got {self.decor_per_wall}")
        if self.loop_radius + self.clearance + _DECOR_DEPTH + 0.1 > min(self.width, self.length) / 2:
            raise ValueError(f"room loop_radius {self.loop_radius} too large for a {self.width}x{self.length} room")
        if not self.clearance < self.camera_height < self.height - self.clearance:
            raise ValueError(f"camera_height {self.camera_height} must be within the room height")
        for name in ("wall_color", "wall_color_b", "floor_color", "ceiling_color"):
            if not all(0.0 <= c <= 1.0 for c in getattr(self, name)):
                raise ValueError(f"room {name} must be RGB values in [0, 1]")


class Room(Scene):
    family = "room"
    Params = RoomParams
    closed_path = True
    symmetry_description = "rotation by 180° (or 90°) about the vertical through the room centre"

    @property
    def rotation_angles(self) -> np.ndarray:
        k = 360 // self.params.symmetry
        return np.arange(k) * np.deg2rad(self.params.symmetry)

    def _rotations(self) -> list[np.ndarray]:
        out = []
        for a in self.rotation_angles:
            T = np.eye(4)
            T[:3, :3] = rot_y(a)
            out.append(T)
        return out

    def _build_geometry(self, rng: np.random.Generator) -> None:
        p = self.params
        W, D, H = p.width, p.length, p.height
        self._set_interior((-W / 2, 0.0, -D / 2), (W / 2, H, D / 2))
        # fundamental walls: (centre of wall line, facing axis, along-axis index, length, colour)
        walls = [((0.0, -D / 2), "+z", 0, W, p.wall_color)]
        if p.symmetry == 180:
            walls.append(((W / 2, 0.0), "-x", 2, D, p.wall_color_b))
        parts: list = []
        obstacles: list[tuple[np.ndarray, np.ndarray]] = []
        for (cx, cz), facing, along, length, color in walls:
            self._build_wall(rng, parts, obstacles, cx, cz, facing, along, length, color)
        if p.lamps:
            lamp = M.box((W / 4 - 0.4, H - 0.06, -0.2), (W / 4 + 0.4, H, 0.2), (1.0, 0.95, 0.85))
        rotations = self._rotations()
        for R in rotations:
            for m in parts:
                self._add(M.transformed(m, R))
            for lo, hi in obstacles:
                corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
                rc = corners @ R[:3, :3].T
                self._add_obstacle(rc.min(axis=0), rc.max(axis=0))
            if p.lamps:
                self._add(M.transformed(lamp, R), emissive=True)
        self._decor_boxes = list(self.obstacles)
        # floor tiles: colour noise keyed by the tile's orbit under the rotations
        nx, nz = max(1, int(round(W / p.floor_tile))), max(1, int(round(D / p.floor_tile)))
        tx, tz = W / nx, D / nz
        centres = [(-W / 2 + (i + 0.5) * tx, -D / 2 + (j + 0.5) * tz) for i in range(nx) for j in range(nz)]
        keys = [self._orbit_key(c) for c in centres]
        palette = {k: M.jitter_color(p.floor_color, rng, p.color_noise) for k in sorted(set(keys))}
        for (x, z), k in zip(centres, keys):
            self._add(M.quad((x, 0.0, z), "+y", tx, tz, palette[k]))
        self._add(M.quad((0.0, H, 0.0), "-y", W, D, p.ceiling_color))

    def _orbit_key(self, xz) -> tuple[float, float]:
        pts = []
        for a in self.rotation_angles:
            v = rot_y(a) @ np.array([xz[0], 0.0, xz[1]])
            pts.append((round(float(v[0]), 4) + 0.0, round(float(v[2]), 4) + 0.0))
        return min(pts)

    def _build_wall(self, rng, parts, obstacles, cx, cz, facing, along, length, color) -> None:
        """Panels, trim and decor of one fundamental wall (appended to ``parts``/``obstacles``)."""
        p = self.params
        H = p.height
        axis = "xyz".index(facing[1])
        inward = np.zeros(3)
        inward[axis] = 1.0 if facing[0] == "+" else -1.0
        base = np.array([cx, 0.0, cz])

        def at(u: float, y: float, d: float = 0.0) -> np.ndarray:
            q = base.copy()
            q[along] += u
            q[1] = y
            return q + inward * d

        def slab(u0, u1, y0, y1, d0, d1, rgb, obstacle=False):
            a, b = at(u0, y0, d0), at(u1, y1, d1)
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            parts.append(M.box(lo, hi, rgb))
            if obstacle:
                obstacles.append((lo, hi))

        n_panels = max(1, int(round(length / 1.0)))
        pw = length / n_panels
        for i in range(n_panels):
            u = -length / 2 + (i + 0.5) * pw
            size = [H, pw] if along == 2 else [pw, H]
            parts.append(M.quad(at(u, H / 2), facing, size[0], size[1], M.jitter_color(color, rng, p.color_noise)))
        slab(-length / 2, length / 2, 0.0, 0.12, 0.0, 0.03, np.array(color) * 0.4)
        # decor: non-overlapping intervals along the wall
        taken: list[tuple[float, float]] = []
        for _ in range(p.decor_per_wall):
            kind = ("cabinet", "picture", "door")[int(rng.integers(3))]
            w = {"cabinet": rng.uniform(0.6, 1.4), "picture": rng.uniform(0.5, 1.2), "door": 0.9}[kind]
            for _attempt in range(20):
                u = rng.uniform(-length / 2 + w / 2 + 0.3, length / 2 - w / 2 - 0.3)
                if all(u + w / 2 + 0.15 < a or u - w / 2 - 0.15 > b for a, b in taken):
                    break
            else:
                continue
            taken.append((u - w / 2, u + w / 2))
            c = np.clip(rng.uniform(0.15, 0.85, 3), 0, 1)
            if kind == "cabinet":
                h = rng.uniform(0.6, 2.0)
                d = rng.uniform(0.3, _DECOR_DEPTH)
                slab(u - w / 2, u + w / 2, 0.0, h, 0.0, d, c, obstacle=True)
                slab(u - w / 2 + 0.05, u + w / 2 - 0.05, h * 0.45, h * 0.5, d, d + 0.02, c * 0.5)
            elif kind == "picture":
                h = rng.uniform(0.4, 0.9)
                y = rng.uniform(1.2, 1.8)
                slab(u - w / 2, u + w / 2, y - h / 2, y + h / 2, 0.0, 0.03, c * 0.3)
                slab(u - w / 2 + 0.06, u + w / 2 - 0.06, y - h / 2 + 0.06, y + h / 2 - 0.06, 0.03, 0.04, c)
            else:
                slab(u - w / 2, u + w / 2, 0.0, 2.1, 0.0, 0.05, c * 0.6, obstacle=True)
                slab(u + w / 2 - 0.2, u + w / 2 - 0.1, 1.0, 1.08, 0.05, 0.1, (0.85, 0.8, 0.5))

    # ------------------------------------------------------------------ trajectory
    def _path(self, s: np.ndarray) -> PathPoints:
        p = self.params
        phi = 2 * np.pi * p.loops * s
        rev = np.floor(p.loops * s - 1e-12).clip(0).astype(int) % 2
        u = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)
        pos = u * p.loop_radius
        pos[:, 1] = p.camera_height
        yaw = np.where(rev == 0, phi + np.pi, phi)  # outward, then inward
        yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
        return PathPoints(pos, yaw, np.zeros(len(s)), u)

    def _unseen_path(self, level: float, n: int, rng: np.random.Generator) -> PathPoints:
        pts = self._path(np.sort(rng.uniform(0.0, 1.0, n)))
        pos = pts.position + pts.lateral * level
        return PathPoints(pos, pts.yaw, pts.pitch, pts.lateral)

    def max_level(self, ood_family: str) -> float | None:
        if ood_family != "unseen":
            return None
        p = self.params
        return max(0.0, min(p.width, p.length) / 2 - p.clearance - _DECOR_DEPTH - p.loop_radius)

    def default_levels(self, ood_family: str) -> tuple[float, ...]:
        if ood_family == "unseen":
            m = self.max_level("unseen")
            return tuple(round(m * f, 6) for f in (0.0, 0.25, 0.5, 0.75, 1.0))
        if ood_family == "lateral":
            r = min(self.params.loop_radius, self.max_level("unseen")) * 0.8
            return tuple(round(r * f, 6) for f in (0.0, 0.25, 0.5, 0.75, 1.0))
        return super().default_levels(ood_family)

    def _landmark_anchor(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        p = self.params
        W, D = p.width, p.length
        wall = int(rng.integers(4))
        y = rng.uniform(0.5, 2.2)
        if wall < 2:  # walls at z = ∓D/2
            x = rng.uniform(-W / 2 + 0.6, W / 2 - 0.6)
            pos, facing, axis, sign = (
                np.array([x, y, -D / 2 if wall == 0 else D / 2]),
                ("+z", "-z")[wall],
                2,
                (1, -1)[wall],
            )
        else:
            z = rng.uniform(-D / 2 + 0.6, D / 2 - 0.6)
            pos, facing, axis, sign = (
                np.array([W / 2 if wall == 2 else -W / 2, y, z]),
                ("-x", "+x")[wall - 2],
                0,
                (-1, 1)[wall - 2],
            )
        # in front of furniture rather than hidden behind it
        for b in self._decor_boxes:
            others = [a for a in range(3) if a != axis]
            if all(b.lo[a] - 0.2 <= pos[a] <= b.hi[a] + 0.2 for a in others):
                face = b.hi[axis] if sign > 0 else b.lo[axis]
                if (face - pos[axis]) * sign > 0:
                    pos[axis] = face
        return pos, facing

    def _symmetry_transforms(self) -> np.ndarray:
        return np.stack(self._rotations())

    def _in_mapped_extent(self, positions: np.ndarray) -> np.ndarray:
        return np.ones(len(positions), dtype=bool)

    @property
    def mapped_extent(self) -> dict[str, Any]:
        r = self.params.loop_radius
        return {
            "kind": "loop",
            "description": f"{self.params.loops} revolution(s) of a circle r={r:.2f} m about the room centre",
            "x": [-r, r],
            "z": [-r, r],
            "radius_m": r,
            "length_m": 2 * np.pi * r * self.params.loops,
        }
