"""The ``reloc train`` stage: train a registered method (default: the CVAE) on a dataset, write a checkpoint.

    path = main(TrainStageConfig(data="data/corridor/train", out="outputs/corridor.pt", preset="cpu"))
    path = main(TrainStageConfig(dataset=DatasetSpec("7scenes", "/data/7scenes", "chess", "train"),
                                 out="outputs/chess.pt", preset="cpu"))

``data`` is a synth_scenes folder; ``dataset`` any registered dataset split (:mod:`reloc.datasets`),
whose images are read once and fitted to the model's ``resize_shorter`` square
(:meth:`reloc.datasets.PoseDataset.resized`).

Writes ``out`` (the checkpoint) and ``out`` with suffix ``.history.json`` (the training history). The
output paths are checked before anything is loaded or trained: an existing checkpoint or history is
refused (``ValueError``) unless ``overwrite``, as ``synth-scenes generate`` refuses an existing dataset.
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
from reloc.datasets import DatasetSpec, open_dataset
from reloc.io import OutputPathError, atomic_paths, atomic_write_json, check_output_file, to_jsonable
from reloc.methods.base import make_method
from reloc.registry import get_method
from reloc.runtime import DistributedSession, distributed_session, set_threads
from synth_scenes import load_dataset

__all__ = ["TrainStageConfig", "main"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainStageConfig:
    """Train ``method`` on the synth_scenes folder ``data`` or on the dataset split ``dataset`` (exactly
    one of them) and write the checkpoint ``out`` (.pt).

    ``model_overrides`` / ``train_overrides``: ModelConfig / TrainConfig fields changed on top of the
    preset (validated: an unknown key lists the valid ones); ``method_options``: the method's options;
    ``overwrite``: replace an existing ``out`` (and its history) instead of refusing it.
    """

    data: str | None = None
    out: str = "outputs/model.pt"
    method: str = "cvae"
    preset: str = "cpu"
    model_overrides: Mapping[str, Any] = field(default_factory=dict)
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    method_options: Mapping[str, Any] = field(default_factory=dict)
    device: str = "auto"
    progress: bool = True
    dataset: DatasetSpec | None = None
    overwrite: bool = False

    def __post_init__(self) -> None:
        if (self.data is None) == (self.dataset is None):
            raise ValueError("give one of --data DIR (a synth_scenes folder) or --dataset KIND --root R --scene S")
        if self.dataset is not None:
            self.dataset.check()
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
    if not cfg.overwrite:
        for path, what in ((out, "checkpoint"), (history, "training history")):
            if path.exists():
                raise OutputPathError(f"{what} {path} exists; pass --overwrite to replace it, or choose another --out")
    with distributed_session(cfg.device) as session:
        return _train(cfg, out, history, session)


def _train(cfg: TrainStageConfig, out: Path, history: Path, session: DistributedSession) -> Path:
    if session.world == 1:
        set_threads()
    device = session.device
    preset = get_preset(cfg.preset)
    model_cfg = replace_checked(preset.model, cfg.model_overrides, "--model")
    train_cfg = replace_checked(preset.train, cfg.train_overrides, "--train")
    if cfg.dataset is None:
        ds = load_dataset(cfg.data)
        images, source = ds.images, str(cfg.data)
        data_meta = {
            "data": source,
            "scene_config": ds.scene_config.to_dict(),
            "image_size": int(ds.width),
            "yfov_deg": float(ds.manifest.get("yfov_deg", 70.0)),
        }
    else:
        ds = open_dataset(cfg.dataset, image_size=model_cfg.resize_shorter, progress=cfg.progress)
        images, source = ds.images, cfg.dataset.label
        data_meta = {"data": source, "dataset": cfg.dataset.to_dict(), "camera_axes": ds.camera_axes}
        if ds.intrinsics is not None:
            data_meta["intrinsics"] = ds.intrinsics  # of the fitted (resize_shorter square) images
    method = make_method(cfg.method, **cfg.method_options)
    logger.info("training %s (%s) on %d frames of %s on %s", cfg.method, cfg.preset, len(images), source, device)
    t0 = time.perf_counter()
    result = method.fit(
        images,
        torch.as_tensor(ds.world_from_cam),
        train_cfg=train_cfg,
        model_cfg=model_cfg,
        progress=cfg.progress,
        device=device,
    )
    meta = {
        "train_config": train_cfg.to_dict(),
        "preset": cfg.preset,
        **data_meta,
        "final_diagnostics": result.final,
        "ms_per_iter": result.ms_per_iter,
        "train_seconds": time.perf_counter() - t0,
        "collapsed": result.collapsed,
    }
    if session.world > 1:
        meta["distributed"] = {"processes": session.world, "backend": torch.distributed.get_backend()}
    if session.is_main:  # one writer: rank 0, atomically
        with atomic_paths(out, history) as (out_tmp, history_tmp):  # both files or neither (a full disk)
            method.save(out_tmp, meta=to_jsonable(meta))
            atomic_write_json(history_tmp, result.to_dict())
        logger.info("wrote %s and %s (%.1f ms/iter)", out, history, result.ms_per_iter)
    session.barrier()
    return out
