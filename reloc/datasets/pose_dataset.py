"""The common result of every dataset loader: a ``torch.utils.data.Dataset`` of (image, pose, index).

Example::

    ds = load_pose_dataset("7scenes", "/data/7scenes", "chess", "train")
    ds.world_from_cam          # (N, 4, 4) float64, camera-to-world
    ds.intrinsics              # (3, 3), per-frame (N, 3, 3) or None (the format has none)
    image, world_from_cam, i = ds[0]      # uint8 (H, W, 3) (or the transform's output), (4, 4), int
    small = ds.resized(128)    # images read once, fitted to 128 x 128, kept in memory (ds.images)
    loader = torch.utils.data.DataLoader(small, batch_size=32)   # (B, 128, 128, 3) uint8, (B, 4, 4) float64, (B,)
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from torch.utils.data import Dataset
from tqdm.auto import tqdm

from reloc.datasets.images import check_intrinsics, fit_square, fit_square_intrinsics, read_image
from reloc.geometry import check_world_from_cam

__all__ = ["PoseDataset", "CAMERA_AXES", "RIGID_ATOL"]

CAMERA_AXES = ("opencv", "opengl", "unknown")
"""Camera axes a loader declares: OpenCV (x right, y down, looking along +z), OpenGL (x right, y up,
looking along -z), or not documented by the format."""

RIGID_ATOL = 1e-2
"""Tolerance on R^T R = I of the poses a dataset may hold (real pose files are printed to ~7 digits)."""


@dataclass(frozen=True, eq=False)
class PoseDataset(Dataset):
    """One split of one scene; ``ds[i]`` is ``(image, world_from_cam[i], i)``.

    Attributes:
        names: (N,) image names, unique, relative to the scene (or split) folder as the dataset's own
            files write them (e.g. ``seq-03/frame-000000.color.png``), so they match prediction files.
        world_from_cam: (N, 4, 4) float64 camera-to-world poses (rigid, checked).
        scene, split: names.
        image_paths: (N,) image files (already resolved inside the dataset), read lazily; or None.
        images: optional in-memory uint8 (N, H, W, 3) RGB images (used instead of the files).
        meta: per-frame arrays of length N (synthetic scenes: ``split``, ``ood_family``, ``level``, ...).
        kind: registry key of the loader that built it.
        intrinsics: camera matrix (3, 3), per-frame (N, 3, 3), or None where the format has none.
        intrinsics_size: (width, height) in pixels the intrinsics refer to; None = each image's own size.
        camera_axes: one of :data:`CAMERA_AXES`, stated by the loader.
        transform: optional callable applied to the uint8 image in ``__getitem__`` (e.g. torchvision).
    """

    names: tuple[str, ...]
    world_from_cam: np.ndarray
    scene: str
    split: str
    image_paths: tuple[Path, ...] | None = None
    images: np.ndarray | None = None
    meta: Mapping[str, np.ndarray] = field(default_factory=dict)
    kind: str = ""
    intrinsics: np.ndarray | None = None
    intrinsics_size: tuple[int, int] | None = None
    camera_axes: str = "unknown"
    transform: Callable[[np.ndarray], Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(str(x) for x in self.names))
        w = np.asarray(self.world_from_cam, dtype=np.float64)
        label = f"world_from_cam of {self.scene}/{self.split}"
        if w.ndim != 3 or w.shape[1:] != (4, 4):
            raise ValueError(f"{label} must have shape (N, 4, 4), got {w.shape}")
        check_world_from_cam(w, label, atol=RIGID_ATOL)  # NaN/inf, bottom row, proper rotation
        object.__setattr__(self, "world_from_cam", w)
        n = w.shape[0]
        if len(self.names) != n:
            raise ValueError(f"{len(self.names)} names but {n} poses")
        if len(set(self.names)) != n:
            dup = sorted(x for x, c in Counter(self.names).items() if c > 1)[:5]
            raise ValueError(f"image names are not unique in {self.scene}/{self.split}: {dup}")
        if self.image_paths is not None:
            object.__setattr__(self, "image_paths", tuple(Path(p) for p in self.image_paths))
            if len(self.image_paths) != n:
                raise ValueError(f"{len(self.image_paths)} image paths but {n} poses")
        if self.images is not None:
            imgs = np.asarray(self.images)
            if imgs.ndim != 4 or imgs.shape[0] != n or imgs.shape[-1] != 3 or imgs.dtype != np.uint8:
                raise ValueError(f"images must be uint8 of shape ({n}, H, W, 3), got {imgs.dtype} {imgs.shape}")
            object.__setattr__(self, "images", imgs)
        meta = {k: np.asarray(v) for k, v in dict(self.meta).items()}
        for k, v in meta.items():
            if v.shape[:1] != (n,):
                raise ValueError(f"meta[{k!r}] must have length {n}, got shape {v.shape}")
        object.__setattr__(self, "meta", meta)
        if self.intrinsics is not None:
            object.__setattr__(self, "intrinsics", check_intrinsics(self.intrinsics, n, f"intrinsics of {self.scene}"))
        if self.intrinsics_size is not None:
            size = tuple(int(v) for v in self.intrinsics_size)
            if len(size) != 2 or min(size) < 1:
                raise ValueError(f"intrinsics_size must be (width, height) > 0, got {self.intrinsics_size!r}")
            object.__setattr__(self, "intrinsics_size", size)
        if self.camera_axes not in CAMERA_AXES:
            raise ValueError(f"camera_axes must be one of {list(CAMERA_AXES)}, got {self.camera_axes!r}")
        if self.transform is not None and not callable(self.transform):
            raise ValueError(f"transform must be callable, got {type(self.transform).__name__}")

    # -- torch Dataset ---------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, i: int) -> tuple[Any, np.ndarray, int]:
        """(image uint8 (H, W, 3) or ``transform(image)``, world_from_cam (4, 4) float64, index)."""
        i = self._check_index(i)
        image = self.load_image(i)
        if self.transform is not None:
            image = self.transform(image)
        return image, self.world_from_cam[i].copy(), i

    # -- frames ----------------------------------------------------------------------------------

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

    def _check_index(self, i: Any) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"index must be an integer, got {type(i).__name__}")
        if not -len(self) <= i < len(self):
            raise IndexError(f"image index {i} out of range for {len(self)} images")
        return int(i) % len(self)

    def load_image(self, i: int) -> np.ndarray:
        """Image ``i`` as uint8 (H, W, 3) RGB: the in-memory array, else its file read on demand."""
        i = self._check_index(i)
        if self.images is not None:
            return self.images[i]
        if self.image_paths is None:
            raise ValueError(f"{self.scene}/{self.split} has neither image paths nor in-memory images")
        return read_image(self.image_paths[i])

    def intrinsics_of(self, i: int) -> np.ndarray | None:
        """The (3, 3) camera matrix of frame ``i`` (None where the dataset has no intrinsics)."""
        i = self._check_index(i)
        if self.intrinsics is None:
            return None
        return self.intrinsics[i] if self.intrinsics.ndim == 3 else self.intrinsics

    # -- derived datasets ------------------------------------------------------------------------

    def replace(self, **changes: Any) -> PoseDataset:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_transform(self, transform: Callable[[np.ndarray], Any] | None) -> PoseDataset:
        """The same frames with ``transform`` applied in ``__getitem__``."""
        return self.replace(transform=transform)

    def resized(self, size: int, *, progress: bool = False) -> PoseDataset:
        """Every image read once and fitted to ``size`` x ``size`` (:func:`reloc.datasets.images.fit_square`:
        shorter edge to ``size``, central square), kept in memory; intrinsics moved with the images.
        Images already of that size are kept as they are."""
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"size must be a positive integer, got {size!r}")
        n = len(self)
        images = np.empty((n, size, size, 3), np.uint8)
        per_frame_K = [] if self.intrinsics is not None else None
        for i in tqdm(range(n), desc=f"images {self.scene}/{self.split}", disable=not progress, leave=False):
            img = self.load_image(i)
            if per_frame_K is not None:
                K = self.intrinsics_of(i)
                if self.intrinsics_size is not None:  # the matrix refers to another resolution: scale it first
                    w0, h0 = self.intrinsics_size
                    K = np.diag([img.shape[1] / w0, img.shape[0] / h0, 1.0]) @ K
                per_frame_K.append(fit_square_intrinsics(K, img.shape[:2], size))
            images[i] = fit_square(img, size)
        K_new = self.intrinsics
        if per_frame_K:
            stacked = np.stack(per_frame_K)
            K_new = stacked[0] if np.allclose(stacked, stacked[0]) else stacked
        return self.replace(images=images, intrinsics=K_new, intrinsics_size=None)

    def subset(self, mask_or_index: Any) -> PoseDataset:
        """A new dataset with the selected frames (boolean mask or integer indices)."""
        idx = np.arange(len(self))[np.asarray(mask_or_index)]
        K = self.intrinsics
        return self.replace(
            names=tuple(self.names[i] for i in idx),
            world_from_cam=self.world_from_cam[idx],
            image_paths=None if self.image_paths is None else tuple(self.image_paths[i] for i in idx),
            images=None if self.images is None else self.images[idx],
            meta={k: v[idx] for k, v in self.meta.items()},
            intrinsics=K[idx] if K is not None and K.ndim == 3 else K,
        )

    def every(self, max_frames: int | None) -> PoseDataset:
        """At most ``max_frames`` frames, evenly spaced over the split (deterministic); all if None."""
        if max_frames is None or max_frames >= len(self):
            return self
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}")
        return self.subset(np.unique(np.linspace(0, len(self) - 1, max_frames).round().astype(int)))
