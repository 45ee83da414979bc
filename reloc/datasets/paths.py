"""Where a dataset's files are: folder names checked, names read from files resolved inside the dataset.

Datasets are shared, so their files are untrusted input. Every loader of :mod:`reloc.datasets`:

* takes ``scene`` and ``split`` as single folder names (:func:`check_folder_name`: no ``/``, ``\\``,
  ``..``), so ``--scene ../../etc`` cannot leave ``--root``;
* resolves every image name it reads from a split, manifest or pose file with :func:`image_path`
  (``synth_scenes``' :func:`~synth_scenes.safe_io.resolve_inside`): absolute names, ``..``, backslashes,
  NUL bytes and symlinks that leave the folder raise :class:`UnsafePathError` naming the file, the line
  and the entry;
* reads text with :func:`read_text`: strict UTF-8 without a byte-order mark, else ``ValueError``
  naming the file and line.

The scene folder itself may be a symlink (datasets often live on another disk); names read from files
are resolved inside the folder they are relative to.
"""

from __future__ import annotations

import os
from pathlib import Path

from synth_scenes.safe_io import UnsafePathError, read_text, resolve_inside

__all__ = ["UnsafePathError", "check_folder_name", "find_folder", "scene_folder", "image_path", "read_text"]


def check_folder_name(name: object, what: str) -> str:
    """``name`` if it is one folder name (non-empty, no ``/``, ``\\``, NUL, not ``.`` or ``..``); else ``ValueError``."""
    if not isinstance(name, str) or not name or name in (".", "..") or any(ch in name for ch in ("/", "\\", "\0")):
        raise ValueError(f"{what} must be a single folder name (no '/', '\\' or '..'), got {name!r}")
    return name


def find_folder(parent: Path, name: str, *, ignore_case: bool = False) -> Path | None:
    """The sub-folder ``name`` of ``parent`` (with ``ignore_case``, the one folder matching it up to
    case, e.g. ``Train`` for ``train``), or None. Two case-insensitive matches raise ``ValueError``."""
    exact = parent / name
    if exact.is_dir():
        return exact
    if not ignore_case or not parent.is_dir():
        return None
    matches = sorted(p for p in parent.iterdir() if p.is_dir() and p.name.lower() == name.lower())
    if len(matches) > 1:
        raise ValueError(f"{parent}: several folders match {name!r} up to case: {[p.name for p in matches]}")
    return matches[0] if matches else None


def scene_folder(root: str | os.PathLike, scene: str | None, label: str) -> Path:
    """``root/scene``, checked: ``FileNotFoundError`` naming a missing root or scene (and the scenes
    that are there), ``ValueError`` for a missing or unsafe scene name."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{label} root not found: {root}")
    if scene is None:
        raise ValueError(f"{label} needs a scene (--scene NAME, a folder under {root})")
    check_folder_name(scene, f"{label} scene")
    folder = root / scene
    if not folder.is_dir():
        there = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
        hint = f"; scenes there: {', '.join(there[:12])}" if there else ""
        zipped = root / f"{scene}.zip"
        if zipped.is_file():
            hint = f"; {zipped} is there: unzip it first"
        raise FileNotFoundError(f"{label} scene not found: {folder}{hint}")
    return folder


def image_path(base: Path, name: str, source: str) -> Path:
    """``base / name`` for a name read from a dataset file; :class:`UnsafePathError` (a ``ValueError``)
    naming ``source`` (e.g. ``dataset_train.txt:7``) and the entry if it would leave ``base``."""
    return resolve_inside(base, name, source=source)
