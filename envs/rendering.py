"""``rgb_array`` frames of CVAEReloc: the camera view beside a top-down map (OpenCV drawing, fast).

The map shows the scene outline (grey), the mapped trajectory (green), the true camera (white
arrow) and the pose samples (dots with heading ticks) coloured cyan -> magenta by their
log-likelihood rank (cyan = most likely).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["compose_frame", "PANEL"]

PANEL = 256


def _world_to_px(xz: np.ndarray, bounds, size: int, pad: int = 12) -> np.ndarray:
    (x0, x1), (z0, z1) = bounds
    scale = (size - 2 * pad) / max(x1 - x0, z1 - z0, 1e-6)
    cx, cz = 0.5 * (x0 + x1), 0.5 * (z0 + z1)
    u = size / 2 + (xz[..., 0] - cx) * scale
    v = size / 2 + (xz[..., 1] - cz) * scale
    return np.stack([u, v], -1)


def _heading_xz(world_from_cam: np.ndarray) -> np.ndarray:
    d = world_from_cam[..., :3, :3] @ np.array([0.0, 0.0, -1.0])
    return d[..., [0, 2]]


def top_down_map(scene, last: dict, mapped: np.ndarray, size: int = PANEL) -> np.ndarray:
    img = np.full((size, size, 3), 24, np.uint8)
    # frame the mapped region (not the whole geometry, which may extend far beyond it), the camera
    # and the samples, with a margin
    T_true = last["info"]["world_from_cam"]
    pts_xz = np.concatenate([mapped[:, [0, 2], 3], T_true[None, [0, 2], 3]])
    (sx0, sx1), (sz0, sz1) = scene.bounds
    lo = np.maximum(pts_xz.min(0) - 2.0, [sx0 - 0.5, sz0 - 0.5])
    hi = np.minimum(pts_xz.max(0) + 2.0, [sx1 + 0.5, sz1 + 0.5])
    bounds = ((lo[0], hi[0]), (lo[1], hi[1]))
    for line in scene.top_down_outline():
        pts = _world_to_px(np.asarray(line), bounds, size).round().astype(np.int32)
        cv2.polylines(img, [pts], False, (110, 110, 110), 1, cv2.LINE_AA)
    traj = _world_to_px(mapped[:, [0, 2], 3], bounds, size).round().astype(np.int32)
    cv2.polylines(img, [traj], False, (60, 200, 60), 2, cv2.LINE_AA)
    samples = last["samples"]
    ll = np.asarray(last["log_lik"], dtype=float)
    rank = np.argsort(np.argsort(-ll)) / max(len(ll) - 1, 1)  # 0 = most likely
    pts = _world_to_px(samples[:, [0, 2], 3], bounds, size)
    heads = _heading_xz(samples)
    for p, h, r in zip(pts, heads, rank):
        colour = (int(255 * r), int(255 * (1 - r)), 255)  # RGB: cyan (0,255,255) -> magenta (255,0,255)
        c = tuple(int(v) for v in p.round())
        cv2.circle(img, c, 3, colour, -1, cv2.LINE_AA)
        tip = tuple(int(v) for v in (p + 7 * h / max(np.linalg.norm(h), 1e-6)).round())
        cv2.line(img, c, tip, colour, 1, cv2.LINE_AA)
    T = last["info"]["world_from_cam"]
    p = _world_to_px(T[[0, 2], 3], bounds, size)
    h = _heading_xz(T)
    tip = p + 14 * h / max(np.linalg.norm(h), 1e-6)
    cv2.arrowedLine(
        img,
        tuple(int(v) for v in p.round()),
        tuple(int(v) for v in tip.round()),
        (255, 255, 255),
        2,
        cv2.LINE_AA,
        tipLength=0.4,
    )
    return img


def compose_frame(scene, last: dict, mapped: np.ndarray, size: int = PANEL) -> np.ndarray:
    """(size, 2 size, 3) uint8: camera view | top-down map, with the uncertainty and errors written."""
    view = cv2.resize(last["image"], (size, size), interpolation=cv2.INTER_NEAREST)
    frame = np.concatenate([view, top_down_map(scene, last, mapped, size)], axis=1)
    info = last["info"]
    text = [
        f"U {info['uncertainty']:.1f}  d_map {info['distance_to_map_m']:.2f}m/{info['distance_to_map_deg']:.0f}deg",
        f"err {info['t_err_m']:.2f}m {info['r_err_deg']:.0f}deg  best {info['closest_t_err_m']:.2f}m",
    ]
    for i, t in enumerate(text):
        cv2.putText(
            frame, t, (size + 6, size - 22 + 14 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA
        )
    return frame
