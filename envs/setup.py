"""What a ``CVAEReloc-v0`` env runs: its CVAE, scene and camera, resolved once from the checkpoint.

:func:`load_setup` reads the checkpoint once (``weights_only``: no pickled code runs), builds the
model on the chosen device and fills every ``None`` of the :class:`~envs.config.EnvConfig` from the
checkpoint's ``meta``: the scene it was trained in, its input size, its field of view and its
"confident" uncertainty level (the 90th percentile on held-out mapped views).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from reloc.checkpoint import model_from_blob, read_checkpoint
from reloc.model import CVAE
from reloc.runtime import pick_device

from .config import IMAGE_SIZE_RANGE, EnvConfig

logger = logging.getLogger(__name__)

__all__ = [
    "BUNDLED_CHECKPOINT",
    "bundled_checkpoint_path",
    "Setup",
    "load_setup",
    "configure_threads",
    "in_vector_worker",
    "DEFAULT_YFOV_DEG",
]

BUNDLED_CHECKPOINT = "corridor_cvae.pt"
DEFAULT_YFOV_DEG = 70.0
_YFOV_TOL = 1e-6


def bundled_checkpoint_path() -> Path:
    """Path of the trained model shipped with the package (``envs/assets/corridor_cvae.pt``)."""
    return Path(__file__).resolve().parent / "assets" / BUNDLED_CHECKPOINT


def in_vector_worker() -> bool:
    """Whether this process is a worker of Gymnasium's ``AsyncVectorEnv`` (named ``Worker<...>-i``)."""
    return multiprocessing.parent_process() is not None and multiprocessing.current_process().name.startswith("Worker<")


def configure_threads(torch_threads: int | None) -> int:
    """Set torch's intra-op threads for this env's process. -> the count in use.

    ``torch_threads=None``: one thread in an ``AsyncVectorEnv`` worker (one process per core; a forked
    worker's inherited OpenMP pool can also deadlock on its first parallel kernel), the process's
    setting otherwise. Called first in the env's constructor, before any torch work of the worker.
    """
    if torch_threads is None and in_vector_worker():
        torch_threads = 1
    if torch_threads is not None and torch.get_num_threads() != torch_threads:
        torch.set_num_threads(torch_threads)
    return torch.get_num_threads()


@dataclass(frozen=True)
class Setup:
    """The resolved settings of an env (config values, else the checkpoint's)."""

    model: CVAE
    checkpoint_path: Path
    scene_family: str
    scene_params: dict[str, Any]
    scene_seed: int
    lighting: str
    image_size: int
    yfov_deg: float
    confident_uncertainty: float
    device: torch.device


def _meta_dict(path: Path, meta: dict, key: str) -> dict[str, Any]:
    """``meta[key]`` (a dict; missing or None: empty); ``ValueError`` naming the checkpoint otherwise."""
    value = meta.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{path}: the checkpoint's meta {key!r} must be a dict, got {type(value).__name__}")
    return dict(value)


def _meta_number(path: Path, meta: dict, key: str, default: Any, kind: type) -> Any:
    """``kind(meta[key])`` (missing or None: ``default``); ``ValueError`` naming the checkpoint otherwise."""
    value = meta.get(key)
    if value is None:
        return default
    try:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError
        if kind is int and not float(value).is_integer():
            raise TypeError
        return kind(value)
    except (TypeError, OverflowError):  # OverflowError: an integer beyond a float
        shown = " ".join(repr(value).split())[:60]
        raise ValueError(f"{path}: the checkpoint's meta {key!r} must be {kind.__name__}, got {shown}") from None


def load_setup(cfg: EnvConfig) -> Setup:
    """Read the checkpoint (once), build the CVAE on ``cfg.device`` and resolve the settings."""
    path = Path(cfg.checkpoint) if cfg.checkpoint is not None else bundled_checkpoint_path()
    blob = read_checkpoint(path)  # FileNotFoundError / CheckpointError naming the file
    if blob["kind"] != "cvae":
        raise ValueError(f"{path} holds a {blob['kind']!r} model; CVAEReloc needs a 'cvae' checkpoint")
    device = pick_device(cfg.device)
    model = model_from_blob(path, blob, map_location=device)
    if not isinstance(model, CVAE):
        raise ValueError(f"{path} builds a {type(model).__name__}; CVAEReloc needs a CVAE")
    model.eval()
    if cfg.fuse_backbone and model.config.freeze_backbone:
        model.fuse_backbone()  # BatchNorm folded, same padding unpadded, blocked on a CPU (examples/bench_env.py)
    meta = blob.get("meta") or {}
    scene_meta = _meta_dict(path, meta, "scene_config")
    family = cfg.scene_family or scene_meta.get("family", "corridor")
    if cfg.scene_params is not None:
        params = dict(cfg.scene_params)
    else:  # the checkpoint's scene parameters belong to its family only
        params = _meta_dict(path, scene_meta, "params") if family == scene_meta.get("family", "corridor") else {}
    seed = cfg.scene_seed if cfg.scene_seed is not None else _meta_number(path, scene_meta, "seed", 0, int)
    lighting = cfg.lighting or scene_meta.get("lighting", "default")
    image_size = cfg.image_size or _meta_number(path, meta, "image_size", model.config.image_size, int)
    if not IMAGE_SIZE_RANGE[0] <= image_size <= IMAGE_SIZE_RANGE[1]:
        raise ValueError(f"{path}: the checkpoint's image_size {image_size} is outside {list(IMAGE_SIZE_RANGE)}")
    trained_yfov = _meta_number(path, meta, "yfov_deg", DEFAULT_YFOV_DEG, float)
    if not 0 < trained_yfov < 180:
        raise ValueError(f"{path}: the checkpoint's yfov_deg {trained_yfov:g} is not a field of view in (0, 180)")
    if cfg.yfov_deg is not None and abs(cfg.yfov_deg - trained_yfov) > _YFOV_TOL:
        raise ValueError(
            f"yfov_deg={cfg.yfov_deg:g} differs from the {trained_yfov:g} deg the checkpoint {path.name} was trained "
            f"with (a CVAE only localizes views of its own camera); leave yfov_deg=None or pass {trained_yfov:g}"
        )
    if cfg.confident_uncertainty is not None:
        confident = cfg.confident_uncertainty
    else:
        reference = _meta_dict(path, meta, "uncertainty_reference")
        confident = _meta_number(path, reference, "p90_mapped", math.inf, float)
        if math.isnan(confident):
            raise ValueError(f"{path}: the checkpoint's uncertainty_reference p90_mapped is NaN")
    return Setup(model, path, family, params, int(seed), lighting, image_size, trained_yfov, confident, device)
