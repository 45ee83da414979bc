"""The synth_scenes wrapper (reloc/datasets/synthetic.py), on datasets that synth_scenes generates."""

from __future__ import annotations

import numpy as np
import pytest

from reloc.datasets import load_pose_dataset
from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset, load_dataset


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """root/room/test (4 frames) and root/room/ood (yaw levels 0 and 1 rad, 2 frames each): one folder per
    split, as synth_scenes writes them; root/hall: a test set in the scene's folder itself. 16 px."""
    root = tmp_path_factory.mktemp("synthetic")
    common = dict(family="corridor", size=16, progress=False)
    try:
        generate_dataset(GenerateConfig(split="test", frames=4, seed=1, out=root / "room" / "test", **common))
        generate_dataset(
            GenerateConfig(
                split="ood", ood="yaw", levels=(0.0, 1.0), frames=2, seed=2, out=root / "room" / "ood", **common
            )
        )
        generate_dataset(GenerateConfig(split="test", frames=3, seed=3, out=root / "hall", **common))
    except RenderingUnavailable as e:  # pragma: no cover - machines without GL
        pytest.skip(str(e))
    return root


def test_a_split_folder_is_the_dataset_with_its_poses_meta_and_images(root):
    ds = load_pose_dataset("synthetic", root, "room", "test")
    ref = load_dataset(root / "room" / "test")
    assert len(ds) == 4 and ds.scene == "room" and ds.split == "test" and ds.camera_axes == "opengl"
    assert ds.names == tuple(str(n) for n in ref.meta["name"])
    np.testing.assert_array_equal(ds.world_from_cam, ref.world_from_cam)  # camera-to-world, unchanged
    np.testing.assert_array_equal(ds.intrinsics, ref.intrinsics)
    assert ds.images is None  # read lazily from the files ...
    for i in range(len(ds)):
        np.testing.assert_array_equal(ds.load_image(i), ref.images[i])  # ... the generated pixels
    in_memory = load_pose_dataset("synthetic", root, "room", "test", in_memory=True)
    np.testing.assert_array_equal(in_memory.images, ref.images)


def test_the_ood_labels_stay_with_the_frames(root):
    ood = load_pose_dataset("synthetic", root, "room", "ood")
    ref = load_dataset(root / "room" / "ood", load_images=False)
    assert set(ood.meta["split"].astype(str)) == {"ood"} and set(ood.meta["ood_family"].astype(str)) == {"yaw"}
    for key in ("level", "distance_deg", "ood_family"):
        np.testing.assert_array_equal(ood.meta[key], ref.meta[key])
    assert sorted(set(ood.meta["level"].tolist())) == [0.0, 1.0]


def test_frames_of_a_scene_folder_are_selected_by_their_split(root):
    assert not (root / "hall" / "test").exists()  # no split folder: meta["split"] selects
    ds = load_pose_dataset("synthetic", root, "hall", "test")
    assert len(ds) == 3 and ds.split == "test"
    everything = load_pose_dataset("synthetic", root, "hall", None)
    assert len(everything) == 3 and everything.split == "all"
    with pytest.raises(ValueError, match=r"no frames with split 'train'; available: \['test'\]"):
        load_pose_dataset("synthetic", root, "hall", "train")


def test_bad_names_and_missing_folders(root):
    with pytest.raises(ValueError, match="single folder name"):
        load_pose_dataset("synthetic", root, "../room", "test")
    with pytest.raises(ValueError, match="single folder name"):
        load_pose_dataset("synthetic", root, "room", "../test")
    with pytest.raises(FileNotFoundError, match="lobby"):
        load_pose_dataset("synthetic", root, "lobby", "test")
