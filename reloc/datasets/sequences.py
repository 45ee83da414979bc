"""Shared reading of ``<root>/<scene>/<split>/<seq>/`` datasets with one pose file per sequence.

Used by the ambiguous-relocalization (:mod:`reloc.datasets.ambiguous_reloc`) and the VaPoR ceiling
(:mod:`reloc.datasets.vapor_ceiling`) loaders, whose pose files hold ``seq_id frame_id`` followed by
a camera centre and a scalar-first quaternion (in a per-format column order and rotation frame,
stated by each loader module). Image names are built from the sequence folder and the frame id and
resolved inside the split folder (:func:`reloc.datasets.paths.image_path`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reloc.datasets.conventions import world_from_cam_from_centre_quaternion
from reloc.datasets.paths import check_folder_name, find_folder, image_path, scene_folder
from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.pose_files import iter_records, parse_floats

__all__ = ["SequenceLayout", "load_sequence_split", "read_frame_poses"]


def read_frame_poses(
    path: str | os.PathLike,
    *,
    layout: str,
    centre: slice,
    quaternion: slice,
    quaternion_frame: str,
    commas: bool = False,
) -> tuple[list[int], np.ndarray]:
    """Nine-field ``seq_id frame_id ...`` lines -> (frame ids, world_from_cam (N, 4, 4) float64).

    ``centre`` and ``quaternion`` select the camera-centre and (scalar-first) quaternion columns;
    ``quaternion_frame`` is the rotation's frame (see :func:`world_from_cam_from_centre_quaternion`).
    """
    frame_ids, rows = [], []
    for lineno, fields in iter_records(path, 9, commas=commas, layout=layout):
        values = parse_floats(fields, path, lineno)
        if values[1] != int(values[1]) or values[1] < 0:
            raise ValueError(f"{path}:{lineno}: frame id must be a non-negative integer, got {fields[1]!r}")
        if sum(v * v for v in values[quaternion]) < 1e-16:
            raise ValueError(f"{path}:{lineno}: zero quaternion")
        frame_ids.append(int(values[1]))
        rows.append(values)
    if not rows:
        return frame_ids, np.zeros((0, 4, 4))
    arr = np.asarray(rows, dtype=np.float64)
    # the one conversion: t = camera centre, q = rotation in ``quaternion_frame``
    return frame_ids, world_from_cam_from_centre_quaternion(arr[:, centre], arr[:, quaternion], quaternion_frame)


@dataclass(frozen=True)
class SequenceLayout:
    """How one dataset lays out ``<split>/<seq>/``.

    label: dataset name in errors; kind: registry key; is_sequence: which sub-folders of the split
    folder are sequences (sorted by name); pose_file: template with ``{seq}``, relative to the sequence
    folder; image_dirs: the image sub-folder of a sequence, first existing one wins (spellings differ
    between a dataset's README and its authors' code); image_file: template with ``{frame}`` (frame id);
    split_ignore_case: find ``Train`` for ``train``; camera_axes: see :data:`reloc.datasets.CAMERA_AXES`.
    """

    label: str
    kind: str
    is_sequence: Callable[[Path], bool]
    pose_file: str
    image_dirs: Sequence[str]
    image_file: str
    read_poses: Callable[[Path], tuple[list[int], np.ndarray]]
    split_ignore_case: bool = False
    camera_axes: str = "unknown"


def load_sequence_split(
    root: str | os.PathLike,
    scene: str | None,
    split: str,
    layout: SequenceLayout,
    *,
    intrinsics: np.ndarray | None = None,
    intrinsics_size: tuple[int, int] | None = None,
) -> PoseDataset:
    """Load ``<root>/<scene>/<split>/<seq>/`` with one pose file per sequence folder. -> :class:`PoseDataset`.

    Image names are ``<seq>/<image_dir>/<image_file>`` relative to the split folder."""
    scene_dir = scene_folder(root, scene, layout.label)
    check_folder_name(split, f"{layout.label} split")
    split_dir = find_folder(scene_dir, split, ignore_case=layout.split_ignore_case)
    if split_dir is None:
        there = sorted(p.name for p in scene_dir.iterdir() if p.is_dir())
        raise FileNotFoundError(
            f"{layout.label} split folder not found: {scene_dir / split} (folders there: {', '.join(there) or 'none'})"
        )
    seq_dirs = sorted(p for p in split_dir.iterdir() if p.is_dir() and layout.is_sequence(p))
    if not seq_dirs:
        raise FileNotFoundError(f"{layout.label}: no sequence folders with {layout.pose_file} under {split_dir}")
    names, paths, poses = [], [], []
    for seq_dir in seq_dirs:
        pose_path = seq_dir / layout.pose_file.format(seq=seq_dir.name)
        frame_ids, world_from_cam = layout.read_poses(pose_path)
        image_dir = next((d for d in layout.image_dirs if (seq_dir / d).is_dir()), layout.image_dirs[0])
        for frame_id in frame_ids:
            rel = f"{seq_dir.name}/{image_dir}/{layout.image_file.format(frame=frame_id)}"
            names.append(rel)
            paths.append(image_path(split_dir, rel, source=str(pose_path)))
        poses.append(world_from_cam)
    if not names:
        raise ValueError(f"{layout.label}: the pose files under {split_dir} list no frames")
    return PoseDataset(
        names,
        np.concatenate(poses),
        scene=scene_dir.name,
        split=split,
        image_paths=paths,
        kind=layout.kind,
        intrinsics=intrinsics,
        intrinsics_size=intrinsics_size,
        camera_axes=layout.camera_axes,
    )
