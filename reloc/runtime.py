"""Runtime choices made by entry points: the device, the number of threads, and feature extraction.

Library code never picks a device: models live where their caller put them and data follows the
model (``tensor.to(model.device)``). Stages and CLIs call :func:`pick_device` once. Threads: on a
shared CPU, torch's default intra-op pool collapses under contention (a soak ran at 1.2 steps/s with
2 threads against 13.9 with 1), so entry points set the count deliberately with :func:`set_threads`
(``CVAE_RELOC_THREADS`` overrides it) and worker processes use one thread.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from collections.abc import Iterator
from typing import Any

import torch
from tqdm.auto import tqdm

__all__ = [
    "available_devices",
    "pick_device",
    "set_threads",
    "num_threads",
    "extract_features",
    "THREADS_ENV",
]

logger = logging.getLogger(__name__)

THREADS_ENV = "CVAE_RELOC_THREADS"


def available_devices() -> list[str]:
    """The devices torch can use here: ``cpu`` and every ``cuda:i`` (and ``mps`` on Apple)."""
    out = ["cpu"]
    if torch.cuda.is_available():
        out += [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        out.append("mps")
    return out


def pick_device(device: str | torch.device | None = "auto") -> torch.device:
    """Entry points only: ``"auto"`` -> ``cuda`` when available, else ``cpu``; otherwise the named device,
    checked: ``ValueError`` naming the available devices when it does not exist here."""
    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    text = str(device)
    if not re.fullmatch(r"cpu|mps|cuda(:\d+)?", text):
        raise ValueError(
            f"unknown device {text!r}; use auto, cpu, cuda or cuda:N (available: {', '.join(available_devices())})"
        )
    dev = torch.device(text)
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = 0 if dev.index is None else dev.index
        if index >= count:
            raise ValueError(f"device {text!r} is not available here; available: {', '.join(available_devices())}")
    if dev.type == "mps" and "mps" not in available_devices():
        raise ValueError(f"device 'mps' is not available here; available: {', '.join(available_devices())}")
    return dev


def set_threads(n: int | None = None) -> int:
    """Set torch's intra-op threads: ``n``, else ``$CVAE_RELOC_THREADS``, else all cores. -> the count."""
    if n is None:
        env = os.environ.get(THREADS_ENV, "").strip()
        if env:
            try:
                n = int(env)
            except ValueError:
                raise ValueError(f"{THREADS_ENV} must be a positive integer, got {env!r}") from None
    n = n or (os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"the number of threads must be >= 1, got {n}")
    torch.set_num_threads(n)
    return n


@contextlib.contextmanager
def num_threads(n: int) -> Iterator[None]:
    """Run a block with ``n`` intra-op threads, then restore the previous count."""
    previous = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@torch.no_grad()
def extract_features(model: Any, images: Any, batch_size: int = 64, progress: bool = False) -> torch.Tensor:
    """Raw (un-normalised) backbone features of an image array, backbone in eval mode. -> (N, F).

    ``model``: anything with ``backbone`` and ``raw_features(images)`` (:class:`reloc.posemodel.PoseModel`).
    The backbone's train/eval state is restored afterwards.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    was_training = model.backbone.training
    model.backbone.eval()
    try:
        out = [
            model.raw_features(images[i : i + batch_size])
            for i in tqdm(range(0, len(images), batch_size), desc="features", disable=not progress, leave=False)
        ]
    finally:
        model.backbone.train(was_training)
    return torch.cat(out)
