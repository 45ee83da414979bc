"""The dataset registry (reloc/datasets/registry.py): kinds, the ``ceiling`` alias, loader options."""

from __future__ import annotations

import pytest

from reloc.datasets import DATASETS, canonical_kind, dataset_kinds, dataset_options, load_pose_dataset


def test_kinds_and_alias():
    assert set(DATASETS) == {"synthetic", "7scenes", "cambridge", "ambiguous", "vapor_ceiling", "posefile"}
    assert dataset_kinds()[-1] == "ceiling" and canonical_kind("ceiling") == "vapor_ceiling"
    with pytest.raises(ValueError, match="unknown dataset kind 'kitti'; available: synthetic, 7scenes"):
        load_pose_dataset("kitti", ".", "x", "test")


def test_options_come_from_the_loaders():
    assert dataset_options("cambridge") == {"quaternion": "cam_from_world"}
    assert dataset_options("7scenes") == {"layout": "auto"}
    assert dataset_options("posefile") == {"camera_axes": "unknown"}
    assert dataset_options("ceiling") == {}
    with pytest.raises(ValueError, match="unknown option flip for dataset kind 'cambridge'; valid options: quaternion"):
        load_pose_dataset("cambridge", ".", "x", "test", flip=True)
