"""``corridor``: identical columns, doors and lamps at a fixed period on both walls.

Translational ambiguity. The corridor runs along world z, centred at the origin, floor at
y = 0. With ``landmarks=0`` it is strictly periodic along z with ``period``: the colour noise
repeats every period and the geometry extends beyond the far plane (``zfar``) from every
mapped or unseen camera, so the ends are never visible. The mapped trajectory is the centre
line over ``mapped_periods`` periods, travelling and looking along −z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import meshes as M
from .params import SceneParams, param
from .scene import Scene
from .trajectory import PathPoints

__all__ = ["CorridorParams", "Corridor"]

_WALL = 0.1  # wall / slab thickness (m)


@dataclass(frozen=True)
class CorridorParams(SceneParams):
    width: float = param(3.2, "inner width (m)")
    height: float = param(3.0, "inner height (m)")
    period: float = param(2.0, "repetition period along the corridor (m)")
    repeats: int = param(40, "number of periods; total length = repeats * period")
    mapped_periods: int = param(6, "periods covered by the mapped trajectory (centred)")
    unseen_margin: float = param(8.0, "length beyond each end of the mapped part kept unseen-but-identical (m)")
    column_width: float = param(0.3, "column size along the corridor (m)")
    column_depth: float = param(0.25, "how far columns protrude from the walls (m)")
    doors: bool = param(True, "a door in the middle of every period on both walls")
    door_width: float = param(1.0, "door width (m)")
    door_height: float = param(2.2, "door height (m)")
    lamps: bool = param(True, "an emissive ceiling lamp in the middle of every period")
    tiles_per_period: int = param(2, "floor/wall/ceiling tiles per period along the corridor")
    wall_color: tuple[float, float, float] = param((0.72, 0.68, 0.58), "wall RGB in [0, 1]")
    floor_color: tuple[float, float, float] = param((0.42, 0.40, 0.36), "floor RGB (checker colour A)")
    floor_color_b: tuple[float, float, float] = param((0.26, 0.25, 0.24), "floor RGB (checker colour B)")
    ceiling_color: tuple[float, float, float] = param((0.80, 0.80, 0.78), "ceiling RGB")
    column_color: tuple[float, float, float] = param((0.50, 0.52, 0.58), "column RGB")
    door_color: tuple[float, float, float] = param((0.45, 0.28, 0.16), "door RGB")
    zfar: float = param(14.0, "far clipping plane (m); must be shorter than the corridor beyond the mapped part")

    PRESETS = {
        "default": {},
        "short": {"repeats": 24, "mapped_periods": 4, "unseen_margin": 4.0, "zfar": 10.0},
        "narrow": {"width": 2.4, "column_depth": 0.2},
        "long-period": {"period": 3.0, "repeats": 30, "door_width": 1.4},
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("width", "height", "period", "column_width", "column_depth", "door_width", "door_height"):
            if getattr(self, name) <= 0:
                raise ValueError(f"corridor {name} must be > 0, got {getattr(self, name)}")
        if self.unseen_margin < 0:
            raise ValueError(f"corridor unseen_margin must be >= 0, got {self.unseen_margin}")
        if self.tiles_per_period < 1:
            raise ValueError(f"corridor tiles_per_period must be >= 1, got {self.tiles_per_period}")
        if not 1 <= self.mapped_periods < self.repeats:
            raise ValueError(f"need 1 <= mapped_periods < repeats, got {self.mapped_periods} and {self.repeats}")
        remaining = (self.repeats - self.mapped_periods) / 2 * self.period
        need = self.unseen_margin + self.zfar + 0.5
        if remaining < need:
            raise ValueError(
                f"corridor too short: {remaining:.1f} m beyond each end of the mapped part, need "
                f"unseen_margin + zfar + 0.5 = {need:.1f} m (raise repeats or lower zfar/unseen_margin)"
            )
        if self.column_depth + self.clearance + 0.2 > self.width / 2:
            raise ValueError(f"corridor width {self.width} too small for column_depth {self.column_depth}")
        if self.column_width + self.door_width >= self.period:
            raise ValueError("column_width + door_width must be smaller than the period")
        if self.door_height >= self.height:
            raise ValueError("door_height must be below the corridor height")
        if not self.clearance < self.camera_height < self.height - self.clearance:
            raise ValueError(f"camera_height {self.camera_height} must be within the corridor height")
        for name in ("wall_color", "floor_color", "floor_color_b", "ceiling_color", "column_color", "door_color"):
            if not all(0.0 <= c <= 1.0 for c in getattr(self, name)):
                raise ValueError(f"corridor {name} must be RGB values in [0, 1]")


class Corridor(Scene):
    family = "corridor"
    Params = CorridorParams
    closed_path = False
    symmetry_description = "translation by k * period along z"

    @property
    def length(self) -> float:
        return self.params.repeats * self.params.period

    @property
    def mapped_length(self) -> float:
        return self.params.mapped_periods * self.params.period

    def _build_geometry(self, rng: np.random.Generator) -> None:
        p = self.params
        W, H, P, L = p.width, p.height, p.period, self.length
        x0, x1, z0, z1 = -W / 2, W / 2, -L / 2, L / 2
        self._set_interior((x0, 0.0, z0), (x1, H, z1))
        nt = p.tiles_per_period
        tile = P / nt
        # Colour noise for ONE period, reused for every period (strict periodicity).
        floor_noise = [
            [
                M.jitter_color(p.floor_color if (k + j) % 2 == 0 else p.floor_color_b, rng, p.color_noise)
                for j in range(3)
            ]
            for k in range(nt)
        ]
        wall_noise = [[M.jitter_color(p.wall_color, rng, p.color_noise) for _ in range(nt)] for _ in range(2)]
        ceil_noise = [M.jitter_color(p.ceiling_color, rng, p.color_noise * 0.5) for _ in range(nt)]
        column_c = M.jitter_color(p.column_color, rng, p.color_noise)
        door_c = M.jitter_color(p.door_color, rng, p.color_noise)
        trim_c = np.array(p.wall_color) * 0.45
        lamp_c = (1.0, 0.95, 0.82)
        for i in range(p.repeats):
            zs = z0 + i * P
            for k in range(nt):
                zc = zs + (k + 0.5) * tile
                for j in range(3):
                    xc = x0 + (j + 0.5) * W / 3
                    self._add(M.quad((xc, 0.0, zc), "+y", W / 3, tile, floor_noise[k][j]))
                self._add(M.quad((0.0, H, zc), "-y", W, tile, ceil_noise[k]))
            for side, (xw, facing) in enumerate(((x0, "+x"), (x1, "-x"))):
                for (za, zb), (ya, yb), k in self._wall_cells(zs):
                    self._add(M.quad((xw, (ya + yb) / 2, (za + zb) / 2), facing, yb - ya, zb - za, wall_noise[side][k]))
            for side, xw in ((1.0, x0), (-1.0, x1)):
                xin = xw + side * p.column_depth
                # column at the period boundary
                self._add_part_box(
                    (min(xw, xin), 0.0, zs - p.column_width / 2),
                    (max(xw, xin), H, zs + p.column_width / 2),
                    column_c,
                    obstacle=True,
                )
                # skirting board and dado rail
                xs = xw + side * 0.03
                self._add(M.box((min(xw, xs), 0.0, zs), (max(xw, xs), 0.12, zs + P), trim_c))
                self._add(M.box((min(xw, xs), 1.0, zs), (max(xw, xs), 1.06, zs + P), trim_c))
                if p.doors:
                    zm = zs + P / 2
                    xd = xw + side * 0.05
                    self._add_part_box(
                        (min(xw, xd), 0.0, zm - p.door_width / 2),
                        (max(xw, xd), p.door_height, zm + p.door_width / 2),
                        door_c,
                        obstacle=True,
                    )
                    xh = xd + side * 0.05
                    self._add(
                        M.box(
                            (min(xd, xh), 1.0, zm + p.door_width / 2 - 0.2),
                            (max(xd, xh), 1.08, zm + p.door_width / 2 - 0.08),
                            (0.85, 0.8, 0.5),
                        )
                    )
            if p.lamps:
                zm = zs + P / 2
                self._add(M.box((-0.45, H - 0.06, zm - 0.15), (0.45, H, zm + 0.15), lamp_c), emissive=True)
        # identical end walls, outside the far plane of every camera
        for zw, facing in ((z0, "+z"), (z1, "-z")):
            self._add(M.quad((0.0, H / 2, zw), facing, W, H, p.wall_color))

    def _wall_cells(self, zs: float) -> list[tuple[tuple[float, float], tuple[float, float], int]]:
        """Wall rectangles ((z0, z1), (y0, y1), tile index) of the period starting at ``zs``,
        leaving out what the columns and doors cover (no overdraw: faster rendering)."""
        p = self.params
        P, nt, H = p.period, p.tiles_per_period, p.height
        zm = zs + P / 2
        cuts = {zs, zs + P, zs + p.column_width / 2, zs + P - p.column_width / 2}
        cuts |= {zs + k * P / nt for k in range(nt)}
        if p.doors:
            cuts |= {zm - p.door_width / 2, zm + p.door_width / 2}
        zc = sorted(cuts)
        ys = [0.0, p.door_height, H] if p.doors else [0.0, H]
        cells = []
        for za, zb in zip(zc[:-1], zc[1:]):
            mid = (za + zb) / 2
            if zb - za < 1e-9 or mid - zs < p.column_width / 2 or zs + P - mid < p.column_width / 2:
                continue  # behind a column
            k = min(int((mid - zs) // (P / nt)), nt - 1)
            for ya, yb in zip(ys[:-1], ys[1:]):
                if p.doors and abs(mid - zm) < p.door_width / 2 and yb <= p.door_height + 1e-9:
                    continue  # behind the door
                cells.append(((za, zb), (ya, yb), k))
        return cells

    def _add_part_box(self, lo, hi, rgb, obstacle: bool) -> None:
        self._add(M.box(lo, hi, rgb))
        if obstacle:
            self._add_obstacle(lo, hi)

    def _path(self, s: np.ndarray) -> PathPoints:
        n = len(s)
        half = self.mapped_length / 2
        pos = np.zeros((n, 3))
        pos[:, 1] = self.params.camera_height
        pos[:, 2] = half - s * self.mapped_length
        lateral = np.tile([1.0, 0.0, 0.0], (n, 1))
        return PathPoints(pos, np.zeros(n), np.zeros(n), lateral)

    def _unseen_path(self, level: float, n: int, rng: np.random.Generator) -> PathPoints:
        side = rng.choice([-1.0, 1.0], size=n)
        pos = np.zeros((n, 3))
        pos[:, 1] = self.params.camera_height
        pos[:, 2] = side * (self.mapped_length / 2 + level)
        return PathPoints(pos, np.zeros(n), np.zeros(n), np.tile([1.0, 0.0, 0.0], (n, 1)))

    def max_level(self, ood_family: str) -> float | None:
        return self.params.unseen_margin if ood_family == "unseen" else None

    def default_levels(self, ood_family: str) -> tuple[float, ...]:
        if ood_family == "unseen":
            m = self.params.unseen_margin
            return tuple(round(m * f, 6) for f in (0.0, 0.125, 0.25, 0.5, 1.0))
        return super().default_levels(ood_family)

    def _landmark_anchor(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        p = self.params
        reach = self.mapped_length / 2 + p.unseen_margin
        z = rng.uniform(-reach, reach)
        phase = (z + self.length / 2) % p.period
        if min(phase, p.period - phase) < p.column_width / 2 + 0.35:  # keep off the columns
            z += p.period / 2 - 0.6
        left = rng.uniform() < 0.5
        y = rng.uniform(0.5, 2.1)
        return np.array([-p.width / 2 if left else p.width / 2, y, z]), ("+x" if left else "-x")

    def _symmetry_transforms(self) -> np.ndarray:
        ks = [0] + [k for k in range(-self.params.repeats, self.params.repeats + 1) if k != 0]
        T = np.tile(np.eye(4), (len(ks), 1, 1))
        T[:, 2, 3] = np.array(ks) * self.params.period
        return T

    def _in_mapped_extent(self, positions: np.ndarray) -> np.ndarray:
        return np.abs(positions[:, 2]) <= self.mapped_length / 2 + 1e-6

    @property
    def mapped_extent(self) -> dict[str, Any]:
        h = self.mapped_length / 2
        return {
            "kind": "segment",
            "description": f"centre line x=0 from z={h:+.2f} to z={-h:+.2f}, looking along -z",
            "x": [0.0, 0.0],
            "z": [-h, h],
            "length_m": self.mapped_length,
        }
