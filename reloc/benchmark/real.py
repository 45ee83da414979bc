"""The benchmark on real data: every method trained on a scene's train split, evaluated on its test split.

    out = main(RealBenchmarkConfig(kind="7scenes", root="/data/7scenes", scenes=("chess", "fire"), seeds=(0, 1, 2)))
    # -> out/results.json, out/tables.md, out/cells/<scene>_s<seed>.json

For each (scene, seed) cell: the scene's splits are loaded through :mod:`reloc.datasets` (at most
``max_train_frames`` / ``max_test_frames``, evenly spaced; images read once and fitted to the model
input), the seeded frozen backbone computes the features every method shares, every method is trained
with the seed and predicts the test split with the same generator seed, and the evaluation stack
(:func:`reloc.evaluation.protocol.evaluate_predictions`) scores it: median errors (for sampling methods
the closest 10 % of the samples, docs/method.md §8), Spearman rho between uncertainty and translation /
rotation error, AUSE, and the numbing-filtered rho (threshold per dataset kind,
:data:`reloc.evaluation.protocol.DEFAULT_NUMBING_THRESHOLD_M`). Real datasets carry no OOD labels, so
no AUROC is reported, and the learned combination (fitted on OOD axes) cannot run.

Each cell is written atomically as soon as it is done; a rerun with the same configuration skips
finished cells (``resume``). The merge reads the cells in the configuration's order and writes
``results.json`` and ``tables.md``: per scene and averaged over scenes, mean ± std over seeds.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from reloc.benchmark.config import default_method_options, resolved_identity
from reloc.benchmark.run import cell_path, load_cell
from reloc.benchmark.tables import mean_std
from reloc.config import ModelConfig, TrainConfig, get_preset
from reloc.datasets import DatasetSpec, PoseDataset, open_dataset
from reloc.datasets.paths import check_folder_name
from reloc.evaluation.axes import IN_DISTRIBUTION, finite_uncertainty
from reloc.evaluation.protocol import DEFAULT_NUMBING_THRESHOLD_M, average_over_scenes, evaluate_predictions
from reloc.io import atomic_write_json, atomic_write_text, check_output_dir, config_digest, to_jsonable
from reloc.methods.base import (
    EvalContext,
    Prediction,
    UncertaintyMethod,
    combine_fitted,
    make_method,
    pose_estimate,
    shared_features,
)
from reloc.registry import default_methods, get_method, model_methods
from reloc.runtime import num_threads
from synth_scenes.environ import MAX_THREADS

__all__ = [
    "RealBenchmarkConfig",
    "HRAPR_RADIUS_M",
    "real_method_options",
    "main",
    "run_cell",
    "merge",
    "cell_path",
    "load_splits",
]

logger = logging.getLogger(__name__)

HRAPR_RADIUS_M: dict[str, float] = {"7scenes": 0.2, "cambridge": 1.5}
"""HR-APR's neighbourhood radius per dataset kind (docs/method.md §7: 0.2 m indoor, 1.5 m outdoor)."""

KIND_OPTIONS = ("radius",)
"""Method options the dataset kind sets (:meth:`RealBenchmarkConfig.options_for`), not the synthetic benchmark."""


def real_method_options() -> dict[str, dict[str, Any]]:
    """The synthetic benchmark's method options without those the dataset kind sets (HR-APR's radius)."""
    options = {m: {k: v for k, v in o.items() if k not in KIND_OPTIONS} for m, o in default_method_options().items()}
    return {m: o for m, o in options.items() if o}


METRICS = (
    "median_translation_m",
    "median_rotation_deg",
    "spearman_translation",
    "spearman_rotation",
    "ause_translation",
    "ause_rotation",
    "spearman_translation_filtered",
    "spearman_rotation_filtered",
)
"""The per-cell numbers aggregated over seeds."""


@dataclass(frozen=True)
class RealBenchmarkConfig:
    """What the real-data benchmark runs.

    kind / root / scenes / dataset_options: the dataset (:mod:`reloc.datasets`), one cell per scene and
    seed; train_split / test_split: what each cell trains and tests on; methods: registered names
    (combinations fit their components); method_options: constructor options per method (HR-APR's
    radius defaults to :data:`HRAPR_RADIUS_M` for the kind); preset / image_size / iterations: the
    models (``image_size`` None: the preset's; else crops of that size with ``resize_shorter`` equal);
    samples: pose samples per image; numbing_threshold_m: None = the kind's default (none for kinds
    without one); max_train_frames / max_test_frames: evenly spaced subsets for CPU runs (None: all).
    """

    kind: str
    root: str
    scenes: tuple[str, ...]
    out: str = "outputs/benchmark_real"
    seeds: tuple[int, ...] = (0, 1, 2)
    methods: tuple[str, ...] = field(default_factory=lambda: default_methods(costly=False, ood_labels=False))
    train_split: str = "train"
    test_split: str = "test"
    dataset_options: Mapping[str, Any] = field(default_factory=dict)
    preset: str = "cpu"
    image_size: int | None = None
    iterations: int = 800
    samples: int = 100
    method_options: Mapping[str, Mapping[str, Any]] = field(default_factory=real_method_options)
    numbing_threshold_m: float | None = None
    closest_fraction: float = 0.1
    max_train_frames: int | None = None
    max_test_frames: int | None = None
    resume: bool = True
    progress: bool = False
    threads: int = 1

    def __post_init__(self) -> None:
        for key in ("scenes", "seeds", "methods"):
            value = getattr(self, key)
            if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
                raise ValueError(f"{key} must be a list, got {value!r}")
            object.__setattr__(self, key, tuple(value))
            if not getattr(self, key):
                raise ValueError(f"need at least one of {key}")
            if len(set(getattr(self, key))) != len(getattr(self, key)):
                raise ValueError(f"{key} must not repeat, got {list(getattr(self, key))}")
        spec = self.spec(self.scenes[0], self.train_split)  # kind, root, options and split names checked
        object.__setattr__(self, "kind", spec.kind)
        object.__setattr__(self, "dataset_options", dict(spec.options))
        for scene in self.scenes:
            check_folder_name(scene, "scene")
        check_folder_name(self.test_split, "test split")
        if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be non-negative integers, got {list(self.seeds)}")
        for name in self.methods:
            get_method(name)  # one line listing the registered names
            if getattr(get_method(name), "needs_ood_labels", False):
                raise ValueError(f"method {name!r} is fitted on OOD axes, which real datasets do not have")
        if not isinstance(self.method_options, Mapping):
            raise ValueError("method_options must be a mapping of method name -> options")
        object.__setattr__(self, "method_options", {str(k): dict(v) for k, v in self.method_options.items()})
        for name in self.fitted_methods() + list(self.methods):
            make_method(name, **self.options_for(name))  # unknown options listed
        get_preset(self.preset)
        for key in ("iterations", "samples", "threads"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        if self.threads > MAX_THREADS:
            raise ValueError(f"threads must be <= {MAX_THREADS}, got {self.threads}")
        for key in ("image_size", "max_train_frames", "max_test_frames"):
            v = getattr(self, key)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, int) or v < (16 if key == "image_size" else 2)
            ):
                raise ValueError(f"{key} must be None or an integer >= {16 if key == 'image_size' else 2}, got {v!r}")
        if self.numbing_threshold_m is not None and not self.numbing_threshold_m > 0:
            raise ValueError(f"numbing_threshold_m must be > 0 metres, got {self.numbing_threshold_m}")
        if not 0.0 < self.closest_fraction <= 1.0:
            raise ValueError(f"closest_fraction must be in (0, 1], got {self.closest_fraction}")

    # -- derived --------------------------------------------------------------------------------

    def spec(self, scene: str, split: str) -> DatasetSpec:
        return DatasetSpec(self.kind, self.root, scene, split, self.dataset_options)

    @property
    def threshold_m(self) -> float | None:
        """The numbing threshold in use (the kind's default where none is given)."""
        return (
            self.numbing_threshold_m
            if self.numbing_threshold_m is not None
            else DEFAULT_NUMBING_THRESHOLD_M.get(self.kind)
        )

    def options_for(self, method: str) -> dict[str, Any]:
        """Registered defaults, then the kind's HR-APR radius, then ``method_options``."""
        opts = get_method(method).default_options()
        if "radius" in opts and self.kind in HRAPR_RADIUS_M:
            opts["radius"] = HRAPR_RADIUS_M[self.kind]
        return {**opts, **self.method_options.get(method, {})}

    def fitted_methods(self) -> list[str]:
        """The model methods a cell trains: the listed ones and every combination's components."""
        return model_methods(self.methods)

    def model_configs(self, seed: int) -> tuple[ModelConfig, TrainConfig]:
        preset = get_preset(self.preset)
        model = preset.model.replace(backbone_seed=seed)
        if self.image_size is not None:
            model = model.replace(image_size=self.image_size, resize_shorter=self.image_size)
        train = preset.train.replace(iterations=self.iterations, seed=seed, log_every=self.iterations)
        return model, train

    def replace(self, **changes: Any) -> RealBenchmarkConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(dataclasses.asdict(self))

    def cell_digest(self) -> str:
        """Hash of what defines a cell's numbers (not the output folder, the scenes or seeds listed), with
        what the preset and method names resolve to (:func:`~reloc.benchmark.config.resolved_identity`)."""
        resolved = resolved_identity(self.preset, tuple(self.methods) + tuple(self.fitted_methods()))
        return config_digest(
            {**self.to_dict(), "resolved": resolved}, exclude=("out", "scenes", "seeds", "resume", "progress")
        )


# ----------------------------------------------------------------------------------------------
# one cell


def load_splits(cfg: RealBenchmarkConfig, scene: str, size: int) -> tuple[PoseDataset, PoseDataset]:
    """The scene's train and test splits (subsampled, then images fitted to ``size``)."""
    out = []
    for split, limit in ((cfg.train_split, cfg.max_train_frames), (cfg.test_split, cfg.max_test_frames)):
        ds = open_dataset(cfg.spec(scene, split)).every(limit)
        out.append(ds.resized(size, progress=cfg.progress))
    return out[0], out[1]


def _fit(
    cfg: RealBenchmarkConfig,
    train: PoseDataset,
    raw: torch.Tensor | None,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
) -> tuple[dict[str, UncertaintyMethod], dict[str, dict]]:
    fitted, summary = {}, {}
    poses = torch.as_tensor(train.world_from_cam)
    for name in cfg.fitted_methods():
        t0 = time.perf_counter()
        method = make_method(name, **cfg.options_for(name))
        shared = raw is not None and method.accepts_features
        result = method.fit(
            None if shared else train.images,
            poses,
            raw_features=raw if shared else None,
            train_cfg=train_cfg,
            model_cfg=model_cfg,
            progress=cfg.progress,
        )
        fitted[name] = method
        summary[name] = {
            "train_seconds": time.perf_counter() - t0,
            "ms_per_iter": result.ms_per_iter,
            "collapsed": result.collapsed,
            **{k: result.final[k] for k in ("kl", "z_sensitivity_m") if k in result.final},
        }
    return fitted, summary


def _predict(
    cfg: RealBenchmarkConfig,
    fitted: dict[str, UncertaintyMethod],
    test: PoseDataset,
    raw: torch.Tensor | None,
    seed: int,
) -> dict[str, Prediction]:
    preds: dict[str, Prediction] = {}
    for name in cfg.fitted_methods():
        method = fitted[name]
        gen = torch.Generator().manual_seed(seed)
        if raw is not None and method.accepts_features:
            preds[name] = method.predict(raw_features=raw, n_samples=cfg.samples, generator=gen)
        else:
            preds[name] = method.predict(test.images, n_samples=cfg.samples, generator=gen)
    n = len(test)
    context = EvalContext(np.full(n, IN_DISTRIBUTION), np.ones(n, dtype=bool), seed=seed)  # no OOD labels
    for name in cfg.methods:
        if get_method(name).components:
            preds[name] = combine_fitted(name, cfg.options_for(name), fitted, preds, context)
    return preds


def _evaluate(cfg: RealBenchmarkConfig, name: str, pred: Prediction, test: PoseDataset, label: str) -> dict[str, Any]:
    est = pose_estimate(name, pred).double().numpy()
    u, n_bad = finite_uncertainty(pred.uncertainty)
    m = evaluate_predictions(
        est,
        test.world_from_cam,
        u,
        numbing_threshold_m=cfg.threshold_m,
        scene_name=label,
        closest_fraction=cfg.closest_fraction,
    )
    m.pop("per_image")
    m["n_nonfinite_uncertainty"] = n_bad
    return m


def run_cell(
    cfg: RealBenchmarkConfig, scene: str, seed: int, splits: tuple[PoseDataset, PoseDataset] | None = None
) -> dict[str, Any]:
    """Train every method on ``scene``'s train split with ``seed`` and evaluate it on the test split.
    ``splits``: the already loaded (train, test) of the scene. -> the cell's JSON-able result."""
    t0 = time.perf_counter()
    model_cfg, train_cfg = cfg.model_configs(seed)
    train, test = splits if splits is not None else load_splits(cfg, scene, model_cfg.resize_shorter)
    raw_train, raw_test = shared_features(model_cfg, train.images, test.images) or (None, None)
    fitted, training = _fit(cfg, train, raw_train, model_cfg, train_cfg)
    preds = _predict(cfg, fitted, test, raw_test, seed)
    label = f"{scene}/s{seed}"
    out = {
        "scene": scene,
        "seed": seed,
        "config_digest": cfg.cell_digest(),
        "n_train": len(train),
        "n_test": len(test),
        "methods": {name: _evaluate(cfg, name, preds[name], test, label) for name in cfg.methods},
        "training": training,
    }
    for name in cfg.methods:
        r = out["methods"][name]
        logger.info(
            "%s %s: median %.3f m / %.2f deg, Spearman %.2f / %.2f",
            label,
            name,
            r["median_translation_m"],
            r["median_rotation_deg"],
            r["spearman_translation"],
            r["spearman_rotation"],
        )
    out["seconds"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------------------------
# merge


def _stats(values: list[float | None]) -> dict[str, Any]:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return {"mean": float(np.mean(v)) if v else None, "std": float(np.std(v)) if v else None, "values": v}


def summarize(cells: list[dict], cfg: RealBenchmarkConfig) -> dict[str, Any]:
    """{"scenes": {scene: {method: {metric: stats}}}, "average": {method: {metric: stats}}}: mean ± std
    over seeds, the average being over scenes within each seed first."""
    by_scene: dict[str, Any] = {}
    for scene in cfg.scenes:
        sc = [c for c in cells if c["scene"] == scene]
        by_scene[scene] = {m: {k: _stats([c["methods"][m].get(k) for c in sc]) for k in METRICS} for m in cfg.methods}
    average: dict[str, Any] = {}
    for m in cfg.methods:
        per_seed = []
        for seed in cfg.seeds:
            scenes = {c["scene"]: c["methods"][m] for c in cells if c["seed"] == seed}
            per_seed.append(average_over_scenes(scenes))
        average[m] = {k: _stats([a.get(k) for a in per_seed]) for k in METRICS}
    return {"scenes": by_scene, "average": average}


def _ms(stats: dict) -> str:
    return mean_std(stats["values"])


def format_tables(summary: dict[str, Any], cells: list[dict], cfg: RealBenchmarkConfig) -> str:
    """Markdown: one table per scene and the average over scenes."""
    thr = cfg.threshold_m
    filtered = f"ρ(u, t-err) err < {thr:g} m" if thr else "ρ(u, t-err) filtered"
    head = f"| method | median t-err (m) | median r-err (°) | ρ(u, t-err) | ρ(u, r-err) | AUSE t (m) | AUSE r (°) | {filtered} |"
    lines: list[str] = []
    blocks = [(s, summary["scenes"][s]) for s in cfg.scenes] + [("Average over scenes", summary["average"])]
    for title, per_method in blocks:
        sc = [c for c in cells if c["scene"] == title]
        sizes = f"{sc[0]['n_train']} train / {sc[0]['n_test']} test frames, " if sc else ""
        lines += [f"\n### {title} ({sizes}{len(cfg.seeds)} seeds, mean ± std)\n", head, "|---" * 8 + "|"]
        for method, s in per_method.items():
            cols = [_ms(s[k]) for k in METRICS[:6]] + [_ms(s["spearman_translation_filtered"]) if thr else "n/a"]
            lines.append(f"| {method} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def merge(cfg: RealBenchmarkConfig, wall_seconds: float | None = None) -> Path:
    """Read every cell of ``cfg`` from ``cfg.out/cells`` and write ``results.json`` and ``tables.md``."""
    out = Path(cfg.out)
    cells = []
    for scene in cfg.scenes:
        for seed in cfg.seeds:
            cell = load_cell(cell_path(out, scene, seed), cfg)
            if cell is None:
                raise FileNotFoundError(f"benchmark cell {scene} seed {seed} is missing in {out / 'cells'}")
            cells.append(cell)
    summary = summarize(cells, cfg)
    model_cfg, _ = cfg.model_configs(cfg.seeds[0])
    wall = f", wall time {wall_seconds / 60:.1f} min" if wall_seconds is not None else ""
    header = (
        f"# Real-data benchmark: {cfg.kind}\n\nscenes {list(cfg.scenes)}, seeds {list(cfg.seeds)}, trained on "
        f"{cfg.train_split!r}, evaluated on {cfg.test_split!r}; preset {cfg.preset} ({model_cfg.image_size} px, "
        f"backbone {model_cfg.backbone}{' frozen' if model_cfg.freeze_backbone else ''}), {cfg.iterations} "
        f"iterations, {cfg.samples} samples{wall}. Sampling methods: error of the closest "
        f"{cfg.closest_fraction:.0%} of the samples. No OOD labels on real data: no AUROC.\n"
    )
    atomic_write_text(out / "tables.md", header + format_tables(summary, cells, cfg) + "\n")
    results = {"config": cfg.to_dict(), "summary": summary, "cells": cells, "wall_seconds": wall_seconds}
    atomic_write_json(out / "results.json", results)
    logger.info("wrote %s and %s", out / "results.json", out / "tables.md")
    return out


def main(cfg: RealBenchmarkConfig) -> Path:
    """Run the pending cells (each scene loaded once for all its seeds) and merge. -> the output folder."""
    out = check_output_dir(cfg.out, "benchmark output folder")
    for scene in cfg.scenes:
        cfg.spec(scene, cfg.train_split).check()
    t0 = time.perf_counter()
    todo = [(s, seed) for s in cfg.scenes for seed in cfg.seeds]
    if cfg.resume:
        todo = [(s, seed) for s, seed in todo if load_cell(cell_path(out, s, seed), cfg) is None]
    logger.info("real benchmark: %d of %d cells to run", len(todo), len(cfg.scenes) * len(cfg.seeds))
    loaded: dict[str, tuple[PoseDataset, PoseDataset]] = {}
    for scene, seed in tqdm(todo, desc="benchmark cells", disable=not cfg.progress):
        if scene not in loaded:
            loaded = {scene: load_splits(cfg, scene, cfg.model_configs(seed)[0].resize_shorter)}  # one scene at a time
        with num_threads(cfg.threads):
            cell = run_cell(cfg, scene, seed, loaded[scene])
        atomic_write_json(cell_path(out, scene, seed), cell)
    return merge(cfg, time.perf_counter() - t0)
