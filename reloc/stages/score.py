"""The ``reloc score`` stage: pose samples, point estimates and uncertainties of a dataset's images.

Writes into ``out``: ``predictions.txt`` (the method's point estimate, lines ``image x y z qw qx qy qz``),
``uncertainty.txt`` (lines ``image value``, higher = less certain; for the CVAE -epistemic score),
``ground_truth.txt`` (the dataset's poses) and ``samples.npz`` (names, samples when the method has them,
uncertainty and the method's extras such as the CVAE's ``score``), so that ``reloc evaluate-predictions
--predictions OUT/predictions.txt --ground-truth OUT/ground_truth.txt --uncertainty OUT/uncertainty.txt``
evaluates them. The four files are replaced together (none when a write fails, e.g. on a full disk).
Works for any registered method's checkpoint.

The images are the synth_scenes folder ``data`` or the dataset split ``dataset`` (:mod:`reloc.datasets`;
its images are read once and fitted to the checkpoint model's ``resize_shorter`` square). Image names
in the files are the dataset's own (e.g. ``seq-03/frame-000000.color.png`` for 7-Scenes).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from reloc.checkpoint import checkpoint_method_name, read_checkpoint
from reloc.datasets import DatasetSpec, PoseDataset, open_dataset
from reloc.datasets.pose_files import write_pose_file, write_uncertainty_file
from reloc.datasets.synthetic import load_synthetic
from reloc.io import atomic_paths, atomic_savez, check_output_dir
from reloc.registry import get_method
from reloc.runtime import pick_device, set_threads

__all__ = ["ScoreConfig", "main"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ScoreConfig:
    """Score the synth_scenes folder ``data`` or the dataset split ``dataset`` (exactly one) with the
    checkpoint ``checkpoint`` into the folder ``out``.

    ``n`` / ``m``: the CVAE score's generated poses and importance samples (ignored by other methods);
    ``samples``: pose samples per image (CVAE samples, BPN/RVL passes); ``seed``: the generator's seed."""

    checkpoint: str
    data: str | None = None
    out: str = "outputs/score"
    n: int = 100
    m: int = 100
    samples: int | None = None
    seed: int = 0
    batch_size: int = 16
    device: str = "auto"
    progress: bool = True
    dataset: DatasetSpec | None = None

    def __post_init__(self) -> None:
        if (self.data is None) == (self.dataset is None):
            raise ValueError("give one of --data DIR (a synth_scenes folder) or --dataset KIND --root R --scene S")
        if self.dataset is not None:
            self.dataset.check()
        elif not Path(self.data).is_dir():
            raise FileNotFoundError(f"--data {self.data}: no such dataset folder")
        for key in ("n", "m", "batch_size"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                raise ValueError(f"--{key.replace('_', '-')} must be an integer in [1, 100000], got {v!r}")
        if self.samples is not None and not 1 <= self.samples <= 100_000:
            raise ValueError(f"--samples must be in [1, 100000], got {self.samples}")
        if Path(self.checkpoint).is_dir():
            raise ValueError(f"checkpoint {self.checkpoint} is a folder, not a checkpoint file")
        if not Path(self.checkpoint).is_file():
            raise FileNotFoundError(f"checkpoint not found: {self.checkpoint}")
        check_output_dir(self.out, "score output folder")


def _load(cfg: ScoreConfig, size: int) -> PoseDataset:
    """The images to score, in memory: the synth_scenes folder as stored, a dataset fitted to ``size``."""
    if cfg.dataset is None:
        return load_synthetic(cfg.data, split="all", in_memory=True)
    return open_dataset(cfg.dataset, image_size=size, progress=cfg.progress)


def main(cfg: ScoreConfig) -> Path:
    """Score and write the files; returns the output folder."""
    out = check_output_dir(cfg.out, "score output folder")
    set_threads()
    device = pick_device(cfg.device)
    blob = read_checkpoint(cfg.checkpoint)
    cls = get_method(checkpoint_method_name(blob))
    options = {"n": cfg.n, "m": cfg.m} if "n" in cls.default_options() else {}
    method = cls.load(cfg.checkpoint, map_location=device, blob=blob, batch_size=cfg.batch_size, **options)
    ds = _load(cfg, method.model.config.resize_shorter)
    names = list(ds.names)
    gen = torch.Generator(device=device).manual_seed(cfg.seed)
    pred = method.predict(ds.images, n_samples=cfg.samples or cfg.n, generator=gen, progress=cfg.progress)
    uncertainty = pred.uncertainty.double().numpy()
    arrays = {"names": np.array(names), "uncertainty": uncertainty, **{k: v.numpy() for k, v in pred.extras.items()}}
    if pred.samples is not None:
        arrays["samples"] = pred.samples.numpy()
    if "score" in pred.extras:
        arrays["epistemic_score"] = pred.extras["score"].numpy()
    files = [out / name for name in ("predictions.txt", "ground_truth.txt", "uncertainty.txt", "samples.npz")]
    with atomic_paths(*files, parents=True) as (predictions, ground_truth, uncertainty_file, samples):  # all or none
        write_pose_file(predictions, names, pred.point.double().numpy())
        write_pose_file(ground_truth, names, np.asarray(ds.world_from_cam, dtype=np.float64))
        write_uncertainty_file(uncertainty_file, names, uncertainty)
        atomic_savez(samples, **arrays)
    logger.info("scored %d images with %s -> %s", len(names), method.name, out)
    return out
