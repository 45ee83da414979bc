"""``poses.txt``: one line per frame, ``image x y z qw qx qy qz``.

``x y z`` is the camera centre in the world and ``qw qx qy qz`` the w-first unit quaternion of
the camera-to-world rotation, i.e. the pose ``world_from_cam`` (OpenGL camera axes, world y
up). Lines starting with ``#`` and blank lines are ignored. This is the line format the
``reloc`` package reads.

Image names are paths relative to the directory that holds the images (the pose file's own
directory unless the reader is told another ``root``); absolute names, ``..`` and names that
resolve outside the root are refused by both the writer and the reader. The file is UTF-8
without a byte-order mark and is written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .geometry import quat_wxyz_from_rotation, rotation_from_quat_wxyz
from .safe_io import atomic_write_text, read_text, resolve_inside

__all__ = ["write_pose_file", "read_pose_file"]


def write_pose_file(
    path: str | os.PathLike, names: Sequence[str], world_from_cam: np.ndarray, header: str | None = None
) -> Path:
    """Write ``names`` (N,) and poses ``world_from_cam`` (N, 4, 4) to ``path`` (atomically); returns
    the path. Names must be relative to the pose file's directory."""
    T = np.asarray(world_from_cam, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {T.shape}")
    if len(names) != len(T):
        raise ValueError(f"got {len(names)} names for {len(T)} poses")
    path = Path(path)
    for name in names:
        if not isinstance(name, str) or not name or any(ch.isspace() for ch in name):
            raise ValueError(f"image names must be non-empty without whitespace, got {name!r}")
        resolve_inside(path.parent, name, source=f"{path}")
    q = quat_wxyz_from_rotation(T[:, :3, :3]) if len(T) else np.zeros((0, 4))
    lines = []
    if header:
        lines += [f"# {h}" for h in header.splitlines()]
    lines.append("# image x y z qw qx qy qz  (world_from_cam: camera centre, w-first quaternion cam->world)")
    for name, t, qq in zip(names, T[:, :3, 3], q):
        lines.append(f"{name} " + " ".join(f"{v:.9f}" for v in (*t, *qq)))
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def read_pose_file(path: str | os.PathLike, root: str | os.PathLike | None = None) -> tuple[list[str], np.ndarray]:
    """Read a pose file: image names (N,) and ``world_from_cam`` (N, 4, 4) float64.

    Every name must resolve inside ``root`` (default: the pose file's directory); others raise
    ``ValueError`` naming the file, line and entry. So do a byte-order mark, non-UTF-8 bytes and
    malformed lines.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pose file not found: {path}")
    root = path.parent if root is None else Path(root)
    names: list[str] = []
    rows: list[list[float]] = []
    for lineno, line in enumerate(read_text(path).split("\n"), 1):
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
        resolve_inside(root, parts[0], source=f"{path}:{lineno}")
        names.append(parts[0])
        rows.append(vals)
    arr = np.array(rows, dtype=float).reshape(-1, 7)
    T = np.tile(np.eye(4), (len(arr), 1, 1))
    if len(arr):
        T[:, :3, :3] = rotation_from_quat_wxyz(arr[:, 3:])
        T[:, :3, 3] = arr[:, :3]
    return names, T
