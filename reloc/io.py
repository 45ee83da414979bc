"""Files: atomic writes, output paths checked before the work starts, and JSON that stays valid.

Every file the package writes goes through :func:`atomic_path` (a temporary file in the target folder,
then ``os.replace``): a reader never sees a half-written file, and an interrupted run leaves the
previous version intact. Stages call :func:`check_output_dir` / :func:`check_output_file` on their
outputs *before* any training or rendering, so a bad ``--out`` costs nothing.

JSON written here maps NaN and +-inf to ``null`` and numpy / torch scalars and arrays to plain types
(:func:`to_jsonable`), so ``json.loads`` of any file we write works in every language.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = [
    "OutputPathError",
    "atomic_path",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_torch_save",
    "atomic_savez",
    "check_output_dir",
    "check_output_file",
    "to_jsonable",
    "config_digest",
]


class OutputPathError(ValueError):
    """An output path cannot be written (a file where a folder is needed, no permission, ...)."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path`` (same suffix); on success move it onto ``path``.

    The parent folder is created if needed. On an exception the temporary file is removed and
    ``path`` is left untouched. The file gets ordinary permissions (``0o666`` minus the umask).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically. Returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically. Returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = 1) -> Path:
    """Write ``obj`` as JSON (NaN/inf -> null, numpy/torch -> plain types) atomically."""
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n")


def atomic_torch_save(path: str | os.PathLike, obj: Any) -> Path:
    """``torch.save(obj)`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)
    return Path(path)


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` to ``path`` (which should end in .npz) atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(path)


def to_jsonable(x: Any) -> Any:
    """Plain JSON types: dict keys as str, tuples as lists, numpy/torch values as Python numbers,
    NaN and +-inf as None. Dataclass-like objects with ``to_dict()`` are converted."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, torch.Tensor):
        return to_jsonable(x.detach().cpu().tolist())
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, Path):
        return str(x)
    if x is None or isinstance(x, str):
        return x
    if hasattr(x, "to_dict"):
        return to_jsonable(x.to_dict())
    return str(x)


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _check_writable_dir(existing: Path, target: Path, what: str) -> None:
    if not existing.is_dir():
        raise OutputPathError(f"{what} {target}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} {target}: no permission to write in {existing}")


def check_output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Check, before any work, that ``path`` is or can become a writable folder. -> the path.

    Raises :class:`OutputPathError` (a ``ValueError``) with one line naming the problem: the path or one
    of its parents is a file, or the nearest existing folder is not writable. Creates nothing.
    """
    p = Path(path)
    if not str(path):
        raise OutputPathError(f"{what}: empty path")
    if p.exists():
        _check_writable_dir(p, p, what)
        return p
    _check_writable_dir(_nearest_existing(p), p, what)
    return p


def check_output_file(path: str | os.PathLike, what: str = "output file", suffix: str | None = None) -> Path:
    """Check, before any work, that a file can be written at ``path`` (an existing file is replaced).

    ``suffix`` (e.g. ".pt") is required when given. Raises :class:`OutputPathError` with one line.
    """
    p = Path(path)
    if not str(path) or p.name in ("", ".", ".."):
        raise OutputPathError(f"{what} {str(path)!r}: not a file path")
    if p.is_dir():
        raise OutputPathError(f"{what} {p} is a folder; give a file path (e.g. {p / ('out' + (suffix or ''))})")
    if suffix is not None and p.suffix != suffix:
        raise OutputPathError(f"{what} {p} must end in {suffix}")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{what} {p}: no permission to replace it")
    check_output_dir(p.parent if str(p.parent) else Path("."), what=f"{what} {p}: its folder")
    return p


def config_digest(config: Any, exclude: tuple[str, ...] = ()) -> str:
    """A short stable hash (16 hex digits) of a JSON-able configuration (a dict or an object with
    ``to_dict()``), leaving out the top-level keys ``exclude`` (outputs, progress bars, ...)."""
    d = to_jsonable(config)
    if not isinstance(d, dict):
        raise ValueError(f"config_digest needs a mapping, got {type(d).__name__}")
    for key in exclude:
        d.pop(key, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
