"""The on-disk dataset format (reader side) and :class:`SynthDataset`.

A dataset directory holds ``images/000000.png`` ..., ``poses.txt`` (see ``posefile``; image
names are paths relative to the dataset directory, the same strings as ``meta["name"]``),
optionally ``depth/000000.png`` (16-bit, millimetres, 0 = no hit), ``manifest.json`` (a
directory without a complete manifest is not a dataset) and ``checksums.sha256``, written last:
the SHA-256 of every other file, in ``sha256sum`` format, checked by :func:`verify_dataset`
(``synth-scenes verify DIR``). The format is documented in ``docs/synth_scenes.md``. Datasets are untrusted input: every name is resolved
inside the dataset directory (see ``safe_io``) and the manifest's shape is checked.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import cv2
import numpy as np

from .config import SceneConfig
from .posefile import read_pose_file
from .safe_io import atomic_write_text, file_sha256, read_text, resolve_inside

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MANIFEST",
    "POSES",
    "CHECKSUMS",
    "IMAGES_DIR",
    "DEPTH_DIR",
    "DEPTH_SCALE_M",
    "SynthDataset",
    "load_dataset",
    "read_manifest",
    "read_png_rgb",
    "read_png_depth",
    "META_KEYS",
    "EFFECT_META",
    "write_checksums",
    "verify_dataset",
    "DatasetCheck",
]

FORMAT_NAME = "synth_scenes.dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
POSES = "poses.txt"
CHECKSUMS = "checksums.sha256"
_CHECKSUM_LINE = re.compile(r"([0-9a-f]{64}) [ *](.+)")
IMAGES_DIR = "images"
DEPTH_DIR = "depth"
DEPTH_SCALE_M = 0.001  # depth PNG unit: millimetres
MAX_IMAGE_SIDE = 65536  # the largest width / height a manifest may declare
_FLOAT_MAX = sys.float_info.max

META_KEYS = ("name", "split", "ood_family", "level", "distance_m", "distance_deg", "light_scale", "ood_distance")
_META_DTYPES = {"level": float, "distance_m": float, "distance_deg": float, "light_scale": float, "ood_distance": float}
EFFECT_META = {"effect": "none", "effect_level": 0.0, "effect_seed": 0}
"""Optional per-frame fields -> their default: a frame's image effect, its level and seed
(:class:`~synth_scenes.image_ood.RenderConditions`). Written only for frames of an image OOD family;
older manifests and the other frames lack them and read as the defaults (no effect)."""
_EFFECT_DTYPES = {"effect": object, "effect_level": float, "effect_seed": np.int64}


@dataclass
class SynthDataset:
    """A loaded dataset.

    ``images`` uint8 (N, H, W, 3) (``None`` with ``load_images=False``), ``world_from_cam``
    float64 (N, 4, 4) (exact, from the manifest), ``intrinsics`` (3, 3), ``meta``: per-frame
    arrays (``name``, ``split``, ``ood_family``, ``level``, ``distance_m``, ``distance_deg``,
    ``light_scale``, ``ood_distance``, and :data:`EFFECT_META`: ``effect``, ``effect_level``,
    ``effect_seed``), ``scene_config``, ``manifest`` (the parsed JSON),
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


def _frame_error(path: Path, i: int, what: str) -> ValueError:
    return ValueError(f"{path}: frame {i}: {what}")


def _is_number(v: Any) -> bool:  # an int beyond a float's range is none: it does not convert
    return isinstance(v, (int, float)) and not isinstance(v, bool) and (isinstance(v, float) or abs(v) <= _FLOAT_MAX)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_matrix(v: Any, shape: tuple[int, int]) -> bool:
    return (
        isinstance(v, list)
        and len(v) == shape[0]
        and all(isinstance(r, list) and len(r) == shape[1] and all(_is_number(x) for x in r) for r in v)
    )


def _check_frames(path: Path, frames: list) -> None:
    for i, f in enumerate(frames):
        if not isinstance(f, dict):
            raise _frame_error(path, i, f"record must be an object, got {type(f).__name__}")
        missing = [k for k in (*META_KEYS, "world_from_cam") if k not in f]
        if missing:
            raise _frame_error(path, i, f"missing keys {missing}")
        for k in ("name", "split", "ood_family"):
            if not isinstance(f[k], str):
                raise _frame_error(path, i, f"{k} must be a string, got {f[k]!r}")
        for k, _ in _META_DTYPES.items():
            if not _is_number(f[k]):
                raise _frame_error(path, i, f"{k} must be a number, got {f[k]!r}")
        if not _check_matrix(f["world_from_cam"], (4, 4)):
            raise _frame_error(path, i, "world_from_cam must be a 4x4 list of numbers")
        if not isinstance(f.get("effect", ""), str):
            raise _frame_error(path, i, f"effect must be a string, got {f['effect']!r}")
        if not _is_number(f.get("effect_level", 0.0)):
            raise _frame_error(path, i, f"effect_level must be a number, got {f['effect_level']!r}")
        seed = f.get("effect_seed", 0)
        if not (_is_int(seed) and 0 <= seed < 2**63):
            raise _frame_error(path, i, f"effect_seed must be an integer in [0, 2**63), got {seed!r}")


def read_manifest(root: str | os.PathLike) -> dict[str, Any]:
    """Parse and validate ``root/manifest.json``: UTF-8 JSON object of this format and version,
    complete, with well-formed frame records. ``ValueError`` names the file (and the line or
    frame) for anything else; ``FileNotFoundError`` for a missing directory."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"dataset directory not found: {root}")
    if not root.is_dir():
        raise ValueError(f"not a dataset directory: {root}")
    path = root / MANIFEST
    if not path.is_file():
        raise ValueError(f"{root} is not a synth_scenes dataset: no {MANIFEST} (incomplete or interrupted write?)")
    text = read_text(path)
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}:{exc.lineno}: invalid JSON ({exc.msg} at column {exc.colno})") from None
    except RecursionError:  # the JSON scanner recurses once per nesting level
        raise ValueError(f"{path}: invalid JSON (nested too deeply)") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ValueError(f"{path}: invalid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{path}: not a {FORMAT_NAME} manifest (a JSON {_json_type(manifest)}, not an object)")
    if manifest.get("format") != FORMAT_NAME:
        raise ValueError(f"{path}: not a {FORMAT_NAME} manifest (format={manifest.get('format')!r})")
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"{path}: unsupported format version {manifest.get('version')!r}; this reader reads {FORMAT_VERSION}"
        )
    if manifest.get("complete") is not True:
        raise ValueError(f"{path}: dataset is incomplete (no completion marker)")
    frames = manifest.get("frames")
    n = manifest.get("num_frames")
    if not isinstance(frames, list) or not _is_int(n) or len(frames) != n:
        raise ValueError(
            f"{path}: incomplete dataset: {n} frames declared, "
            f"{len(frames) if isinstance(frames, list) else 'no'} records"
        )
    for key in ("width", "height"):
        if not _is_int(manifest.get(key)) or not 1 <= manifest[key] <= MAX_IMAGE_SIDE:
            raise ValueError(
                f"{path}: {key} must be a positive integer (at most {MAX_IMAGE_SIDE}), got {manifest.get(key)!r}"
            )
    if not _check_matrix(manifest.get("intrinsics"), (3, 3)):
        raise ValueError(f"{path}: intrinsics must be a 3x3 list of numbers")
    if not isinstance(manifest.get("scene"), dict):
        raise ValueError(f"{path}: scene must be an object (a SceneConfig), got {manifest.get('scene')!r}")
    if not isinstance(manifest.get("depth", False), bool):
        raise ValueError(f"{path}: depth must be true or false, got {manifest.get('depth')!r}")
    _check_frames(path, frames)
    return manifest


def _json_type(v: Any) -> str:
    return {list: "array", str: "string", bool: "boolean", type(None): "null"}.get(type(v), "number")


def load_dataset(root: str | os.PathLike, load_images: bool = True) -> SynthDataset:
    """Load a dataset written by :func:`synth_scenes.generate_dataset`.

    Raises ``FileNotFoundError`` for a missing directory and ``ValueError`` for a missing or
    invalid manifest, wrong format version, an incomplete dataset, a missing image, or an image
    name (manifest or ``poses.txt``) that is absolute, contains ``..`` or resolves outside
    ``root`` (:class:`~synth_scenes.safe_io.UnsafePathError`). With ``load_images=False`` only
    poses, intrinsics and metadata are read (image files are still checked to exist).
    """
    root = Path(root)
    manifest = read_manifest(root)
    mpath = root / MANIFEST
    frames = manifest["frames"]
    n = len(frames)
    paths = [resolve_inside(root, f["name"], source=f"{mpath}: frame {i}") for i, f in enumerate(frames)]
    try:
        scene_config = SceneConfig.from_dict(manifest["scene"])
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{mpath}: invalid scene ({exc})") from None
    poses = np.array([f["world_from_cam"] for f in frames], dtype=np.float64).reshape(n, 4, 4)
    meta = {k: np.array([f[k] for f in frames], dtype=_META_DTYPES.get(k, object)) for k in META_KEYS}
    for k, default in EFFECT_META.items():
        meta[k] = np.array([f.get(k, default) for f in frames], dtype=_EFFECT_DTYPES[k])
    for k in ("name", "split", "ood_family", "effect"):
        meta[k] = meta[k].astype(str)
    if not (root / POSES).is_file():
        raise ValueError(f"{root} is incomplete: no {POSES}")
    names, file_poses = read_pose_file(root / POSES, root=root)
    if names != list(meta["name"]):
        raise ValueError(f"{root}: {POSES} image names do not match the manifest frames")
    if not np.allclose(file_poses, poses, atol=1e-6):
        raise ValueError(f"{root}: {POSES} disagrees with the manifest poses")
    for p in paths:
        if not p.is_file():
            raise ValueError(f"{root} is incomplete: missing image {p.relative_to(root)}")
    W, H = int(manifest["width"]), int(manifest["height"])
    images = depth = None
    if load_images:  # the arrays are allocated once an image of the declared size was read, not before
        images = np.empty((0, H, W, 3), np.uint8)
        for i, p in enumerate(paths):
            img = read_png_rgb(p)
            if img.shape != (H, W, 3):
                raise ValueError(f"{p}: image shape {img.shape} != manifest {(H, W, 3)}")
            if i == 0:
                images = np.empty((n, H, W, 3), np.uint8)
            images[i] = img
        if manifest.get("depth"):
            depth = np.empty((0, H, W), np.float32)
            for i, nm in enumerate(meta["name"]):
                dp = resolve_inside(root, f"{DEPTH_DIR}/{PurePosixPath(nm).name}", source=f"{mpath}: frame {i} depth")
                d = read_png_depth(dp)
                if d.shape != (H, W):
                    raise ValueError(f"{dp}: depth shape {d.shape} != {(H, W)}")
                if i == 0:
                    depth = np.empty((n, H, W), np.float32)
                depth[i] = d
    return SynthDataset(
        root=root,
        images=images,
        world_from_cam=poses,
        intrinsics=np.array(manifest["intrinsics"], dtype=np.float64).reshape(3, 3),
        meta=meta,
        scene_config=scene_config,
        manifest=manifest,
        depth=depth,
        image_paths=paths,
    )


# ---------------------------------------------------------------------- checksums


def write_checksums(root: str | os.PathLike, sha256: Mapping[str, str]) -> Path:
    """Write ``root/checksums.sha256`` atomically: ``<sha256>  <name>`` per file, sorted by name
    (``sha256sum`` format: ``cd DIR && sha256sum -c checksums.sha256`` checks it too)."""
    lines = "".join(f"{sha256[name]}  {name}\n" for name in sorted(sha256))
    return atomic_write_text(Path(root) / CHECKSUMS, lines)


@dataclass(frozen=True)
class DatasetCheck:
    """An intact dataset (:func:`verify_dataset`): ``files`` checked, their ``size`` in bytes, and the
    ``unlisted`` files found beside them (e.g. ``preview.html``), which the checksums do not cover."""

    root: Path
    files: int
    size: int
    unlisted: list[str]


def verify_dataset(root: str | os.PathLike) -> DatasetCheck:
    """Check every file listed in ``root/checksums.sha256`` against its SHA-256, and that the list
    covers the manifest, ``poses.txt`` and every frame's images.

    Raises ``FileNotFoundError`` for a missing directory and ``ValueError`` (one line naming the
    first missing, damaged or unlisted file) otherwise.
    """
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"dataset directory not found: {root}")
    if not root.is_dir():
        raise ValueError(f"not a dataset directory: {root}")
    path = root / CHECKSUMS
    if not path.is_file():
        raise ValueError(
            f"{root}: no {CHECKSUMS} (not a finished synth_scenes dataset, or one written before checksums)"
        )
    listed: dict[str, str] = {}
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        m = _CHECKSUM_LINE.fullmatch(line)
        if m is None:
            raise ValueError(f"{path}:{lineno}: not a '<sha256>  <name>' line: {line[:80]!r}")
        sha, name = m.groups()
        resolve_inside(root, name, source=f"{path}:{lineno}")
        if name in listed:
            raise ValueError(f"{path}:{lineno}: {name} is listed twice")
        listed[name] = sha
    size = 0
    for name, sha in listed.items():
        f = root / name
        if not f.is_file():
            raise ValueError(f"{root}: {name} is missing (listed in {CHECKSUMS})")
        if file_sha256(f) != sha:
            raise ValueError(
                f"{root}: {name} is damaged: its SHA-256 does not match {CHECKSUMS} ({f.stat().st_size} bytes)"
            )
        size += f.stat().st_size
    manifest = read_manifest(root)
    expected = [MANIFEST, POSES] + [fr["name"] for fr in manifest["frames"]]
    if manifest.get("depth"):
        expected += [f"{DEPTH_DIR}/{PurePosixPath(fr['name']).name}" for fr in manifest["frames"]]
    uncovered = next((name for name in expected if name not in listed), None)
    if uncovered is not None:
        raise ValueError(f"{root}: {uncovered} is not listed in {CHECKSUMS}")
    unlisted = sorted(
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and p != path and p.relative_to(root).as_posix() not in listed
    )
    return DatasetCheck(root, len(listed), size, unlisted)
