"""Frustum culling of contiguous face runs (pure NumPy), for the lean renderer.

A merged scene mesh is split into *runs*: consecutive faces in their original order, at most
``run_faces`` each, with an axis-aligned bounding box. Per view, a run is drawn unless its box
lies entirely outside one plane of the view frustum (a conservative test: a run with any part
inside the frustum is always drawn). Runs keep the original face order and a skipped run has
no fragment in the view, so culling never changes a pixel: with a depth test that keeps the
first of equal depths, every pixel is decided by the same fragments in the same order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FaceRuns", "face_runs", "box_corners", "visible_boxes", "visible_runs", "merge_ranges"]

# Box corners as (8, 3) selectors: corner k takes hi on axis a where bit a of k is set.
_CORNER_BITS = ((np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1).astype(bool)


class FaceRuns:
    """Runs of consecutive faces: ``first`` (R,) and ``count`` (R,) in faces, boxes ``lo``/``hi`` (R, 3)."""

    __slots__ = ("first", "count", "lo", "hi")

    def __init__(self, first: np.ndarray, count: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        self.first, self.count, self.lo, self.hi = first, count, lo, hi

    def __len__(self) -> int:
        return len(self.first)


def face_runs(triangles: np.ndarray, run_faces: int) -> FaceRuns:
    """Split ``triangles`` (F, 3, 3) (world corners of each face) into runs of <= ``run_faces`` faces."""
    tri = np.asarray(triangles, dtype=float)
    if tri.ndim != 3 or tri.shape[1:] != (3, 3):
        raise ValueError(f"triangles must have shape (F, 3, 3), got {tri.shape}")
    if isinstance(run_faces, bool) or int(run_faces) != run_faces or int(run_faces) < 1:
        raise ValueError(f"run_faces must be a positive integer, got {run_faces!r}")
    n, run_faces = len(tri), int(run_faces)
    first = np.arange(0, n, run_faces, dtype=np.int64)
    count = np.minimum(run_faces, n - first)
    if n == 0:
        return FaceRuns(first, count, np.zeros((0, 3)), np.zeros((0, 3)))
    face_lo, face_hi = tri.min(axis=1), tri.max(axis=1)  # (F, 3)
    lo = np.minimum.reduceat(face_lo, first, axis=0)
    hi = np.maximum.reduceat(face_hi, first, axis=0)
    return FaceRuns(first, count, lo, hi)


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Homogeneous corners (R * 8, 4) of boxes ``lo``/``hi`` (R, 3), 8 consecutive rows per box."""
    lo, hi = np.asarray(lo, dtype=float).reshape(-1, 3), np.asarray(hi, dtype=float).reshape(-1, 3)
    if lo.shape != hi.shape:
        raise ValueError(f"lo and hi must have the same shape (R, 3), got {lo.shape} and {hi.shape}")
    corners = np.where(_CORNER_BITS[None], hi[:, None, :], lo[:, None, :]).reshape(-1, 3)
    return np.concatenate([corners, np.ones((len(corners), 1))], axis=1)


def visible_boxes(clip_from_world: np.ndarray, corners: np.ndarray, margin: float = 1e-3) -> np.ndarray:
    """:func:`visible_runs` on precomputed :func:`box_corners` (R * 8, 4): bool (..., R)."""
    M = np.asarray(clip_from_world, dtype=float)
    if M.shape[-2:] != (4, 4):
        raise ValueError(f"clip_from_world must have shape (..., 4, 4), got {M.shape}")
    clip = corners @ np.swapaxes(M, -1, -2)  # (..., R*8, 4)
    clip = clip.reshape(M.shape[:-2] + (len(corners) // 8, 8, 4))
    w = clip[..., 3:]
    w = w + margin * np.abs(w) + margin
    xyz = clip[..., :3]
    outside = np.concatenate([xyz < -w, xyz > w], axis=-1)  # (..., R, 8, 6)
    return ~outside.all(axis=-2).any(axis=-1)


def visible_runs(clip_from_world: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float = 1e-3) -> np.ndarray:
    """Which boxes ``lo``/``hi`` (R, 3) may reach the view volume of ``clip_from_world`` (..., 4, 4): bool (..., R).

    A box is rejected only when all 8 corners lie outside the same clip plane
    (``x < -w``, ``x > w``, ... ``z > w``, with ``w`` widened by ``margin`` relative and
    absolute), so the test never drops a box that has a point inside the frustum.
    """
    return visible_boxes(clip_from_world, box_corners(lo, hi), margin)


def merge_ranges(first: np.ndarray, count: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kept ranges ``first``/``count`` (R,) with touching neighbours merged, in order: (first', count')."""
    first, count, keep = np.asarray(first), np.asarray(count), np.asarray(keep, dtype=bool)
    f, c = first[keep], count[keep]
    if len(f) == 0:
        return f.astype(np.int64), c.astype(np.int64)
    starts = np.ones(len(f), dtype=bool)
    starts[1:] = f[1:] != f[:-1] + c[:-1]
    idx = np.flatnonzero(starts)
    end = np.add.reduceat(c, idx)
    return f[idx].astype(np.int64), end.astype(np.int64)
