"""Training-time image pipeline (METHOD.md §6): resize the shorter edge, random crop, Gaussian blur
with sigma ~ U[0.05, 5], ColorJitter(brightness 0.2, contrast 0.2, saturation 0.2, hue 0.1).
Every random draw comes from the given CPU ``torch.Generator``."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.nn import functional as F
from torchvision.transforms.v2 import functional as TF

__all__ = ["augment_batch"]


def _u(g: torch.Generator, lo: float, hi: float) -> float:
    return lo + (hi - lo) * float(torch.rand((), generator=g))


def _to_float(images, device: torch.device) -> torch.Tensor:
    if isinstance(images, np.ndarray):
        images = torch.from_numpy(np.ascontiguousarray(images))
    if images.dtype == torch.uint8:
        if images.dim() != 4 or images.shape[-1] != 3:
            raise ValueError(f"uint8 images must have shape (B, H, W, 3), got {tuple(images.shape)}")
        return images.to(device).permute(0, 3, 1, 2).float() / 255.0
    if images.dim() != 4 or images.shape[1] != 3:
        raise ValueError(f"float images must have shape (B, 3, H, W), got {tuple(images.shape)}")
    return images.to(device=device, dtype=torch.float32)


def augment_batch(
    images, image_size: int, resize_shorter: int, device: torch.device, generator: torch.Generator
) -> torch.Tensor:
    """uint8 (B, H, W, 3) or float (B, 3, H, W) -> augmented float (B, 3, S, S) in [0, 1]."""
    x = _to_float(images, device)
    h, w = x.shape[-2:]
    if min(h, w) != resize_shorter:
        s = resize_shorter / min(h, w)
        x = F.interpolate(
            x,
            size=(max(resize_shorter, round(h * s)), max(resize_shorter, round(w * s))),
            mode="bilinear",
            align_corners=False,
            antialias=True,
        )
    h, w = x.shape[-2:]
    out = []
    for img in x:
        top = int(torch.randint(0, h - image_size + 1, (), generator=generator))
        left = int(torch.randint(0, w - image_size + 1, (), generator=generator))
        img = img[:, top : top + image_size, left : left + image_size]
        sigma = _u(generator, 0.05, 5.0)
        k = min(2 * math.ceil(3 * sigma) + 1, (image_size // 2) * 2 - 1)
        img = TF.gaussian_blur(img, [k, k], [sigma, sigma])
        img = TF.adjust_brightness(img, _u(generator, 0.8, 1.2))
        img = TF.adjust_contrast(img, _u(generator, 0.8, 1.2))
        img = TF.adjust_saturation(img, _u(generator, 0.8, 1.2))
        img = TF.adjust_hue(img, _u(generator, -0.1, 0.1))
        out.append(img.clamp(0, 1))
    return torch.stack(out)
