"""Folder names checked, names read from dataset files resolved inside the dataset (reloc/datasets/paths.py)."""

from __future__ import annotations

import os

import pytest

from reloc.datasets.paths import UnsafePathError, check_folder_name, find_folder, image_path, scene_folder


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", "../x", "a\\b", "x\0", None, 3])
def test_folder_names_are_single_components(name):
    with pytest.raises(ValueError, match="--scene must be a single folder name"):
        check_folder_name(name, "--scene")


def test_find_folder_up_to_case(tmp_path):
    (tmp_path / "Train").mkdir()
    assert find_folder(tmp_path, "train") is None
    assert find_folder(tmp_path, "train", ignore_case=True) == tmp_path / "Train"
    assert find_folder(tmp_path, "Train") == tmp_path / "Train"
    assert find_folder(tmp_path, "test", ignore_case=True) is None


def test_scene_folder_errors(tmp_path):
    (tmp_path / "chess").mkdir()
    (tmp_path / ".cache").mkdir()
    assert scene_folder(tmp_path, "chess", "7-Scenes") == tmp_path / "chess"
    with pytest.raises(FileNotFoundError, match=r"7-Scenes scene not found: .*fire; scenes there: chess$"):
        scene_folder(tmp_path, "fire", "7-Scenes")
    with pytest.raises(FileNotFoundError, match="7-Scenes root not found"):
        scene_folder(tmp_path / "nowhere", "chess", "7-Scenes")
    with pytest.raises(ValueError, match="needs a scene"):
        scene_folder(tmp_path, None, "7-Scenes")


@pytest.mark.parametrize(
    "name, why",
    [("/etc/passwd", "absolute"), ("a/../../x.png", "'..'"), ("C:/x.png", "absolute"), ("a\\b.png", "backslash")],
)
def test_image_names_stay_inside(tmp_path, name, why):
    with pytest.raises(UnsafePathError, match=rf"split.txt:3: refusing image name .* {why}"):
        image_path(tmp_path, name, "split.txt:3")
    assert isinstance(UnsafePathError("x"), ValueError)


def test_symlinks_leaving_the_folder_are_refused_but_a_symlinked_scene_is_fine(tmp_path):
    data = tmp_path / "disk" / "chess"
    (data / "seq-01").mkdir(parents=True)
    (tmp_path / "root").mkdir()
    os.symlink(data, tmp_path / "root" / "chess")  # the scene folder lives on another disk
    scene = scene_folder(tmp_path / "root", "chess", "7-Scenes")
    assert image_path(scene, "seq-01/frame-000000.color.png", "x") == scene / "seq-01" / "frame-000000.color.png"
    os.symlink(tmp_path, data / "seq-01" / "up")
    with pytest.raises(UnsafePathError, match="symlink"):
        image_path(scene, "seq-01/up/secret.png", "poses.txt:1")
