"""``poses.txt``: one line per frame, ``image x y z qw qx qy qz``.

``x y z`` is the camera centre in the world and ``qw qx qy qz`` the w-first unit quaternion of
the camera-to-world rotation, i.e. the pose ``world_from_cam`` (OpenGL camera axes, world y
up). Lines starting with ``#`` and blank lines are ignored. This is the line format the
``reloc`` package reads.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .geometry import quat_wxyz_from_rotation, rotation_from_quat_wxyz

__all__ = ["write_pose_file", "read_pose_file"]


def write_pose_file(
    path: str | os.PathLike, names: Sequence[str], world_from_cam: np.ndarray, header: str | None = None
) -> Path:
    """Write ``names`` (N,) and poses ``world_from_cam`` (N, 4, 4) to ``path``; returns the path."""
    T = np.asarray(world_from_cam, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {T.shape}")
    if len(names) != len(T):
        raise ValueError(f"got {len(names)} names for {len(T)} poses")
    for name in names:
        if not name or any(ch.isspace() for ch in name):
            raise ValueError(f"image names must be non-empty without whitespace, got {name!r}")
    q = quat_wxyz_from_rotation(T[:, :3, :3]) if len(T) else np.zeros((0, 4))
    path = Path(path)
    lines = []
    if header:
        lines += [f"# {h}" for h in header.splitlines()]
    lines.append("# image x y z qw qx qy qz  (world_from_cam: camera centre, w-first quaternion cam->world)")
    for name, t, qq in zip(names, T[:, :3, 3], q):
        lines.append(f"{name} " + " ".join(f"{v:.9f}" for v in (*t, *qq)))
    path.write_text("\n".join(lines) + "\n")
    return path


def read_pose_file(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """Read a pose file: image names (N,) and ``world_from_cam`` (N, 4, 4) float64."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pose file not found: {path}")
    names: list[str] = []
    rows: list[list[float]] = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise ValueError(f"{path}:{lineno}: expected 'image x y z qw qx qy qz', got {len(parts)} fields")
        try:
            vals = [float(v) for v in parts[1:]]
        except ValueError as exc:
            raise ValueError(f"{path}:{lineno}: non-numeric pose value ({exc})") from None
        if not np.all(np.isfinite(vals)) or np.linalg.norm(vals[3:]) < 1e-12:
            raise ValueError(f"{path}:{lineno}: pose must be finite with a non-zero quaternion")
        names.append(parts[0])
        rows.append(vals)
    arr = np.array(rows, dtype=float).reshape(-1, 7)
    T = np.tile(np.eye(4), (len(arr), 1, 1))
    if len(arr):
        T[:, :3, :3] = rotation_from_quat_wxyz(arr[:, 3:])
        T[:, :3, 3] = arr[:, :3]
    return names, T
