"""The common result of every dataset loader: names, ``world_from_cam`` poses and lazy images."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PoseDataset"]


@dataclass(frozen=True, eq=False)
class PoseDataset:
    """One split of one scene.

    Attributes:
        names: (N,) image names, unique, relative to the scene (or split) folder as the dataset's own
            pose files write them (e.g. ``seq-03/frame-000000.color.png``), so they match the image
            names in prediction files.
        world_from_cam: (N, 4, 4) float64 camera-to-world poses.
        scene: scene name.
        split: split name (``"train"``, ``"test"``, ...).
        image_paths: (N,) image files, read lazily by :meth:`load_image`; ``None`` for in-memory data.
        images: optional in-memory (N, H, W, 3) uint8 RGB images (the synthetic scenes).
        meta: per-frame arrays of length N (e.g. ``ood_family``, ``distance_m``).
        kind: registry key of the loader that built it.
    """

    names: tuple[str, ...]
    world_from_cam: np.ndarray
    scene: str
    split: str
    image_paths: tuple[Path, ...] | None = None
    images: np.ndarray | None = None
    meta: Mapping[str, np.ndarray] = field(default_factory=dict)
    kind: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        w = np.asarray(self.world_from_cam, dtype=np.float64)
        if w.ndim != 3 or w.shape[1:] != (4, 4):
            raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError(f"world_from_cam of {self.scene}/{self.split} contains NaN or inf")
        object.__setattr__(self, "world_from_cam", w)
        n = w.shape[0]
        if len(self.names) != n:
            raise ValueError(f"{len(self.names)} names but {n} poses")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})[:5]
            raise ValueError(f"image names are not unique in {self.scene}/{self.split}: {dup}")
        if self.image_paths is not None:
            object.__setattr__(self, "image_paths", tuple(Path(p) for p in self.image_paths))
            if len(self.image_paths) != n:
                raise ValueError(f"{len(self.image_paths)} image paths but {n} poses")
        if self.images is not None:
            imgs = np.asarray(self.images)
            if imgs.ndim != 4 or imgs.shape[0] != n or imgs.shape[-1] != 3 or imgs.dtype != np.uint8:
                raise ValueError(f"images must be uint8 of shape ({n}, H, W, 3), got {imgs.dtype} {imgs.shape}")
        meta = {k: np.asarray(v) for k, v in dict(self.meta).items()}
        for k, v in meta.items():
            if v.shape[:1] != (n,):
                raise ValueError(f"meta[{k!r}] must have length {n}, got shape {v.shape}")
        object.__setattr__(self, "meta", meta)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def centres_world(self) -> np.ndarray:
        """(N, 3) camera centres in world coordinates."""
        return self.world_from_cam[:, :3, 3]

    def index(self, name: str) -> int:
        """Position of an image name. ``KeyError`` naming it if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"image {name!r} is not in {self.scene}/{self.split}") from None

    def load_image(self, i: int) -> np.ndarray:
        """Image ``i`` as uint8 (H, W, 3) RGB, read from disk with OpenCV on demand."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"image index {i} out of range for {len(self)} images")
        if self.images is not None:
            return np.asarray(self.images[i])
        if self.image_paths is None:
            raise ValueError(f"{self.scene}/{self.split} has neither image paths nor in-memory images")
        path = self.image_paths[i]
        if not path.is_file():
            raise FileNotFoundError(f"image not found: {path}")
        cv2 = _import_cv2()
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"could not decode image: {path}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def subset(self, mask_or_index: Any) -> PoseDataset:
        """A new dataset with the selected frames (boolean mask or integer indices)."""
        idx = np.arange(len(self))[np.asarray(mask_or_index)]
        return PoseDataset(
            names=tuple(self.names[i] for i in idx),
            world_from_cam=self.world_from_cam[idx],
            scene=self.scene,
            split=self.split,
            image_paths=None if self.image_paths is None else tuple(self.image_paths[i] for i in idx),
            images=None if self.images is None else np.asarray(self.images)[idx],
            meta={k: v[idx] for k, v in self.meta.items()},
            kind=self.kind,
        )


def _import_cv2():
    try:
        import cv2
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("reading dataset images needs OpenCV: pip install opencv-python-headless") from e
    return cv2
