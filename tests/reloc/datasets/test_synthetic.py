"""The synth_scenes wrapper (reloc/datasets/synthetic.py), against a stand-in load_dataset."""

from __future__ import annotations

import types
from dataclasses import dataclass

import numpy as np
import pytest

from reloc.datasets import load_pose_dataset


@dataclass
class FakeSynthDataset:
    images: np.ndarray
    world_from_cam: np.ndarray
    intrinsics: np.ndarray
    meta: dict


@pytest.fixture
def fake_synth(monkeypatch):
    calls = []

    def load_dataset(directory, load_images=True):
        calls.append((directory, load_images))
        n = 5
        poses = np.repeat(np.eye(4)[None], n, axis=0)
        poses[:, 0, 3] = np.arange(n)
        return FakeSynthDataset(
            images=np.arange(n * 2 * 2 * 3, dtype=np.uint8).reshape(n, 2, 2, 3),
            world_from_cam=poses,
            intrinsics=np.eye(3),
            meta={
                "split": np.array(["train", "train", "test", "ood", "test"]),
                "ood_family": np.array(["", "", "", "lighting", ""]),
                "distance_m": np.array([0.0, 0.0, 0.1, 2.0, 0.3]),
                "name": np.array([f"f{i}" for i in range(n)]),
            },
        )

    monkeypatch.setitem(__import__("sys").modules, "synth_scenes", types.SimpleNamespace(load_dataset=load_dataset))
    return calls


def test_split_selection_keeps_meta_and_images(fake_synth, tmp_path):
    (tmp_path / "room").mkdir()
    ds = load_pose_dataset("synthetic", tmp_path, "room", "test")
    assert fake_synth == [(tmp_path / "room", False)]
    assert ds.names == ("f2", "f4") and ds.scene == "room" and ds.split == "test"
    np.testing.assert_allclose(ds.world_from_cam[:, 0, 3], [2, 4])
    np.testing.assert_allclose(ds.meta["distance_m"], [0.1, 0.3])
    np.testing.assert_allclose(ds.intrinsics, np.eye(3))
    assert ds.camera_axes == "opengl" and "split" in ds.meta  # the OOD labels stay with the frames
    np.testing.assert_array_equal(ds.load_image(1), np.arange(60, dtype=np.uint8).reshape(5, 2, 2, 3)[4])
    ood = load_pose_dataset("synthetic", tmp_path, "room", "ood")
    assert list(ood.meta["ood_family"]) == ["lighting"]


def test_one_folder_per_split(fake_synth, tmp_path):
    (tmp_path / "room" / "ood").mkdir(parents=True)
    ds = load_pose_dataset("synthetic", tmp_path, "room", "ood")
    assert fake_synth == [(tmp_path / "room" / "ood", False)]
    assert len(ds) == 5  # the whole folder is the split


def test_unknown_split_and_missing_folder(fake_synth, tmp_path):
    (tmp_path / "room").mkdir()
    with pytest.raises(ValueError, match="single folder name"):
        load_pose_dataset("synthetic", tmp_path, "../room", "test")
    with pytest.raises(ValueError, match="available"):
        load_pose_dataset("synthetic", tmp_path, "room", "val")
    with pytest.raises(FileNotFoundError, match="hall"):
        load_pose_dataset("synthetic", tmp_path, "hall", "test")
