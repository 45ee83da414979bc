"""Rendering a set of planned frames into a directory, one atomically written file at a time.

This is the unit every executor runs: the in-process loop renders straight into the partial
dataset directory, a shard (``shards.py``) renders its frame range into a shard directory that
the driver then merges. A frame ``i`` is ``images/{i:06d}.png`` (RGB) and, with depth,
``depth/{i:06d}.png`` (16-bit millimetres), depth written first: the RGB file's presence means
the frame was written whole.

Each directory frames are rendered into keeps :data:`FRAME_RECORDS` (``frames.jsonl``): one JSON line
``{"name", "size", "sha256"}`` per file, appended *before* the file is written, so every file there
has a record (the last one of its name counts). A resume or a merge keeps only files that match their
record (:func:`matching_sha256`), so a file damaged after it was written (truncated, overwritten) is
rendered again instead of being published.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .config import SceneConfig, canonical_json
from .dataset import DEPTH_DIR, DEPTH_SCALE_M, IMAGES_DIR
from .image_ood import RenderConditions
from .registry import make_scene
from .render import get_renderer
from .safe_io import atomic_write_bytes, file_sha256
from .scene import Scene

__all__ = [
    "FrameJob",
    "frame_name",
    "depth_name",
    "encode_png",
    "render_frames",
    "frame_complete",
    "FRAME_RECORDS",
    "record_line",
    "append_records",
    "read_records",
    "matching_sha256",
]

logger = logging.getLogger(__name__)

_scene_cache: dict[str, Scene] = {}  # one scene per worker process (workers render one dataset)

FRAME_RECORDS = "frames.jsonl"
"""Size and SHA-256 of each frame file written into a directory (one JSON line per file)."""


def frame_name(index: int) -> str:
    """Relative name of frame ``index``'s RGB image: ``images/000012.png``."""
    return f"{IMAGES_DIR}/{index:06d}.png"


def depth_name(index: int) -> str:
    """Relative name of frame ``index``'s depth image: ``depth/000012.png``."""
    return f"{DEPTH_DIR}/{index:06d}.png"


def encode_png(image: np.ndarray) -> bytes:
    """Lossless PNG bytes of an RGB uint8 (H, W, 3) or a uint16 (H, W) image (OpenCV defaults,
    deterministic for the same pixels)."""
    data = np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image)
    ok, buf = cv2.imencode(".png", data)
    if not ok:
        raise OSError(f"PNG encoding failed for an image of shape {image.shape}")
    return buf.tobytes()


def record_line(name: str, size: int, sha256: str) -> str:
    """One line of :data:`FRAME_RECORDS`: ``{"name": ..., "sha256": ..., "size": ...}`` and a newline."""
    return json.dumps({"name": name, "sha256": sha256, "size": size}, sort_keys=True) + "\n"


def append_records(root: Path, lines: Iterable[str]) -> None:
    """Append record lines to ``root``'s :data:`FRAME_RECORDS` (one write; after a newline if the file
    ends in a line cut short, so that line alone is lost)."""
    data = "".join(lines).encode("utf-8")
    if not data:
        return
    with open(Path(root) / FRAME_RECORDS, "a+b") as f:
        if f.tell() > 0:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                data = b"\n" + data
        f.write(data)


def read_records(root: Path) -> dict[str, tuple[int, str]]:
    """``{name: (size, sha256)}`` from ``root``'s :data:`FRAME_RECORDS` (empty if absent); the last
    record of a name wins, lines that are not whole records (a write cut short) are skipped."""
    path = Path(root) / FRAME_RECORDS
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return {}
    records: dict[str, tuple[int, str]] = {}
    for line in text.splitlines():
        try:
            rec = json.loads(line)
            name, size, sha = rec["name"], rec["size"], rec["sha256"]
        except (ValueError, TypeError, KeyError):
            continue
        if isinstance(name, str) and isinstance(size, int) and isinstance(sha, str) and len(sha) == 64:
            records[name] = (size, sha)
    return records


def matching_sha256(path: Path, record: tuple[int, str] | None) -> str | None:
    """The SHA-256 of the file at ``path`` if it exists and matches ``record`` (size, then checksum),
    else ``None``."""
    if record is None:
        return None
    try:
        if path.stat().st_size != record[0]:
            return None
        sha = file_sha256(path)
    except OSError:
        return None
    return sha if sha == record[1] else None


def frame_complete(root: Path, index: int, depth: bool) -> bool:
    """Whether frame ``index`` is fully written under ``root`` (non-empty RGB, and depth if asked)."""
    rgb = root / frame_name(index)
    if not (rgb.is_file() and rgb.stat().st_size > 0):
        return False
    return not depth or ((root / depth_name(index)).is_file() and (root / depth_name(index)).stat().st_size > 0)


@dataclass(frozen=True)
class FrameJob:
    """Frames to render, with everything a worker process needs (picklable).

    ``scene``: ``SceneConfig.to_dict()``; ``indices`` (k,) frame numbers; ``world_from_cam``
    (k, 4, 4) and ``light_scale`` (k,) for those frames; image ``width`` × ``height``, ``yfov``
    in degrees, ``depth``: also write depth images. ``conditions``: ``None`` (render with
    ``light_scale``) or k :class:`~synth_scenes.image_ood.RenderConditions` (light scale and image
    effect of each frame; their light scales must equal ``light_scale``).
    """

    scene: dict[str, Any]
    width: int
    height: int
    yfov: float
    depth: bool
    indices: np.ndarray
    world_from_cam: np.ndarray
    light_scale: np.ndarray
    conditions: tuple[RenderConditions, ...] | None = None

    def __post_init__(self) -> None:
        k = len(self.indices)
        if np.shape(self.world_from_cam) != (k, 4, 4) or np.shape(self.light_scale) != (k,):
            raise ValueError(
                f"FrameJob needs world_from_cam (k, 4, 4) and light_scale (k,) for k={k} indices, got "
                f"{np.shape(self.world_from_cam)} and {np.shape(self.light_scale)}"
            )
        if self.conditions is not None:
            conds = tuple(self.conditions)
            if len(conds) != k or not all(isinstance(c, RenderConditions) for c in conds):
                raise ValueError(f"FrameJob conditions must be None or {k} RenderConditions, got {len(conds)} items")
            if any(c.light_scale != float(s) for c, s in zip(conds, self.light_scale)):
                raise ValueError("FrameJob conditions' light scales must equal light_scale")
            object.__setattr__(self, "conditions", conds)

    def __len__(self) -> int:
        return len(self.indices)


def _scene_for(job: FrameJob) -> Scene:
    key = canonical_json(job.scene)
    if key not in _scene_cache:
        _scene_cache.clear()
        _scene_cache[key] = make_scene(SceneConfig.from_dict(job.scene))
    return _scene_cache[key]


def render_frames(
    job: FrameJob,
    root: str | os.PathLike,
    scene: Scene | None = None,
    on_frame: Callable[[int], None] | None = None,
    hook: Callable[[int], None] | None = None,
) -> int:
    """Render ``job``'s frames into ``root`` (``images/``, ``depth/`` created as needed); returns
    the number written. Each file is written atomically, depth before RGB, after its size and
    SHA-256 are appended to ``root``'s :data:`FRAME_RECORDS`. ``scene``: the built
    scene (default: built from ``job.scene``, cached per process); ``on_frame(index)`` is called
    after each complete frame (an exception there stops the loop; written frames stay valid);
    ``hook(index)`` before each frame (fault injection in tests)."""
    root = Path(root)
    scene = scene if scene is not None else _scene_for(job)
    (root / IMAGES_DIR).mkdir(parents=True, exist_ok=True)
    if job.depth:
        (root / DEPTH_DIR).mkdir(parents=True, exist_ok=True)
    renderer = get_renderer(job.width, job.height, job.yfov)
    for k, index in enumerate(job.indices):
        index = int(index)
        if hook is not None:
            hook(index)
        if job.conditions is None:
            out = renderer.render(scene, job.world_from_cam[k], depth=job.depth, light_scale=float(job.light_scale[k]))
        else:
            out = renderer.render(scene, job.world_from_cam[k], depth=job.depth, conditions=job.conditions[k])
        files = []
        if job.depth:
            rgb, d = out
            mm = np.clip(np.round(d / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)
            files.append((depth_name(index), encode_png(mm)))
        else:
            rgb = out
        files.append((frame_name(index), encode_png(rgb)))
        append_records(root, [record_line(name, len(data), hashlib.sha256(data).hexdigest()) for name, data in files])
        for name, data in files:  # recorded first: every file written has its record
            atomic_write_bytes(root / name, data)
        if on_frame is not None:
            on_frame(index)
    return len(job)
