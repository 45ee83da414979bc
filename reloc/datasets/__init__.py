"""Dataset loaders and pose files. Every loader returns a :class:`PoseDataset` in ``world_from_cam``.

Each loader module states its file pose convention once, in its docstring, and converts in one place;
every loader resolves the image names it reads inside its dataset folder (:mod:`reloc.datasets.paths`).

>>> from reloc.datasets import DatasetSpec, open_dataset
>>> ds = open_dataset(DatasetSpec("7scenes", "/data/7scenes", "chess", "test"))  # doctest: +SKIP
>>> ds.world_from_cam.shape, ds.load_image(0).shape                             # doctest: +SKIP
((2000, 4, 4), (480, 640, 3))

Kinds: ``synthetic`` (synth_scenes folders), ``7scenes``, ``cambridge``, ``ambiguous`` (Deng et al.),
``vapor_ceiling`` (alias ``ceiling``), ``posefile`` (your own images + ``poses.txt``); see
``docs/datasets.md``.
"""

from __future__ import annotations

from reloc.datasets.paths import UnsafePathError
from reloc.datasets.pose_dataset import CAMERA_AXES, PoseDataset
from reloc.datasets.pose_files import read_pose_file, read_uncertainty_file, write_pose_file, write_uncertainty_file
from reloc.datasets.registry import (
    DATASET_ALIASES,
    DATASETS,
    canonical_kind,
    dataset_kinds,
    dataset_options,
    load_pose_dataset,
)
from reloc.datasets.spec import DatasetSpec, open_dataset

__all__ = [
    "DATASETS",
    "DATASET_ALIASES",
    "CAMERA_AXES",
    "DatasetSpec",
    "PoseDataset",
    "UnsafePathError",
    "canonical_kind",
    "dataset_kinds",
    "dataset_options",
    "load_pose_dataset",
    "open_dataset",
    "read_pose_file",
    "write_pose_file",
    "read_uncertainty_file",
    "write_uncertainty_file",
]
