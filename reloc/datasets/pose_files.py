"""Plain-text pose and uncertainty files: the exchange format of ``reloc evaluate-predictions``.

Pose file (one image per line, the HR-APR release format)::

    # comment lines and blank lines are ignored
    seq-03/frame-000000.color.png 0.4394 -1.7062 -0.4513 0.3424 0.9230 -0.1228 0.1256
    <image> <x> <y> <z> <qw> <qx> <qy> <qz>

``x y z`` is the camera centre in world coordinates and ``q`` (scalar first) the camera-to-world
rotation, so each line is one ``world_from_cam`` pose. A predictions file of a sampling method may
repeat an image name, one line per sample (see :func:`reloc.evaluation.matching.group_samples`).

Uncertainty file::

    <image> <value>

Files are UTF-8 without a byte-order mark. Malformed input (a BOM, bytes that are not UTF-8, a wrong
field count, non-numbers, NaN/inf, a zero quaternion) raises ``ValueError`` naming the file and line
number; a missing file raises ``FileNotFoundError`` naming the path.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from reloc.datasets.conventions import centre_quaternion_from_world_from_cam, world_from_cam_from_centre_quaternion
from reloc.datasets.paths import read_text
from reloc.io import atomic_write_text

__all__ = [
    "iter_records",
    "parse_floats",
    "read_pose_records",
    "read_pose_file",
    "write_pose_file",
    "read_uncertainty_file",
    "write_uncertainty_file",
]

_COMMA_OR_SPACE = re.compile(r"[,\s]+")


def _existing_file(path: str | os.PathLike, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    return path


def iter_records(
    path: str | os.PathLike,
    n_fields: int,
    *,
    skip_lines: int = 0,
    commas: bool = False,
    layout: str = "",
    what: str = "pose file",
) -> Iterator[tuple[int, list[str]]]:
    """Yield ``(line_number, fields)`` for each data line of a text file.

    The file must be UTF-8 without a byte-order mark (``ValueError`` naming the file and line).
    Blank lines and lines starting with ``#`` are skipped, as are the first ``skip_lines`` lines
    (headers). Fields are split on whitespace (and commas if ``commas``). A line with a field count
    other than ``n_fields`` raises ``ValueError`` naming the file, the line number and ``layout``.
    """
    path = _existing_file(path, what)
    for lineno, line in enumerate(read_text(path).split("\n"), start=1):
        if lineno <= skip_lines:
            continue
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = [p for p in (_COMMA_OR_SPACE.split(stripped) if commas else stripped.split()) if p]
        if len(fields) != n_fields:
            expect = f" '{layout}'" if layout else ""
            shown = stripped if len(stripped) <= 80 else stripped[:77] + "..."
            raise ValueError(f"{path}:{lineno}: expected {n_fields} fields{expect}, got {len(fields)}: {shown!r}")
        yield lineno, fields


MAX_COORDINATE_M = 1e12
"""The largest |x|, |y|, |z| of a camera centre a pose file may hold (m): far beyond any prediction seen
(the CVAE's failed estimates land up to 1e5 m away), small enough that squared distances stay finite even
in float32 (a centre of 1e308 m was accepted and overflowed the metrics)."""


def parse_floats(fields: Sequence[str], path: str | os.PathLike, lineno: int) -> list[float]:
    """Parse fields as finite floats; ``ValueError`` naming file and line otherwise."""
    try:
        values = [float(x) for x in fields]
    except ValueError as e:
        raise ValueError(f"{path}:{lineno}: not a number in {' '.join(fields)!r}") from e
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{path}:{lineno}: NaN or inf in {' '.join(fields)!r}")
    return values


def read_pose_records(path: str | os.PathLike) -> tuple[list[str], np.ndarray, list[int]]:
    """Read ``image x y z qw qx qy qz`` lines -> (names, world_from_cam (N, 4, 4) float64, line numbers)."""
    names: list[str] = []
    rows: list[list[float]] = []
    linenos: list[int] = []
    for lineno, fields in iter_records(path, 8, layout="image x y z qw qx qy qz"):
        values = parse_floats(fields[1:], path, lineno)
        if math.sqrt(sum(v * v for v in values[3:])) < 1e-8:
            raise ValueError(f"{path}:{lineno}: zero quaternion")
        if max(abs(v) for v in values[:3]) > MAX_COORDINATE_M:
            raise ValueError(
                f"{path}:{lineno}: camera centre {' '.join(fields[1:4])} beyond {MAX_COORDINATE_M:g} m of the origin"
            )
        names.append(fields[0])
        rows.append(values)
        linenos.append(lineno)
    if not rows:
        return names, np.zeros((0, 4, 4)), linenos
    arr = np.asarray(rows, dtype=np.float64)
    # the one conversion: x y z = camera centre, q = camera->world rotation
    return names, world_from_cam_from_centre_quaternion(arr[:, :3], arr[:, 3:], "world_from_cam"), linenos


def read_pose_file(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """Read ``image x y z qw qx qy qz`` lines -> (names, world_from_cam (N, 4, 4) float64).

    Names are returned as written (duplicates allowed: sampling methods write one line per sample).
    """
    names, world_from_cam, _ = read_pose_records(path)
    return names, world_from_cam


def write_pose_file(
    path: str | os.PathLike,
    names: Sequence[str],
    world_from_cam: np.ndarray,
    *,
    header: str | None = None,
    precision: int = 12,
) -> Path:
    """Write ``image x y z qw qx qy qz`` lines (atomically). world_from_cam: (N, 4, 4). Returns ``path``."""
    world_from_cam = np.asarray(world_from_cam, dtype=np.float64)
    if world_from_cam.ndim != 3 or world_from_cam.shape[1:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {world_from_cam.shape}")
    if len(names) != world_from_cam.shape[0]:
        raise ValueError(f"{len(names)} names but {world_from_cam.shape[0]} poses")
    if not np.all(np.isfinite(world_from_cam)):
        raise ValueError("world_from_cam contains NaN or inf")
    _check_names(names)
    centres, quats = centre_quaternion_from_world_from_cam(world_from_cam, "world_from_cam")
    lines = [f"# {line}" for line in (header.splitlines() if header else [])]
    lines.append("# image x y z qw qx qy qz  (camera centre in world coordinates; camera-to-world rotation, w first)")
    fmt = f"{{:.{precision}g}}"
    for name, c, q in zip(names, centres, quats):
        lines.append(" ".join([name, *(fmt.format(v) for v in (*c, *q))]))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_uncertainty_file(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """Read ``image value`` lines -> (names, values (N,) float64). Names must be unique."""
    names: list[str] = []
    values: list[float] = []
    seen: dict[str, int] = {}
    for lineno, fields in iter_records(path, 2, layout="image value", what="uncertainty file"):
        (value,) = parse_floats(fields[1:], path, lineno)
        if fields[0] in seen:
            raise ValueError(f"{path}:{lineno}: image {fields[0]!r} already listed on line {seen[fields[0]]}")
        seen[fields[0]] = lineno
        names.append(fields[0])
        values.append(value)
    return names, np.asarray(values, dtype=np.float64)


def write_uncertainty_file(
    path: str | os.PathLike, names: Sequence[str], values: np.ndarray, *, header: str | None = None
) -> Path:
    """Write ``image value`` lines (atomically). values: (N,). Returns ``path``."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (len(names),):
        raise ValueError(f"values must have shape ({len(names)},), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values contain NaN or inf")
    _check_names(names)
    if len(set(names)) != len(names):
        raise ValueError("uncertainty file names must be unique")
    lines = [f"# {line}" for line in (header.splitlines() if header else [])]
    lines += [f"{name} {v:.12g}" for name, v in zip(names, values)]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _check_names(names: Sequence[str]) -> None:
    for name in names:
        if not name or any(ch.isspace() for ch in name) or name.startswith("#"):
            raise ValueError(f"image name {name!r} cannot be written (empty, whitespace or leading '#')")
