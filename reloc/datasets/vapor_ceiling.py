"""The ceiling / camera-rig set of VaPoR (Zangeneh et al., "A Probabilistic Framework for Visual
Localization in Ambiguous Scenes", ICRA 2023), called ``Rig`` in the authors' code
(``efreidun/vapor``, released as ``ceiling.zip``). Registry kind ``vapor_ceiling`` (alias ``ceiling``).

An upward-looking camera on a mobile rig sees a repetitive ceiling, so many places look alike.

Layout (the authors' ``Rig`` dataset class: every sub-folder of the split folder is a sequence with a
``poses.txt``; images ``<seq>/images/<frame:06d>.jpg``)::

    <root>/<scene>/train/<seq>/poses.txt
    <root>/<scene>/train/<seq>/images/000000.jpg
    <root>/<scene>/test/<seq>/poses.txt
    ...

Each ``poses.txt`` line is whitespace separated::

    seq_id frame_id tx ty tz qw qx qy qz

**Pose convention (stated by the VaPoR README)**: "the camera pose (camera-to-world point
transformation)": ``t`` is the camera centre in world coordinates and ``q`` (scalar first) the
camera-to-world rotation, so each line is ``world_from_cam``. Camera axes are not documented
(``camera_axes="unknown"``). Image names are ``<seq>/images/<frame_id:06d>.jpg`` relative to the
split folder (the authors build the folder name from ``seq_id``; the released folders are named so).
"""

from __future__ import annotations

import os

import numpy as np

from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.sequences import SequenceLayout, load_sequence_split, read_frame_poses

__all__ = ["load_vapor_ceiling", "read_rig_poses"]

QUATERNION_FRAME = "world_from_cam"
LAYOUT = "seq_id frame_id tx ty tz qw qx qy qz"


def read_rig_poses(path: str | os.PathLike) -> tuple[list[int], np.ndarray]:
    """One ``poses.txt`` -> (frame ids, world_from_cam (N, 4, 4) float64)."""
    # t = camera centre (tx, ty, tz), q = camera->world rotation (qw, qx, qy, qz)
    return read_frame_poses(
        path, layout=LAYOUT, centre=slice(2, 5), quaternion=slice(5, 9), quaternion_frame=QUATERNION_FRAME
    )


LAYOUT_SPEC = SequenceLayout(
    label="ceiling (VaPoR rig)",
    kind="vapor_ceiling",
    is_sequence=lambda p: (p / "poses.txt").is_file(),
    pose_file="poses.txt",
    image_dirs=("images",),
    image_file="{frame:06d}.jpg",
    read_poses=read_rig_poses,
)


def load_vapor_ceiling(root: str | os.PathLike, scene: str | None, split: str = "test") -> PoseDataset:
    """Load one split (``train``/``test``) of one ceiling/rig scene. -> :class:`PoseDataset`."""
    return load_sequence_split(root, scene, split, LAYOUT_SPEC)
