"""Small trimesh builders for procedural scenes: coloured boxes, quads, spheres, posters.

Colours are RGB floats in [0, 1] as they should appear (sRGB-like); they are stored linearised
(``c ** 2.2``) because pyrender shades in linear space and gamma-encodes its output. Every
builder returns a ``trimesh.Trimesh`` with per-face colours, ready for :func:`merge`.
"""

from __future__ import annotations

import colorsys

import numpy as np
import trimesh

__all__ = [
    "box",
    "quad",
    "quads",
    "sphere",
    "poster",
    "merge",
    "transformed",
    "jitter_color",
    "distinct_colors",
    "AXIS_NORMALS",
]

AXIS_NORMALS = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


GAMMA = 2.2


def _rgba(rgb) -> np.ndarray:
    c = np.clip(np.asarray(rgb, dtype=float).reshape(3), 0.0, 1.0) ** GAMMA
    return np.append(np.round(c * 255.0), 255).astype(np.uint8)


def _colour(mesh: trimesh.Trimesh, rgb) -> trimesh.Trimesh:
    mesh.visual.face_colors = np.tile(_rgba(rgb), (len(mesh.faces), 1))
    return mesh


def box(lo, hi, rgb) -> trimesh.Trimesh:
    """Axis-aligned box between corners ``lo`` (3,) and ``hi`` (3,), one colour."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if np.any(hi <= lo):
        raise ValueError(f"box needs hi > lo on every axis, got lo={lo}, hi={hi}")
    T = np.eye(4)
    T[:3, 3] = (lo + hi) / 2.0
    return _colour(trimesh.creation.box(extents=hi - lo, transform=T), rgb)


def quad(centre, normal: str, size_u: float, size_v: float, rgb) -> trimesh.Trimesh:
    """Axis-aligned one-sided rectangle (2 triangles) facing ``normal`` ('+x', '-y', ...).

    ``size_u``/``size_v`` are its extents along the two other axes in x, y, z order.
    """
    if normal not in AXIS_NORMALS:
        raise ValueError(f"normal must be one of {sorted(AXIS_NORMALS)}, got {normal!r}")
    axis = "xyz".index(normal[1])
    sign = 1.0 if normal[0] == "+" else -1.0
    u_ax, v_ax = [a for a in range(3) if a != axis]
    c = np.asarray(centre, dtype=float)
    corners = []
    for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        p = c.copy()
        p[u_ax] += du * size_u / 2.0
        p[v_ax] += dv * size_v / 2.0
        corners.append(p)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    mesh = trimesh.Trimesh(np.array(corners), faces, process=False)
    n = np.zeros(3)
    n[axis] = sign
    if np.dot(mesh.face_normals[0], n) < 0:
        mesh.faces = mesh.faces[:, ::-1]
    return _colour(mesh, rgb)


def quads(centres, normal: str, size_u: float, size_v: float, colors) -> trimesh.Trimesh:
    """Many equal axis-aligned rectangles facing ``normal`` as ONE mesh (vectorised :func:`quad`).

    ``centres`` (N, 3), ``colors`` (N, 3) RGB in [0, 1] (or one (3,) colour for all).
    """
    if normal not in AXIS_NORMALS:
        raise ValueError(f"normal must be one of {sorted(AXIS_NORMALS)}, got {normal!r}")
    c = np.asarray(centres, dtype=float).reshape(-1, 3)
    n = len(c)
    if n == 0:
        raise ValueError("quads needs at least one centre")
    cols = np.asarray(colors, dtype=float)
    cols = np.broadcast_to(cols, (n, 3)) if cols.shape == (3,) else cols.reshape(n, 3)
    axis = "xyz".index(normal[1])
    u_ax, v_ax = [a for a in range(3) if a != axis]
    offs = np.zeros((4, 3))
    for k, (du, dv) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        offs[k, u_ax] = du * size_u / 2.0
        offs[k, v_ax] = dv * size_v / 2.0
    verts = (c[:, None, :] + offs[None]).reshape(-1, 3)
    winding = np.array([[0, 1, 2], [0, 2, 3]])
    n_sign = 1.0 if normal[0] == "+" else -1.0
    if np.cross(offs[1] - offs[0], offs[2] - offs[0])[axis] * n_sign < 0:  # counter-clockwise seen from the front
        winding = winding[:, ::-1]
    faces = (np.arange(n)[:, None, None] * 4 + winding[None]).reshape(-1, 3)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    lin = np.clip(cols, 0, 1) ** GAMMA
    rgba = np.concatenate([np.round(lin * 255), np.full((n, 1), 255)], axis=1).astype(np.uint8)
    mesh.visual.face_colors = np.repeat(rgba, 2, axis=0)
    return mesh


def sphere(centre, radius: float, rgb, subdivisions: int = 2) -> trimesh.Trimesh:
    """Icosphere of ``radius`` at ``centre`` (3,)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_translation(np.asarray(centre, dtype=float))
    return _colour(m, rgb)


def poster(
    centre, normal: str, width: float, height: float, rgb_a, rgb_b, rng: np.random.Generator, thickness: float = 0.02
) -> list[trimesh.Trimesh]:
    """An asymmetric poster: a panel of colour ``rgb_a`` with an off-centre patch and a stripe of ``rgb_b``.

    ``normal`` is the axis the poster faces; the panel's back lies at ``centre``.
    ``width`` spans the first free axis, ``height`` the second (x, y, z order).
    """
    axis = "xyz".index(normal[1])
    sign = 1.0 if normal[0] == "+" else -1.0
    u_ax, v_ax = [a for a in range(3) if a != axis]
    c = np.asarray(centre, dtype=float)

    def slab(cu, cv, su, sv, depth, rgb):
        lo, hi = c.copy(), c.copy()
        lo[u_ax], hi[u_ax] = c[u_ax] + cu - su / 2, c[u_ax] + cu + su / 2
        lo[v_ax], hi[v_ax] = c[v_ax] + cv - sv / 2, c[v_ax] + cv + sv / 2
        a, b = c[axis], c[axis] + sign * depth
        lo[axis], hi[axis] = min(a, b), max(a, b)
        return box(lo, hi, rgb)

    # Off-centre patch in one quadrant (picked by rng) and a stripe: no mirror/rotation symmetry.
    qu, qv = rng.choice([-1.0, 1.0], size=2)
    parts = [
        slab(0.0, 0.0, width, height, thickness, rgb_a),
        slab(qu * width * 0.22, qv * height * 0.2, width * 0.35, height * 0.4, thickness * 1.6, rgb_b),
        slab(-qu * width * 0.1, -qv * height * 0.3, width * 0.6, height * 0.1, thickness * 1.6, rgb_b),
    ]
    return parts


def merge(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    """Concatenate meshes (keeping face colours) into one; ``None`` for an empty list."""
    if not meshes:
        return None
    if len(meshes) == 1:
        return meshes[0].copy()
    return trimesh.util.concatenate(meshes)


def transformed(mesh: trimesh.Trimesh, transform: np.ndarray) -> trimesh.Trimesh:
    """A transformed copy of ``mesh`` (transform (4, 4))."""
    out = mesh.copy()
    out.apply_transform(np.asarray(transform, dtype=float))
    return out


def jitter_color(rgb, rng: np.random.Generator, amount: float) -> np.ndarray:
    """``rgb`` (3,) plus a shared brightness offset and a small per-channel offset, clipped to [0, 1]."""
    rgb = np.asarray(rgb, dtype=float)
    if amount <= 0:
        return rgb.copy()
    shift = rng.normal(0.0, amount) + rng.normal(0.0, amount * 0.3, size=3)
    return np.clip(rgb + shift, 0.0, 1.0)


def distinct_colors(n: int, rng: np.random.Generator, saturation: float = 0.85, value: float = 0.95) -> np.ndarray:
    """``n`` saturated colours (n, 3) with evenly spaced hues from a random starting hue."""
    h0 = rng.uniform()
    hues = (h0 + np.arange(n) / max(n, 1)) % 1.0
    rng.shuffle(hues)
    return np.array([colorsys.hsv_to_rgb(h, saturation, value) for h in hues]).reshape(n, 3)
