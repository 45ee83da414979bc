"""``hall``: a large hall with a repetitive ceiling grid, the camera looking up at the ceiling.

Two-dimensional translational ambiguity (like a ceiling-camera dataset). Ceiling beams run
along x and z every ``period``/``period_z``; each cell has tiles with periodic colour noise
and an emissive lamp placed off-centre (so the cell pattern has no rotational symmetry:
only the grid shifts remain). The floor tiles share the same period. The mapped trajectory
is a lawn-mower of ``rows`` straight passes along x (alternating direction), ``row_spacing``
apart, with the camera pitched up by ``camera_pitch_deg``. The hall extends beyond the far
plane from every mapped or unseen camera, so its walls are never visible.
Lights come from below (``lights_from_below``) so that the ceiling is lit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import meshes as M
from .params import SceneParams, param
from .scene import Scene
from .trajectory import PathPoints

__all__ = ["HallParams", "Hall"]


@dataclass(frozen=True)
class HallParams(SceneParams):
    width: float = param(36.0, "inner size along x (m)")
    length: float = param(26.0, "inner size along z (m)")
    height: float = param(4.0, "ceiling height (m)")
    camera_height: float = param(1.2, "nominal camera height above the floor (m)")
    camera_pitch_deg: float = param(90.0, "nominal camera pitch (90 = looking straight up)")
    period: float = param(1.2, "ceiling grid period along x (m)")
    period_z: float = param(1.2, "ceiling grid period along z (m)")
    rows: int = param(3, "passes of the lawn-mower trajectory")
    row_length: float = param(8.4, "length of each pass along x (m)")
    row_spacing: float = param(
        2.4, "distance between passes along z (m); a multiple of period_z keeps passes equivalent"
    )
    unseen_margin: float = param(4.0, "distance beyond the pass ends kept unseen-but-identical (m)")
    tiles_per_cell: int = param(2, "ceiling/floor tiles per grid cell and axis")
    beam_width: float = param(0.12, "beam width (m)")
    beam_depth: float = param(0.2, "how far beams hang below the ceiling (m)")
    lamps: bool = param(True, "an emissive off-centre lamp in every cell")
    ceiling_color: tuple[float, float, float] = param((0.66, 0.66, 0.62), "ceiling tile RGB")
    beam_color: tuple[float, float, float] = param((0.30, 0.28, 0.32), "beam RGB")
    floor_color: tuple[float, float, float] = param((0.40, 0.40, 0.42), "floor RGB")
    wall_color: tuple[float, float, float] = param((0.6, 0.6, 0.6), "wall RGB (beyond the far plane)")
    zfar: float = param(9.0, "far clipping plane (m); must not reach the walls")

    PRESETS = {
        "default": {},
        "small": {"width": 26.0, "length": 20.0, "rows": 2, "row_length": 6.0, "unseen_margin": 2.0, "zfar": 7.0},
        "fine-grid": {"period": 0.8, "period_z": 0.8, "row_spacing": 2.4},
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in (
            "width",
            "length",
            "height",
            "period",
            "period_z",
            "row_length",
            "row_spacing",
            "beam_width",
            "beam_depth",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"hall {name} must be > 0, got {getattr(self, name)}")
        if self.rows < 1:
            raise ValueError(f"hall rows must be >= 1, got {self.rows}")
        if self.tiles_per_cell < 1:
            raise ValueError(f"hall tiles_per_cell must be >= 1, got {self.tiles_per_cell}")
        if self.unseen_margin < 0:
            raise ValueError(f"hall unseen_margin must be >= 0, got {self.unseen_margin}")
        if not 0.0 < self.camera_pitch_deg <= 90.0:
            raise ValueError(f"hall camera_pitch_deg must be in (0, 90], got {self.camera_pitch_deg}")
        if self.beam_width >= min(self.period, self.period_z) / 2:
            raise ValueError("hall beam_width must be below half the grid period")
        need_x = self.row_length / 2 + self.unseen_margin + self.zfar
        if self.width / 2 < need_x:
            raise ValueError(
                f"hall width {self.width} too small: need >= 2*(row_length/2 + unseen_margin + zfar) = {2 * need_x:.1f}"
            )
        need_z = (self.rows - 1) / 2 * self.row_spacing + self.row_spacing / 2 + self.zfar
        if self.length / 2 < need_z:
            raise ValueError(f"hall length {self.length} too small: need >= {2 * need_z:.1f} for these rows and zfar")
        if not self.clearance < self.camera_height < self.height - self.beam_depth - self.clearance:
            raise ValueError(f"camera_height {self.camera_height} must be between the floor and the beams")
        for name in ("ceiling_color", "beam_color", "floor_color", "wall_color"):
            if not all(0.0 <= c <= 1.0 for c in getattr(self, name)):
                raise ValueError(f"hall {name} must be RGB values in [0, 1]")


class Hall(Scene):
    family = "hall"
    Params = HallParams
    closed_path = False
    lights_from_below = True
    light_gain = 0.45
    symmetry_description = "grid shifts by (i * period, j * period_z) in x/z"

    def _row_z(self) -> np.ndarray:
        p = self.params
        return (np.arange(p.rows) - (p.rows - 1) / 2) * p.row_spacing

    def _build_geometry(self, rng: np.random.Generator) -> None:
        p = self.params
        W, D, H = p.width, p.length, p.height
        self._set_interior((-W / 2, 0.0, -D / 2), (W / 2, H - p.beam_depth, D / 2))
        px, pz, nt = p.period, p.period_z, p.tiles_per_cell
        ceil_noise = [[M.jitter_color(p.ceiling_color, rng, p.color_noise) for _ in range(nt)] for _ in range(nt)]
        floor_noise = [[M.jitter_color(p.floor_color, rng, p.color_noise) for _ in range(nt)] for _ in range(nt)]
        # Cells are [(i - 1/2) px, (i + 1/2) px] x [...]: beams at half-integer multiples, so the
        # mapped passes (z = multiples of row_spacing) run under cell centres.
        ix = np.arange(math.floor(-W / 2 / px - 0.5), math.ceil(W / 2 / px + 0.5) + 1)
        iz = np.arange(math.floor(-D / 2 / pz - 0.5), math.ceil(D / 2 / pz + 0.5) + 1)
        lamp_off = np.array([0.22 * px, 0.14 * pz])
        lamp_half = np.array([0.22 * px, 0.07 * pz])
        tile_c, tile_ab, lamp_boxes = [], [], []
        for i in ix:
            for j in iz:
                cx, cz = i * px, j * pz
                for a in range(nt):
                    for b in range(nt):
                        tx = cx - px / 2 + (a + 0.5) * px / nt
                        tz = cz - pz / 2 + (b + 0.5) * pz / nt
                        if abs(tx) <= W / 2 + px and abs(tz) <= D / 2 + pz:
                            tile_c.append((tx, tz))
                            tile_ab.append((a, b))
                if p.lamps:
                    lx, lz = cx + lamp_off[0], cz + lamp_off[1]
                    lamp_boxes.append(
                        M.box(
                            (lx - lamp_half[0], H - 0.05, lz - lamp_half[1]),
                            (lx + lamp_half[0], H, lz + lamp_half[1]),
                            (1.0, 0.96, 0.85),
                        )
                    )
        tc = np.array(tile_c)
        ceil_cols = np.array([ceil_noise[a][b] for a, b in tile_ab])
        floor_cols = np.array([floor_noise[a][b] for a, b in tile_ab])
        self._add(M.quads(np.c_[tc[:, 0], np.full(len(tc), H), tc[:, 1]], "-y", px / nt, pz / nt, ceil_cols))
        self._add(M.quads(np.c_[tc[:, 0], np.zeros(len(tc)), tc[:, 1]], "+y", px / nt, pz / nt, floor_cols))
        if lamp_boxes:
            self._add(lamp_boxes, emissive=True)
        x_extent = (ix[0] * px - px, ix[-1] * px + px)
        z_extent = (iz[0] * pz - pz, iz[-1] * pz + pz)
        for i in ix:
            xb = (i + 0.5) * px
            self._add(
                M.box(
                    (xb - p.beam_width / 2, H - p.beam_depth, z_extent[0]),
                    (xb + p.beam_width / 2, H, z_extent[1]),
                    p.beam_color,
                )
            )
        for j in iz:
            zb = (j + 0.5) * pz
            self._add(
                M.box(
                    (x_extent[0], H - p.beam_depth * 0.6, zb - p.beam_width / 2),
                    (x_extent[1], H, zb + p.beam_width / 2),
                    np.array(p.beam_color) * 0.8,
                )
            )
        for centre, facing, su, sv in (
            ((0.0, H / 2, -D / 2), "+z", W, H),
            ((0.0, H / 2, D / 2), "-z", W, H),
            ((-W / 2, H / 2, 0.0), "+x", H, D),
            ((W / 2, H / 2, 0.0), "-x", H, D),
        ):
            self._add(M.quad(centre, facing, su, sv, p.wall_color))

    # ------------------------------------------------------------------ trajectory
    def _pass(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = self.params.rows
        t = s * rows
        j = np.minimum(np.floor(t).astype(int), rows - 1)
        return j, t - j

    def _path(self, s: np.ndarray) -> PathPoints:
        p = self.params
        n = len(s)
        j, t = self._pass(s)
        forward = j % 2 == 0
        x = np.where(forward, -p.row_length / 2 + t * p.row_length, p.row_length / 2 - t * p.row_length)
        pos = np.stack([x, np.full(n, p.camera_height), self._row_z()[j]], axis=1)
        yaw = np.where(forward, -np.pi / 2, np.pi / 2)  # heading +x / -x
        pitch = np.full(n, math.radians(p.camera_pitch_deg))
        return PathPoints(pos, yaw, pitch, np.tile([0.0, 0.0, 1.0], (n, 1)))

    def _unseen_path(self, level: float, n: int, rng: np.random.Generator) -> PathPoints:
        p = self.params
        j = rng.integers(p.rows, size=n)
        side = rng.choice([-1.0, 1.0], size=n)
        pos = np.stack([side * (p.row_length / 2 + level), np.full(n, p.camera_height), self._row_z()[j]], axis=1)
        yaw = np.where(j % 2 == 0, -np.pi / 2, np.pi / 2)
        pitch = np.full(n, math.radians(p.camera_pitch_deg))
        return PathPoints(pos, yaw, pitch, np.tile([0.0, 0.0, 1.0], (n, 1)))

    def max_level(self, ood_family: str) -> float | None:
        return self.params.unseen_margin if ood_family == "unseen" else None

    def default_levels(self, ood_family: str) -> tuple[float, ...]:
        if ood_family == "unseen":
            m = self.params.unseen_margin
            return tuple(round(m * f, 6) for f in (0.0, 0.25, 0.5, 0.75, 1.0))
        if ood_family == "lateral":
            r = self.params.row_spacing / 2 * 0.85
            return tuple(round(r * f, 6) for f in (0.0, 0.25, 0.5, 0.75, 1.0))
        return super().default_levels(ood_family)

    def _landmark_anchor(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        p = self.params
        zr = self._row_z()
        x = rng.uniform(-p.row_length / 2 - p.unseen_margin, p.row_length / 2 + p.unseen_margin)
        z = rng.uniform(zr[0] - p.row_spacing / 2, zr[-1] + p.row_spacing / 2)
        # snap into a cell, away from the beams
        x = round(x / p.period) * p.period + rng.uniform(-0.2, 0.2) * p.period
        z = round(z / p.period_z) * p.period_z + rng.uniform(-0.2, 0.2) * p.period_z
        return np.array([x, p.height, z]), "-y"

    def _symmetry_transforms(self) -> np.ndarray:
        p = self.params
        ni = int(math.ceil(p.row_length / p.period)) + 1
        span = (p.rows - 1) * p.row_spacing
        nj = int(math.ceil(span / p.period_z)) + 1
        shifts = [(0, 0)] + [(i, j) for i in range(-ni, ni + 1) for j in range(-nj, nj + 1) if (i, j) != (0, 0)]
        T = np.tile(np.eye(4), (len(shifts), 1, 1))
        T[:, 0, 3] = [i * p.period for i, _ in shifts]
        T[:, 2, 3] = [j * p.period_z for _, j in shifts]
        return T

    def _in_mapped_extent(self, positions: np.ndarray) -> np.ndarray:
        p = self.params
        zr = self._row_z()
        eps = 1e-6
        return (
            (np.abs(positions[:, 0]) <= p.row_length / 2 + eps)
            & (positions[:, 2] >= zr[0] - eps)
            & (positions[:, 2] <= zr[-1] + eps)
        )

    @property
    def mapped_extent(self) -> dict[str, Any]:
        p = self.params
        zr = self._row_z()
        return {
            "kind": "lawnmower",
            "description": f"{p.rows} passes along x of {p.row_length:.2f} m, {p.row_spacing:.2f} m apart, "
            f"camera pitched {p.camera_pitch_deg:.0f} deg up",
            "x": [-p.row_length / 2, p.row_length / 2],
            "z": [float(zr[0]), float(zr[-1])],
            "length_m": p.rows * p.row_length,
        }
