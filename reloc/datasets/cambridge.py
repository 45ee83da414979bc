"""Cambridge Landmarks (Kendall et al., ICCV 2015), and Cambridge-format exports of other datasets.

Layout::

    <root>/<Scene>/dataset_train.txt
    <root>/<Scene>/dataset_test.txt
    <root>/<Scene>/seq1/frame00001.png
    ...

Each split file has 3 header lines, then one line per image, its name relative to the scene folder::

    seq1/frame00001.png X Y Z W P Q R

**Pose convention** (``quaternion="cam_from_world"``, the default): ``X Y Z`` is the camera centre in
world coordinates and ``W P Q R`` the unit quaternion (scalar first) of the **world-to-camera**
rotation ``R_cam_from_world`` (the rotation of the VisualSFM/PoseNet model). Hence
``R_world_from_cam = R(q)^T`` and ``t = (X, Y, Z)``. Camera axes: OpenCV (VisualSFM looks along +z).

**VaPoR's exports** (``quaternion="world_from_cam"``): VaPoR's ``prepare_scene_for_caffe.py`` writes
the ambiguous and ceiling sets as ``dataset_<split>.txt`` files of this format (names like
``train/seq00/rgb_matched/frame-color-0000.png``) but copies the datasets' **camera-to-world**
quaternions into them unchanged; read such files with ``quaternion="world_from_cam"`` (CLI:
``--dataset-option quaternion=world_from_cam``), which uses ``R_world_from_cam = R(q)``.
(Rotation *errors* do not depend on this choice, since transposing both poses preserves the
geodesic angle; camera orientations and anything that composes poses do.)
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from reloc.datasets.conventions import world_from_cam_from_centre_quaternion
from reloc.datasets.paths import check_folder_name, image_path, scene_folder
from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.pose_files import iter_records, parse_floats

__all__ = ["SCENES", "HEADER_LINES", "QUATERNION_FRAMES", "load_cambridge", "read_cambridge_split"]

SCENES = ("GreatCourt", "KingsCollege", "OldHospital", "ShopFacade", "StMarysChurch", "Street")
HEADER_LINES = 3
QUATERNION_FRAMES = ("cam_from_world", "world_from_cam")
"""``cam_from_world``: the original Cambridge files; ``world_from_cam``: VaPoR's Cambridge-format exports."""


def read_cambridge_split(
    path: str | os.PathLike, quaternion: str = "cam_from_world"
) -> tuple[list[str], np.ndarray, list[int]]:
    """One ``dataset_<split>.txt`` -> (names, world_from_cam (N, 4, 4) float64, line numbers)."""
    if quaternion not in QUATERNION_FRAMES:
        raise ValueError(f"quaternion must be one of {list(QUATERNION_FRAMES)}, got {quaternion!r}")
    names, rows, linenos = [], [], []
    for lineno, fields in iter_records(
        path, 8, skip_lines=HEADER_LINES, layout="image X Y Z W P Q R", what="Cambridge split file"
    ):
        values = parse_floats(fields[1:], path, lineno)
        if sum(v * v for v in values[3:]) < 1e-16:
            raise ValueError(f"{path}:{lineno}: zero quaternion")
        names.append(fields[0])
        rows.append(values)
        linenos.append(lineno)
    if not rows:
        return names, np.zeros((0, 4, 4)), linenos
    arr = np.asarray(rows, dtype=np.float64)
    # the one conversion: XYZ = camera centre, WPQR = the rotation named by ``quaternion``
    return names, world_from_cam_from_centre_quaternion(arr[:, :3], arr[:, 3:], quaternion), linenos


def load_cambridge(
    root: str | os.PathLike, scene: str | None, split: str = "test", *, quaternion: str = "cam_from_world"
) -> PoseDataset:
    """Load one split of one Cambridge Landmarks scene (or of a Cambridge-format export with
    ``quaternion="world_from_cam"``, see the module docstring). -> :class:`PoseDataset`."""
    if quaternion not in QUATERNION_FRAMES:
        raise ValueError(f"Cambridge option quaternion must be one of {list(QUATERNION_FRAMES)}, got {quaternion!r}")
    scene_dir = scene_folder(root, scene, "Cambridge Landmarks")
    check_folder_name(split, "Cambridge Landmarks split")
    split_file = scene_dir / f"dataset_{split}.txt"
    if not split_file.is_file():
        there = sorted(p.name for p in scene_dir.glob("dataset_*.txt"))
        raise FileNotFoundError(
            f"Cambridge Landmarks split file not found: {split_file} (split files there: {', '.join(there) or 'none'})"
        )
    names, world_from_cam, linenos = read_cambridge_split(split_file, quaternion)
    if not names:
        raise ValueError(f"{split_file}: no image lines after the {HEADER_LINES} header lines")
    paths = [image_path(scene_dir, n, f"{split_file}:{k}") for n, k in zip(names, linenos)]
    return PoseDataset(
        names,
        world_from_cam,
        scene=Path(scene_dir).name,
        split=split,
        image_paths=paths,
        kind="cambridge",
        camera_axes="opencv" if quaternion == "cam_from_world" else "unknown",
    )
