"""Distance of query camera poses to a mapped (training) trajectory."""

from __future__ import annotations

import numpy as np

from .geometry import rotation_angle_rad

__all__ = ["distance_to_trajectory", "ANGLE_RADIUS_M"]

ANGLE_RADIUS_M = 0.25
"""Mapped poses within ``dist_m + ANGLE_RADIUS_M`` of a query compete for its angular distance."""

_CHUNK = 1024


def distance_to_trajectory(
    world_from_cam: np.ndarray, mapped: np.ndarray, angle_radius_m: float = ANGLE_RADIUS_M
) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational distance of query poses to a set of mapped poses.

    Args:
        world_from_cam: query poses (N, 4, 4) (or one pose (4, 4)).
        mapped: mapped-trajectory poses (M, 4, 4), M ≥ 1.
        angle_radius_m: see below.

    Returns:
        ``dist_m`` (N,): metres from each query camera centre to the nearest mapped centre;
        ``dist_deg`` (N,): the smallest geodesic rotation angle (degrees) between the query
        and the mapped poses whose centres lie within ``dist_m + angle_radius_m`` of it.
        Both are 0 for a query on the trajectory.
    """
    q = np.asarray(world_from_cam, dtype=float)
    if q.shape == (4, 4):
        q = q[None]
    m = np.asarray(mapped, dtype=float)
    if q.ndim != 3 or q.shape[1:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {q.shape}")
    if m.ndim != 3 or m.shape[1:] != (4, 4) or m.shape[0] == 0:
        raise ValueError(f"mapped must have shape (M, 4, 4) with M >= 1, got {m.shape}")
    if angle_radius_m < 0:
        raise ValueError(f"angle_radius_m must be >= 0, got {angle_radius_m}")
    mc = m[:, :3, 3]
    mR = m[:, :3, :3]
    dist_m = np.empty(len(q))
    dist_deg = np.empty(len(q))
    for start in range(0, len(q), _CHUNK):
        qc = q[start : start + _CHUNK, :3, 3]
        qR = q[start : start + _CHUNK, :3, :3]
        d = np.sqrt(np.maximum(((qc[:, None, :] - mc[None, :, :]) ** 2).sum(-1), 0.0))  # (n, M)
        dmin = d.min(axis=1)
        qi, mi = np.nonzero(d <= dmin[:, None] + angle_radius_m)  # the mapped poses competing for the angle
        ang = np.full(len(qc), np.inf)
        np.minimum.at(ang, qi, rotation_angle_rad(qR[qi], mR[mi]))
        dist_m[start : start + len(qc)] = dmin
        dist_deg[start : start + len(qc)] = np.rad2deg(ang)
    return dist_m, dist_deg
