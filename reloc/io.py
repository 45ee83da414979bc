"""Files: atomic writes, output paths checked before the work starts, and JSON that stays valid.

Every file the package writes goes through :func:`atomic_path` (a temporary file in the target folder,
then ``os.replace``): a reader never sees a half-written file, and an interrupted run leaves the
previous version intact. The writer is :mod:`synth_scenes.safe_io`'s, the one both packages use; the
functions here create missing parent folders. A failed write (no space left on device, read-only file
system, ...) raises :class:`OutputWriteError` (an ``OSError`` and a ``ValueError``) naming the path and
the cause. Stages call :func:`check_output_dir` / :func:`check_output_file` on their outputs *before*
any training or rendering, so a bad ``--out`` costs nothing.

JSON written here maps NaN and +-inf to ``null`` and numpy / torch scalars and arrays to plain types
(:func:`to_jsonable`), so ``json.loads`` of any file we write works in every language.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from synth_scenes import safe_io
from synth_scenes.safe_io import OutputPathError, OutputWriteError, atomic_paths

__all__ = [
    "OutputPathError",
    "OutputWriteError",
    "atomic_path",
    "atomic_paths",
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


def atomic_path(path: str | os.PathLike) -> contextlib.AbstractContextManager[Path]:
    """Yield a temporary path next to ``path`` (same suffix); on success move it onto ``path``.

    The parent folder is created if needed. On an exception the temporary file is removed and
    ``path`` is left untouched. The file gets ordinary permissions (``0o666`` minus the umask).
    """
    return safe_io.atomic_path(path, parents=True)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically. Returns ``path``."""
    return safe_io.atomic_write_text(path, text, encoding, parents=True)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically. Returns ``path``."""
    return safe_io.atomic_write_bytes(path, data, parents=True)


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = 1) -> Path:
    """Write ``obj`` as JSON (NaN/inf -> null, numpy/torch -> plain types) atomically."""
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n")


class _WriteRecorder:
    """A binary file for ``torch.save`` that keeps the ``OSError`` of a failed write: torch's writer
    turns it into a ``RuntimeError`` ("unexpected pos ...") that names neither the file nor the cause."""

    def __init__(self, f: Any) -> None:
        self.f, self.error = f, None

    def write(self, data: bytes) -> int:
        try:
            return self.f.write(data)
        except OSError as e:
            self.error = e
            raise

    def flush(self) -> None:
        self.f.flush()


def atomic_torch_save(path: str | os.PathLike, obj: Any) -> Path:
    """``torch.save(obj)`` to ``path`` atomically; a full disk raises :class:`OutputWriteError` naming it."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        recorder = _WriteRecorder(f)
        try:
            torch.save(obj, recorder)
        except RuntimeError:
            if recorder.error is None:
                raise
            raise recorder.error from None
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
