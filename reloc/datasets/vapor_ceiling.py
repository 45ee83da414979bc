"""The ceiling / camera-rig set of VaPoR (Zangeneh et al., "A Probabilistic Framework for Visual
Localization in Ambiguous Scenes", ICRA 2023), called ``Rig`` in the authors' code.

An upward-looking camera on a mobile rig sees a repetitive ceiling, so many places look alike.

**Assumed layout** (reconstructed from the public VaPoR code: its ``read_poses(..., "Rig")``,
``compute_scene_dims`` (which globs ``**/poses.txt``) and its PoseNet export script, which writes
image paths ``<split>/<seq>/images/<frame:06d>.jpg``; no dataset description is published)::

    <root>/<scene>/train/<seq>/poses.txt
    <root>/<scene>/train/<seq>/images/000000.jpg
    <root>/<scene>/test/<seq>/poses.txt
    ...

Each ``poses.txt`` line is whitespace separated::

    seq_id frame_id tx ty tz qw qx qy qz

**Pose convention (assumed)**: ``t`` is the camera centre in world coordinates and ``q`` (scalar
first) the **camera-to-world** rotation (VaPoR feeds these rotations to the same camera-to-world
pipeline as 7-Scenes). Image names are ``<seq>/images/<frame_id:06d>.jpg`` relative to the split
folder. Every sub-folder of the split folder that holds a ``poses.txt`` is one sequence.
"""

from __future__ import annotations

import os

import numpy as np

from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.sequences import load_sequence_split, read_frame_poses

__all__ = ["load_vapor_ceiling", "read_rig_poses"]

QUATERNION_FRAME = "world_from_cam"
LAYOUT = "seq_id frame_id tx ty tz qw qx qy qz"


def read_rig_poses(path: str | os.PathLike) -> tuple[list[int], np.ndarray]:
    """One ``poses.txt`` -> (frame ids, world_from_cam (N, 4, 4) float64)."""
    # t = camera centre (tx, ty, tz), q = camera->world rotation (qw, qx, qy, qz)
    return read_frame_poses(
        path, layout=LAYOUT, centre=slice(2, 5), quaternion=slice(5, 9), quaternion_frame=QUATERNION_FRAME
    )


def load_vapor_ceiling(root: str | os.PathLike, scene: str, split: str = "test") -> PoseDataset:
    """Load one split (``train``/``test``) of one ceiling/rig scene. -> :class:`PoseDataset`."""
    return load_sequence_split(
        root,
        scene,
        split,
        label="ceiling (VaPoR rig)",
        kind="ceiling",
        is_sequence=lambda p: (p / "poses.txt").is_file(),
        no_sequences="no <seq>/poses.txt under {split_dir}",
        pose_file="poses.txt",
        image_name="{seq}/images/{frame:06d}.jpg",
        read_poses=read_rig_poses,
    )
