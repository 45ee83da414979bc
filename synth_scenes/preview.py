"""Contact sheets: a labelled grid of dataset frames as one PNG."""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import cv2
import numpy as np

from .dataset import load_dataset, read_png_rgb

__all__ = ["contact_sheet", "write_contact_sheet"]

logger = logging.getLogger(__name__)

_MIN_TILE = 128
_LABEL_H = 16


def contact_sheet(images: np.ndarray, labels: list[str], cols: int | None = None) -> np.ndarray:
    """Tile ``images`` uint8 (N, H, W, 3) into an RGB grid with a text label under each."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or len(images) == 0:
        raise ValueError(f"images must have shape (N, H, W, 3) with N >= 1, got {images.shape}")
    if len(labels) != len(images):
        raise ValueError(f"got {len(labels)} labels for {len(images)} images")
    n, h, w = images.shape[:3]
    scale = max(1, math.ceil(_MIN_TILE / max(h, w)))
    th, tw = h * scale, w * scale
    cols = cols or int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    sheet = np.full((rows * (th + _LABEL_H), cols * tw, 3), 255, np.uint8)
    for i, (img, label) in enumerate(zip(images, labels)):
        r, c = divmod(i, cols)
        y, x = r * (th + _LABEL_H), c * tw
        sheet[y : y + th, x : x + tw] = cv2.resize(img, (tw, th), interpolation=cv2.INTER_NEAREST)
        cv2.putText(
            sheet,
            label[: max(4, tw // 6)],
            (x + 2, y + th + _LABEL_H - 4),
            cv2.FONT_HERSHEY_PLAIN,
            0.8,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    return sheet


def write_contact_sheet(
    dataset_dir: str | os.PathLike, out: str | os.PathLike | None = None, n: int = 16, cols: int | None = None
) -> Path:
    """Write a contact sheet of ``n`` frames (evenly spread) of a dataset; returns the PNG path.

    Labels read ``family/split`` for train/test frames and ``family/ood=level`` for OOD ones.
    ``out`` defaults to ``<dataset_dir>/preview.png``.
    """
    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    ds = load_dataset(dataset_dir, load_images=False)
    idx = np.unique(np.linspace(0, len(ds) - 1, min(int(n), len(ds))).round().astype(int))
    images = np.stack([read_png_rgb(ds.image_paths[i]) for i in idx])
    fam = ds.scene_config.family
    labels = []
    for i in idx:
        ood = ds.meta["ood_family"][i]
        if ood == "none":
            labels.append(f"{fam}/{ds.meta['split'][i]} #{i}")
        else:
            labels.append(f"{fam}/{ood}={ds.meta['level'][i]:g}")
    sheet = contact_sheet(images, labels, cols)
    out = Path(out) if out is not None else Path(dataset_dir) / "preview.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), sheet[..., ::-1]):
        raise OSError(f"could not write {out}")
    logger.info("wrote a %d-frame contact sheet to %s", len(idx), out)
    return out
