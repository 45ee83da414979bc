"""The ambiguous relocalization dataset of Bui/Deng et al. (ECCV 2020; "Deep Bingham Networks", IJCV 2022).

Real indoor scenes with repetitive structure (blue chairs, meeting table, staircase, seminar room,
...), recorded with a handheld camera; the scenes the paper calls "ambiguous".

Layout (as read by the authors' loader ``AmbiguousRelocData`` and by Zangeneh et al.'s
``vaincapo``/VaPoR code; the dataset itself ships without a format description)::

    <root>/<scene>/train/seq00/poses_seq00.txt
    <root>/<scene>/train/seq00/rgb_matched/frame-color-0000.png
    <root>/<scene>/test/seq03/poses_seq03.txt
    ...

Each ``poses_seqNN.txt`` line is comma(-and-space) separated::

    seq_id, frame_id, qw, qx, qy, qz, tx, ty, tz

**Pose convention (assumed)**: ``t`` is the camera centre in world coordinates and ``q`` (scalar
first) the **camera-to-world** rotation, so the line is ``world_from_cam`` directly. This is how both
public readers use the file (vaincapo's JSON export treats the rotation as "c2w"); the dataset does
not document it. Image ``frame_id`` of sequence folder ``seqNN`` is
``seqNN/rgb_matched/frame-color-<frame_id:04d>.png``; that relative path is the image name.
"""

from __future__ import annotations

import os

import numpy as np

from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.sequences import load_sequence_split, read_frame_poses

__all__ = ["load_ambiguous_reloc", "read_sequence_poses"]

QUATERNION_FRAME = "world_from_cam"
LAYOUT = "seq_id, frame_id, qw, qx, qy, qz, tx, ty, tz"


def read_sequence_poses(path: str | os.PathLike) -> tuple[list[int], np.ndarray]:
    """One ``poses_seqNN.txt`` -> (frame ids, world_from_cam (N, 4, 4) float64)."""
    # t = camera centre (tx, ty, tz), q = camera->world rotation (qw, qx, qy, qz)
    return read_frame_poses(
        path, layout=LAYOUT, centre=slice(6, 9), quaternion=slice(2, 6), quaternion_frame=QUATERNION_FRAME, commas=True
    )


def load_ambiguous_reloc(root: str | os.PathLike, scene: str, split: str = "test") -> PoseDataset:
    """Load one split (``train``/``test``) of one ambiguous-relocalization scene. -> :class:`PoseDataset`."""
    return load_sequence_split(
        root,
        scene,
        split,
        label="ambiguous relocalization",
        kind="ambiguous",
        is_sequence=lambda p: p.is_dir() and p.name.startswith("seq"),
        no_sequences="no seqNN folders in {split_dir}",
        pose_file="poses_{seq}.txt",
        image_name="{seq}/rgb_matched/frame-color-{frame:04d}.png",
        read_poses=read_sequence_poses,
    )
