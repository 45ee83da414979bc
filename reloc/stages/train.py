"""The ``reloc train`` stage: train a registered method (default: the CVAE) on a dataset, write a checkpoint.

    path = main(TrainStageConfig(data="data/corridor/train", out="outputs/corridor.pt", preset="cpu"))

Writes ``out`` (the checkpoint) and ``out`` with suffix ``.history.json`` (the training history). The
output paths are checked before anything is loaded or trained.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from reloc.config import get_preset, replace_checked
from reloc.io import atomic_write_json, check_output_file, to_jsonable
from reloc.methods.base import make_method
from reloc.registry import get_method
from reloc.runtime import pick_device, set_threads
from synth_scenes import load_dataset

__all__ = ["TrainStageConfig", "main"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainStageConfig:
    """Train ``method`` on the synth_scenes dataset ``data`` and write the checkpoint ``out`` (.pt).

    ``model_overrides`` / ``train_overrides``: ModelConfig / TrainConfig fields changed on top of the
    preset (validated: an unknown key lists the valid ones); ``method_options``: the method's options.
    """

    data: str
    out: str = "outputs/model.pt"
    method: str = "cvae"
    preset: str = "cpu"
    model_overrides: Mapping[str, Any] = field(default_factory=dict)
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    method_options: Mapping[str, Any] = field(default_factory=dict)
    device: str = "auto"
    progress: bool = True

    def __post_init__(self) -> None:
        cls = get_method(self.method)
        if cls.components:
            raise ValueError(
                f"{self.method!r} combines other methods; train its components ({', '.join(cls.components)})"
            )
        preset = get_preset(self.preset)
        replace_checked(preset.model, self.model_overrides, "--model")
        replace_checked(preset.train, self.train_overrides, "--train")
        make_method(self.method, **self.method_options)
        check_output_file(self.out, "checkpoint", suffix=".pt")


def main(cfg: TrainStageConfig) -> Path:
    """Train and write the checkpoint; returns its path."""
    out = check_output_file(cfg.out, "checkpoint", suffix=".pt")
    history = out.with_suffix(".history.json")
    check_output_file(history, "training history")
    set_threads()
    device = pick_device(cfg.device)
    preset = get_preset(cfg.preset)
    model_cfg = replace_checked(preset.model, cfg.model_overrides, "--model")
    train_cfg = replace_checked(preset.train, cfg.train_overrides, "--train")
    ds = load_dataset(cfg.data)
    method = make_method(cfg.method, **cfg.method_options)
    logger.info("training %s (%s) on %d frames of %s on %s", cfg.method, cfg.preset, len(ds.images), cfg.data, device)
    t0 = time.perf_counter()
    result = method.fit(
        ds.images,
        torch.as_tensor(ds.world_from_cam),
        train_cfg=train_cfg,
        model_cfg=model_cfg,
        progress=cfg.progress,
        device=device,
    )
    meta = {
        "train_config": train_cfg.to_dict(),
        "preset": cfg.preset,
        "data": str(cfg.data),
        "scene_config": ds.scene_config.to_dict(),
        "image_size": int(ds.width),
        "yfov_deg": float(ds.manifest.get("yfov_deg", 70.0)),
        "final_diagnostics": result.final,
        "ms_per_iter": result.ms_per_iter,
        "train_seconds": time.perf_counter() - t0,
        "collapsed": result.collapsed,
    }
    method.save(out, meta=to_jsonable(meta))
    atomic_write_json(history, result.to_dict())
    logger.info("wrote %s and %s (%.1f ms/iter)", out, history, result.ms_per_iter)
    return out
