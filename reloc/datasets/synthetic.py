"""Procedural scenes of :mod:`synth_scenes`, as a :class:`PoseDataset`.

``synth_scenes.load_dataset(dir)`` returns a ``SynthDataset`` with ``images`` uint8 (N, H, W, 3),
``world_from_cam`` (N, 4, 4), ``intrinsics`` and ``meta``, a dict of per-frame arrays (``split``,
``ood_family``, ``level``, ``distance_m``, ``distance_deg``, ``name``, ...) and ``image_paths``.

**Pose convention**: ``world_from_cam`` already (camera-to-world); used unchanged. Camera axes:
OpenGL (x right, y up, looking along -z; ``docs/synth_scenes.md``). The per-frame meta arrays are kept
in :attr:`PoseDataset.meta` (so the evaluation's per-OOD-axis labels work), the intrinsics in
:attr:`PoseDataset.intrinsics`; image names are ``meta["name"]`` (the dataset's own ``poses.txt``
names, which ``synth_scenes.load_dataset`` resolves inside the folder).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np

from reloc.datasets.paths import check_folder_name
from reloc.datasets.pose_dataset import PoseDataset

__all__ = ["load_synthetic"]


def _load_dataset_fn():
    try:
        module = importlib.import_module("synth_scenes")
        return module.load_dataset
    except (ImportError, AttributeError) as e:
        raise ImportError(
            "synthetic datasets need synth_scenes.load_dataset (part of this project: "
            "pip install -e . from the repository root)"
        ) from e


def load_synthetic(
    root: str | os.PathLike, scene: str | None = None, split: str | None = "test", *, in_memory: bool = False
) -> PoseDataset:
    """Load a ``synth_scenes`` dataset folder as a :class:`PoseDataset`.

    The folder is ``root/scene/split`` if that is a dataset (``synth_scenes`` writes one folder per
    split), else ``root/scene`` (or ``root`` without a scene), whose frames are then selected by
    ``meta["split"] == split``; ``split=None`` or ``"all"`` keeps every frame. Images are read
    lazily from their files unless ``in_memory`` (or the loader gives no paths).
    """
    root = Path(root)
    if scene is not None:
        check_folder_name(scene, "synthetic scene")
    if split not in (None, "all"):
        check_folder_name(split, "synthetic split")
    directory = root / scene if scene else root
    if not directory.is_dir():
        raise FileNotFoundError(f"synthetic dataset folder not found: {directory}")
    whole_folder = split not in (None, "all") and (directory / split).is_dir()
    if whole_folder:
        directory = directory / split
    load_dataset = _load_dataset_fn()
    try:
        data = load_dataset(directory, load_images=in_memory)
    except TypeError:  # a loader without the load_images switch
        data = load_dataset(directory)
    world_from_cam = np.asarray(data.world_from_cam, dtype=np.float64)
    n = world_from_cam.shape[0]
    meta = {k: np.asarray(v) for k, v in dict(getattr(data, "meta", {}) or {}).items()}
    intrinsics = getattr(data, "intrinsics", None)
    names = [str(x) for x in meta["name"]] if "name" in meta else [f"{i:06d}" for i in range(n)]
    images = getattr(data, "images", None)
    paths = list(getattr(data, "image_paths", None) or []) or None
    dataset = PoseDataset(
        names,
        world_from_cam,
        scene=scene or directory.name,
        split=split if split not in (None, "all") else "all",
        image_paths=paths,
        images=None if images is None else np.asarray(images),
        meta=meta,
        kind="synthetic",
        intrinsics=None if intrinsics is None else np.asarray(intrinsics, dtype=np.float64),
        camera_axes="opengl",
    )
    if split in (None, "all") or whole_folder:
        return dataset
    if "split" not in meta:
        raise ValueError(f"{directory}: dataset has no meta['split']; pass split=None to load every frame")
    splits = meta["split"].astype(str)
    if split not in set(splits):
        raise ValueError(f"{directory}: no frames with split {split!r}; available: {sorted(set(splits.tolist()))}")
    return dataset.subset(splits == split)
