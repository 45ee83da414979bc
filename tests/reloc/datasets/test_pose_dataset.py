"""The PoseDataset container: validation, a torch Dataset / DataLoader source, resizing (pose_dataset.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from reloc.datasets import PoseDataset


def eye(n):
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, 0, 3] = np.arange(n)
    return poses


def test_pose_dataset_validates():
    poses = eye(2)
    ds = PoseDataset(["a", "b"], poses, scene="s", split="test", meta={"level": [0, 1]})
    assert len(ds) == 2 and ds.index("b") == 1 and ds.centres_world.shape == (2, 3)
    assert ds.subset([1]).names == ("b",) and ds.intrinsics is None
    with pytest.raises(ValueError, match=r"not unique in s/test: \['a'\]"):
        PoseDataset(["a", "a"], poses, scene="s", split="test")
    with pytest.raises(ValueError, match="shape"):
        PoseDataset(["a"], np.eye(4), scene="s", split="test")
    with pytest.raises(ValueError, match="meta"):
        PoseDataset(["a", "b"], poses, scene="s", split="test", meta={"level": [0]})
    bad = poses.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        PoseDataset(["a", "b"], bad, scene="s", split="test")
    bad = poses.copy()
    bad[1, :3, :3] *= 1.1  # not a rotation
    with pytest.raises(ValueError, match=r"world_from_cam of s/test.*\[1\]"):
        PoseDataset(["a", "b"], bad, scene="s", split="test")
    with pytest.raises(ValueError, match="focal"):
        PoseDataset(["a", "b"], poses, scene="s", split="test", intrinsics=np.diag([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="camera_axes"):
        PoseDataset(["a", "b"], poses, scene="s", split="test", camera_axes="directx")
    with pytest.raises(KeyError, match="'c'"):
        ds.index("c")
    with pytest.raises(IndexError):
        ds[2]


def test_lazy_images_and_a_dataloader_source(tmp_path):
    n = 5
    paths = []
    for i in range(n):
        img = np.full((6, 8, 3), (10 * i, 0, 255), np.uint8)  # BGR on disk
        paths.append(tmp_path / f"{i}.png")
        cv2.imwrite(str(paths[-1]), img)
    ds = PoseDataset([f"{i}.png" for i in range(n)], eye(n), scene="s", split="train", image_paths=paths)
    assert isinstance(ds, torch.utils.data.Dataset)
    image, pose, i = ds[3]
    assert image.dtype == np.uint8 and image.shape == (6, 8, 3) and i == 3
    np.testing.assert_array_equal(image[0, 0], [255, 0, 30])  # read as RGB
    np.testing.assert_allclose(pose, eye(n)[3])
    batches = list(DataLoader(ds, batch_size=2, shuffle=False))
    assert [len(b[2]) for b in batches] == [2, 2, 1]
    images, world_from_cam, index = batches[1]
    assert images.dtype == torch.uint8 and images.shape == (2, 6, 8, 3)
    assert world_from_cam.dtype == torch.float64 and world_from_cam.shape == (2, 4, 4)
    assert index.tolist() == [2, 3]
    torch.testing.assert_close(world_from_cam, torch.from_numpy(eye(n)[2:4]))
    chw = ds.with_transform(lambda im: torch.from_numpy(im).permute(2, 0, 1).float() / 255)
    images, _, _ = next(iter(DataLoader(chw, batch_size=5)))
    assert images.shape == (5, 3, 6, 8) and images.dtype == torch.float32
    assert ds.transform is None  # the original is unchanged


def test_resized_keeps_poses_and_moves_intrinsics(tmp_path):
    n = 3
    imgs = np.zeros((n, 20, 40, 3), np.uint8)
    imgs[:, :, 20:] = 200  # right half bright: stays in the right half of the central square
    K = np.array([[30.0, 0, 19.5], [0, 30.0, 9.5], [0, 0, 1]])
    ds = PoseDataset(["a", "b", "c"], eye(n), scene="s", split="test", images=imgs, intrinsics=K)
    small = ds.resized(10)
    assert small.images.shape == (n, 10, 10, 3) and small.names == ds.names
    np.testing.assert_allclose(small.world_from_cam, ds.world_from_cam)
    assert small.images[:, :, :4].max() < 60 and small.images[:, :, 6:].min() > 150
    # 40 x 20 -> 20 x 10 (scale 1/2), then 5 columns cropped on the left: the principal point stays central
    np.testing.assert_allclose(small.intrinsics, [[15, 0, 4.5], [0, 15, 4.5], [0, 0, 1]])
    assert ds.resized(10).resized(10).images is not None
    with pytest.raises(ValueError, match="size"):
        ds.resized(0)


def test_every_subsamples_evenly():
    ds = PoseDataset([str(i) for i in range(10)], eye(10), scene="s", split="train")
    assert ds.every(4).names == ("0", "3", "6", "9")
    assert ds.every(None) is ds and ds.every(20) is ds
