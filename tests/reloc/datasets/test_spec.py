"""DatasetSpec, open_dataset and the command-line dataset arguments (reloc/datasets/spec.py)."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from reloc.datasets import DatasetSpec, open_dataset, write_pose_file
from reloc.datasets.spec import add_dataset_arguments, spec_from_args


def test_spec_validates_without_touching_the_disk(tmp_path):
    spec = DatasetSpec("ceiling", str(tmp_path), "lab", "train")
    assert spec.kind == "vapor_ceiling" and spec.label == "vapor_ceiling:lab/train"
    assert spec.with_split("test").split == "test" and spec.name == "lab"
    assert DatasetSpec("posefile", str(tmp_path)).name == tmp_path.name
    with pytest.raises(ValueError, match="unknown dataset kind"):
        DatasetSpec("kitti", "x")
    with pytest.raises(ValueError, match="--scene must be a single folder name"):
        DatasetSpec("7scenes", "x", "../chess")
    with pytest.raises(ValueError, match="--split must be a single folder name"):
        DatasetSpec("7scenes", "x", "chess", "/etc")
    with pytest.raises(ValueError, match="valid options: layout"):
        DatasetSpec("7scenes", "x", "chess", options={"quaternion": "world_from_cam"})
    with pytest.raises(FileNotFoundError, match="--root"):
        DatasetSpec("7scenes", str(tmp_path / "nowhere"), "chess").check()
    with pytest.raises(FileNotFoundError, match="--scene chess"):
        DatasetSpec("7scenes", str(tmp_path), "chess").check()


def test_open_dataset_fits_images(tmp_path):
    (tmp_path / "s" / "test").mkdir(parents=True)
    for i in range(2):
        cv2.imwrite(str(tmp_path / "s" / "test" / f"{i}.png"), np.zeros((12, 20, 3), np.uint8))
    write_pose_file(tmp_path / "s" / "test" / "poses.txt", ["0.png", "1.png"], np.repeat(np.eye(4)[None], 2, 0))
    spec = DatasetSpec("posefile", str(tmp_path), "s", "test")
    assert open_dataset(spec).images is None
    assert open_dataset(spec, image_size=8).images.shape == (2, 8, 8, 3)


def parse(argv):
    p = argparse.ArgumentParser()
    p.add_argument("--data")
    add_dataset_arguments(p)
    return p.parse_args(argv)


def test_spec_from_args():
    assert spec_from_args(parse([]), "train") is None
    argv = ["--dataset", "cambridge", "--root", "r", "--scene", "ShopFacade"]
    spec = spec_from_args(parse([*argv, "--dataset-option", "quaternion=world_from_cam"]), "test")
    assert spec == DatasetSpec("cambridge", "r", "ShopFacade", "test", {"quaternion": "world_from_cam"})
    with pytest.raises(ValueError, match="--root, --scene need --dataset"):
        spec_from_args(parse(["--root", "r", "--scene", "s"]), "test")
    with pytest.raises(ValueError, match="needs --root"):
        spec_from_args(parse(["--dataset", "7scenes"]), "test")
    with pytest.raises(ValueError, match="not both"):
        spec_from_args(parse(["--data", "d", "--dataset", "7scenes", "--root", "r"]), "test")
    with pytest.raises(ValueError, match="KEY=VALUE"):
        spec_from_args(parse(["--dataset", "7scenes", "--root", "r", "--dataset-option", "layout"]), "test")
