"""Bring your own data: a folder of images plus a pose file in the exchange format (``posefile``).

Layout, either of (the first that exists wins)::

    <root>/<scene>/<split>/poses.txt      image names relative to <root>/<scene>/<split>/
    <root>/<scene>/poses_<split>.txt      image names relative to <root>/<scene>/

(without ``--scene``, ``<root>`` itself is the scene folder), each line of the pose file being
(:mod:`reloc.datasets.pose_files`; ``#`` comments and blank lines are ignored)::

    images/000123.png x y z qw qx qy qz

An optional ``intrinsics.txt`` beside the pose file (a 3x3 camera matrix, 9 whitespace-separated
numbers, row-major) becomes :attr:`PoseDataset.intrinsics`, for the images as stored.

**Pose convention**: ``x y z`` is the camera centre in world coordinates and ``q`` (scalar first) the
camera-to-world rotation, so each line is ``world_from_cam``. The camera axes are whatever the file's
author used: say so with the option ``camera_axes`` (``opencv``, ``opengl``; default ``unknown``).
The HR-APR release's ``<scene>_{train,test}_gt.txt`` files and a ``synth_scenes`` dataset's
``poses.txt`` are such files (``synth_scenes`` uses OpenGL axes).

Every image name must stay inside its folder (no absolute names, no ``..``, no symlink leaving it);
names must be unique.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from reloc.datasets.paths import check_folder_name, image_path, read_text, scene_folder
from reloc.datasets.pose_dataset import CAMERA_AXES, PoseDataset
from reloc.datasets.pose_files import parse_floats, read_pose_records

__all__ = ["load_posefile", "POSE_FILE", "INTRINSICS_FILE", "find_pose_file"]

POSE_FILE = "poses.txt"
INTRINSICS_FILE = "intrinsics.txt"
LABEL = "posefile dataset"


def find_pose_file(scene_dir: Path, split: str) -> Path:
    """The pose file of ``split`` under ``scene_dir`` (see the module docstring); ``FileNotFoundError``
    naming both places otherwise."""
    check_folder_name(split, f"{LABEL} split")
    candidates = (scene_dir / split / POSE_FILE, scene_dir / f"poses_{split}.txt")
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"{LABEL}: no pose file for split {split!r}: looked for {candidates[0]} and {candidates[1]}"
    )


def _read_intrinsics(path: Path) -> np.ndarray:
    tokens = read_text(path).split()
    if len(tokens) != 9:
        raise ValueError(f"{path}: expected a 3x3 camera matrix (9 numbers), got {len(tokens)} values")
    return np.asarray(parse_floats(tokens, path, 1), dtype=np.float64).reshape(3, 3)


def load_posefile(
    root: str | os.PathLike, scene: str | None = None, split: str = "test", *, camera_axes: str = "unknown"
) -> PoseDataset:
    """Load one split of a folder of images + pose file. -> :class:`PoseDataset`."""
    if camera_axes not in CAMERA_AXES:
        raise ValueError(f"posefile option camera_axes must be one of {list(CAMERA_AXES)}, got {camera_axes!r}")
    if scene is None:
        scene_dir = Path(root)
        if not scene_dir.is_dir():
            raise FileNotFoundError(f"{LABEL} root not found: {scene_dir}")
    else:
        scene_dir = scene_folder(root, scene, LABEL)
    pose_path = find_pose_file(scene_dir, split)
    names, world_from_cam, linenos = read_pose_records(pose_path)
    if not names:
        raise ValueError(f"{pose_path}: no pose lines")
    seen: dict[str, int] = {}
    for name, lineno in zip(names, linenos):
        if name in seen:
            raise ValueError(f"{pose_path}:{lineno}: image {name!r} already listed on line {seen[name]}")
        seen[name] = lineno
    base = pose_path.parent
    paths = [image_path(base, n, f"{pose_path}:{k}") for n, k in zip(names, linenos)]
    K_path = base / INTRINSICS_FILE
    return PoseDataset(
        names,
        world_from_cam,
        scene=scene_dir.resolve().name if scene is None else scene,
        split=split,
        image_paths=paths,
        kind="posefile",
        intrinsics=_read_intrinsics(K_path) if K_path.is_file() else None,
        camera_axes=camera_axes,
    )
