"""The on-disk dataset format (reader side) and :class:`SynthDataset`.

A dataset directory holds ``images/000000.png`` ..., ``poses.txt`` (see ``posefile``; image
names are paths relative to the dataset directory, the same strings as ``meta["name"]``),
optionally ``depth/000000.png`` (16-bit, millimetres, 0 = no hit), and ``manifest.json``,
written last: a directory without a complete manifest is not a dataset. The format is
documented in ``docs/synth_scenes.md``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .config import SceneConfig
from .posefile import read_pose_file

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MANIFEST",
    "POSES",
    "IMAGES_DIR",
    "DEPTH_DIR",
    "DEPTH_SCALE_M",
    "SynthDataset",
    "load_dataset",
    "read_manifest",
    "read_png_rgb",
    "read_png_depth",
    "META_KEYS",
]

FORMAT_NAME = "synth_scenes.dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
POSES = "poses.txt"
IMAGES_DIR = "images"
DEPTH_DIR = "depth"
DEPTH_SCALE_M = 0.001  # depth PNG unit: millimetres

META_KEYS = ("name", "split", "ood_family", "level", "distance_m", "distance_deg", "light_scale", "ood_distance")
_META_DTYPES = {"level": float, "distance_m": float, "distance_deg": float, "light_scale": float, "ood_distance": float}


@dataclass
class SynthDataset:
    """A loaded dataset.

    ``images`` uint8 (N, H, W, 3) (``None`` with ``load_images=False``), ``world_from_cam``
    float64 (N, 4, 4) (exact, from the manifest), ``intrinsics`` (3, 3), ``meta``: per-frame
    arrays (``name``, ``split``, ``ood_family``, ``level``, ``distance_m``, ``distance_deg``,
    ``light_scale``, ``ood_distance``), ``scene_config``, ``manifest`` (the parsed JSON),
    ``depth`` float32 (N, H, W) metres when the dataset has depth and images were loaded.
    """

    root: Path
    images: np.ndarray | None
    world_from_cam: np.ndarray
    intrinsics: np.ndarray
    meta: dict[str, np.ndarray]
    scene_config: SceneConfig
    manifest: dict[str, Any]
    depth: np.ndarray | None = None
    image_paths: list[Path] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.world_from_cam)

    @property
    def width(self) -> int:
        return int(self.manifest["width"])

    @property
    def height(self) -> int:
        return int(self.manifest["height"])


def read_png_rgb(path: Path) -> np.ndarray:
    """An RGB uint8 (H, W, 3) image; ``ValueError`` if missing or unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"missing or unreadable image: {path}")
    return np.ascontiguousarray(img[..., ::-1])


def read_png_depth(path: Path) -> np.ndarray:
    """Depth float32 (H, W) in metres from a 16-bit millimetre PNG."""
    d = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if d is None or d.dtype != np.uint16 or d.ndim != 2:
        raise ValueError(f"missing or invalid 16-bit depth image: {path}")
    return d.astype(np.float32) * np.float32(DEPTH_SCALE_M)


def read_manifest(root: str | os.PathLike) -> dict[str, Any]:
    """Parse and validate ``root/manifest.json`` (format, version, completeness)."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"dataset directory not found: {root}")
    if not root.is_dir():
        raise ValueError(f"not a dataset directory: {root}")
    path = root / MANIFEST
    if not path.is_file():
        raise ValueError(f"{root} is not a synth_scenes dataset: no {MANIFEST} (incomplete or interrupted write?)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: invalid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise ValueError(f"{path}: not a {FORMAT_NAME} manifest (format={manifest.get('format')!r})")
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"{path}: unsupported format version {manifest.get('version')!r}; this reader reads {FORMAT_VERSION}"
        )
    if manifest.get("complete") is not True:
        raise ValueError(f"{path}: dataset is incomplete (no completion marker)")
    frames = manifest.get("frames")
    if not isinstance(frames, list) or len(frames) != manifest.get("num_frames"):
        raise ValueError(
            f"{path}: incomplete dataset: {manifest.get('num_frames')} frames declared, "
            f"{len(frames) if isinstance(frames, list) else 'no'} records"
        )
    return manifest


def load_dataset(root: str | os.PathLike, load_images: bool = True) -> SynthDataset:
    """Load a dataset written by :func:`synth_scenes.generate_dataset`.

    Raises ``FileNotFoundError`` for a missing directory and ``ValueError`` for a missing or
    invalid manifest, wrong format version, an incomplete dataset, or a missing image.
    With ``load_images=False`` only poses, intrinsics and metadata are read (image files are
    still checked to exist).
    """
    root = Path(root)
    manifest = read_manifest(root)
    frames = manifest["frames"]
    n = len(frames)
    try:
        poses = np.array([f["world_from_cam"] for f in frames], dtype=np.float64).reshape(n, 4, 4)
        meta = {k: np.array([f[k] for f in frames], dtype=_META_DTYPES.get(k, object)) for k in META_KEYS}
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{root / MANIFEST}: malformed frame records ({exc!r})") from None
    for k in ("name", "split", "ood_family"):
        meta[k] = meta[k].astype(str)
    names, file_poses = read_pose_file(root / POSES) if (root / POSES).is_file() else (None, None)
    if names is None:
        raise ValueError(f"{root} is incomplete: no {POSES}")
    if names != list(meta["name"]):
        raise ValueError(f"{root}: {POSES} image names do not match the manifest frames")
    if not np.allclose(file_poses, poses, atol=1e-6):
        raise ValueError(f"{root}: {POSES} disagrees with the manifest poses")
    paths = [root / nm for nm in meta["name"]]
    for p in paths:
        if not p.is_file():
            raise ValueError(f"{root} is incomplete: missing image {p.relative_to(root)}")
    W, H = int(manifest["width"]), int(manifest["height"])
    images = depth = None
    if load_images:
        images = np.empty((n, H, W, 3), np.uint8)
        for i, p in enumerate(paths):
            img = read_png_rgb(p)
            if img.shape != (H, W, 3):
                raise ValueError(f"{p}: image shape {img.shape} != manifest {(H, W, 3)}")
            images[i] = img
        if manifest.get("depth"):
            depth = np.empty((n, H, W), np.float32)
            for i, nm in enumerate(meta["name"]):
                dp = root / DEPTH_DIR / Path(nm).name
                d = read_png_depth(dp)
                if d.shape != (H, W):
                    raise ValueError(f"{dp}: depth shape {d.shape} != {(H, W)}")
                depth[i] = d
    return SynthDataset(
        root=root,
        images=images,
        world_from_cam=poses,
        intrinsics=np.array(manifest["intrinsics"], dtype=np.float64).reshape(3, 3),
        meta=meta,
        scene_config=SceneConfig.from_dict(manifest["scene"]),
        manifest=manifest,
        depth=depth,
        image_paths=paths,
    )
