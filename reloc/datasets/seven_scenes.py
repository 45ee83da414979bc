"""Microsoft 7-Scenes (Shotton et al., CVPR 2013), as downloaded and as VaPoR rearranges it.

Original layout (``layout="original"``)::

    <root>/<scene>/TrainSplit.txt           lines "sequence1", "sequence3", ...
    <root>/<scene>/TestSplit.txt
    <root>/<scene>/seq-01/frame-000000.color.png
    <root>/<scene>/seq-01/frame-000000.pose.txt
    ...

The download ships every ``seq-XX`` as a nested zip (``chess.zip`` holds ``chess/seq-01.zip``, ...);
unzip each in place. A listed sequence that is still zipped is reported as such.

VaPoR's rearrangement (``layout="vapor"``; its ``SevenScenes`` class reads ``<scene>/<split>/``, every
sub-folder a sequence, no split files)::

    <root>/<scene>/train/seq-01/frame-000000.color.png
    <root>/<scene>/train/seq-01/frame-000000.pose.txt
    <root>/<scene>/test/seq-03/...

``layout="auto"`` (the default) takes the original layout where the split file exists, else VaPoR's.

**Pose convention**: each ``frame-XXXXXX.pose.txt`` is a 4x4 homogeneous **camera-to-world** matrix
(row-major, whitespace separated), i.e. already ``world_from_cam``; it is used unchanged (checked to be
rigid). Camera axes: OpenCV (the Kinect camera of KinectFusion looks along +z).

Image names are ``seq-XX/frame-XXXXXX.color.png`` (relative to the scene folder, or to the split folder
in VaPoR's layout), as in the HR-APR and DSAC* prediction files. Frames are listed from the pose files,
so a tree without the colour images still loads (only reading an image needs them).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from reloc.datasets.paths import check_folder_name, image_path, read_text, scene_folder
from reloc.datasets.pose_dataset import RIGID_ATOL, PoseDataset
from reloc.datasets.pose_files import parse_floats
from reloc.geometry import check_world_from_cam

__all__ = ["SCENES", "SPLIT_FILES", "LAYOUTS", "load_seven_scenes", "read_pose_matrix"]

SCENES = ("chess", "fire", "heads", "office", "pumpkin", "redkitchen", "stairs")
SPLIT_FILES = {"train": "TrainSplit.txt", "test": "TestSplit.txt"}
LAYOUTS = ("auto", "original", "vapor")
_SEQUENCE = re.compile(r"sequence(\d+)", re.IGNORECASE)
LABEL = "7-Scenes"


def read_pose_matrix(path: str | os.PathLike) -> np.ndarray:
    """A 4x4 whitespace-separated matrix file -> (4, 4) float64; ``ValueError`` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pose file not found: {path}")
    tokens = read_text(path).split()
    if len(tokens) != 16:
        raise ValueError(f"{path}: expected a 4x4 matrix (16 numbers), got {len(tokens)} values")
    T = np.asarray(parse_floats(tokens, path, 1), dtype=np.float64).reshape(4, 4)
    check_world_from_cam(T[None], str(path), atol=RIGID_ATOL)  # camera-to-world as stored: rigid
    return T


def _split_sequences(split_file: Path) -> list[str]:
    seqs = []
    for lineno, line in enumerate(read_text(split_file).split("\n"), start=1):
        if not line.strip():
            continue
        m = _SEQUENCE.fullmatch(line.strip())
        if m is None:
            raise ValueError(f"{split_file}:{lineno}: expected 'sequenceN', got {line.strip()[:40]!r}")
        seqs.append(f"seq-{int(m.group(1)):02d}")
    return seqs


def _original_sequences(scene_dir: Path, split: str) -> list[Path]:
    split_file = scene_dir / SPLIT_FILES[split]
    if not split_file.is_file():
        raise FileNotFoundError(f"{LABEL} split file not found: {split_file}")
    out = []
    for seq in _split_sequences(split_file):
        seq_dir = scene_dir / seq
        if not seq_dir.is_dir():
            zipped = scene_dir / f"{seq}.zip"
            if zipped.is_file():
                raise FileNotFoundError(
                    f"{LABEL} sequence {seq} (listed in {split_file.name}) is still zipped: the 7-Scenes download "
                    f"ships each seq-XX as a nested zip; unzip {zipped} in {scene_dir}"
                )
            raise FileNotFoundError(f"{LABEL} sequence listed in {split_file.name} not found: {seq_dir}")
        out.append(seq_dir)
    return out


def _vapor_sequences(split_dir: Path) -> list[Path]:
    seqs = sorted(p for p in split_dir.iterdir() if p.is_dir() and any(p.glob("frame-*.pose.txt")))
    if not seqs:
        zipped = sorted(p.name for p in split_dir.glob("seq-*.zip"))
        hint = f" ({', '.join(zipped)} still zipped: unzip them in place)" if zipped else ""
        raise FileNotFoundError(f"{LABEL}: no seq-XX folders with frame-*.pose.txt under {split_dir}{hint}")
    return seqs


def load_seven_scenes(
    root: str | os.PathLike, scene: str | None, split: str = "test", *, layout: str = "auto"
) -> PoseDataset:
    """Load one split of one 7-Scenes scene (original or VaPoR layout, see the module docstring).
    -> :class:`PoseDataset` (world_from_cam (N, 4, 4))."""
    if layout not in LAYOUTS:
        raise ValueError(f"7-Scenes option layout must be one of {list(LAYOUTS)}, got {layout!r}")
    check_folder_name(split, f"{LABEL} split")
    if split not in SPLIT_FILES:
        raise ValueError(f"{LABEL} split must be one of {sorted(SPLIT_FILES)}, got {split!r}")
    scene_dir = scene_folder(root, scene, LABEL)
    split_file, split_dir = scene_dir / SPLIT_FILES[split], scene_dir / split
    if layout == "auto":
        if split_file.is_file():
            layout = "original"
        elif split_dir.is_dir():
            layout = "vapor"
        else:
            raise FileNotFoundError(
                f"{LABEL} {scene_dir}: neither the split file {split_file.name} (original layout) nor a "
                f"{split}/ folder (VaPoR's layout) is there"
            )
    if layout == "original":
        base, seq_dirs = scene_dir, _original_sequences(scene_dir, split)
    else:
        if not split_dir.is_dir():
            raise FileNotFoundError(f"{LABEL} split folder not found: {split_dir}")
        base, seq_dirs = split_dir, _vapor_sequences(split_dir)
    names, paths, poses = [], [], []
    for seq_dir in seq_dirs:
        for pose_path in sorted(seq_dir.glob("frame-*.pose.txt")):
            name = f"{seq_dir.name}/{pose_path.name[: -len('.pose.txt')]}.color.png"
            names.append(name)
            paths.append(image_path(base, name, source=str(pose_path)))
            poses.append(read_pose_matrix(pose_path))  # camera-to-world as stored
    if not poses:
        raise ValueError(f"{LABEL} {scene_dir} ({split}): no frame-*.pose.txt files in {[p.name for p in seq_dirs]}")
    return PoseDataset(
        names,
        np.stack(poses),
        scene=scene_dir.name,
        split=split,
        image_paths=paths,
        kind="7scenes",
        camera_axes="opencv",
    )
