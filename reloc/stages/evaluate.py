"""The ``reloc evaluate`` stage: train (or load) uncertainty methods and evaluate them on datasets.

    main(EvaluateConfig(train="data/corridor/train", data=("data/corridor/test", "data/corridor/yaw"),
                        methods=("cvae", "bpn"), out="outputs/eval"))

Real and custom datasets (:mod:`reloc.datasets`) come as ``datasets`` (one :class:`DatasetSpec` per
test split, a scene of the report each) with ``train_dataset`` (the split to train on):

    main(EvaluateConfig(datasets=(DatasetSpec("7scenes", "/data/7scenes", "chess", "test"),),
                        train_dataset=DatasetSpec("7scenes", "/data/7scenes", "chess", "train"),
                        methods=("cvae", "hrapr"), out="outputs/eval_chess"))

Their images are read once and fitted to the models' ``resize_shorter`` square. Real datasets carry
no OOD labels: every frame is in distribution, so ``auroc_ood`` and the per-axis metrics are not
reported (the Spearman correlations, AUSE and the numbing-filtered correlations are).

Each ``data`` directory is one scene of the report (named after the directory); ``pooled`` adds
their union as one more scene, so that test and OOD frames are ranked together. A frame is OOD when
its OOD family says its level is not in distribution (:func:`synth_scenes.ood_labels`: ``light`` at
scale 1 and offsets at level 0 are in distribution); ``auroc_ood`` is reported where a scene has both
kinds. Scenes with test frames and OOD axes also get the per-axis metrics of
:func:`reloc.evaluation.axes.evaluate_axes` under ``axes``. Sampling methods (CVAE, BPN, RVL) are
scored with the closest-10 % rule on ``samples`` samples per image, HR-APR on its single prediction
(docs/method.md §8). Backbone features are computed once per dataset and shared by every method that
accepts them (same frozen backbone); RVL runs its own backbone passes. Combinations (e.g.
``cvae+hrapr``) reuse their fitted components and standardise on the scene's in-distribution frames.

Writes into ``out``: the report of :func:`reloc.evaluation.report.write_report` (``metrics.json``,
``table.md``, ``table.csv``, ``per_image/``, ``figures/``, ``report.html``),
``predictions/<method>/<scene>.npz`` (point, samples, uncertainty, names) and ``timings.json``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reloc.backbones import backbone_fingerprint
from reloc.config import get_preset
from reloc.datasets import DatasetSpec, PoseDataset, open_dataset
from reloc.datasets.synthetic import load_synthetic
from reloc.evaluation.axes import IN_DISTRIBUTION, FrameLabels, evaluate_axes, finite_uncertainty
from reloc.evaluation.protocol import evaluate_predictions
from reloc.evaluation.report import slug, write_report
from reloc.io import atomic_savez, atomic_write_json, check_output_dir
from reloc.methods.base import (
    EvalContext,
    Prediction,
    UncertaintyMethod,
    combine_fitted,
    load_method,
    make_method,
    pose_estimate,
    shared_features,
)
from reloc.registry import METHODS, default_methods, get_method, model_methods
from reloc.runtime import pick_device, set_threads

__all__ = ["EvaluateConfig", "main", "scene_names"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluateConfig:
    """Inputs of :func:`main`.

    data: test dataset directories (synth_scenes, one scene each) -- or datasets: test splits of
    registered datasets (:class:`reloc.datasets.DatasetSpec`, one scene each); methods: registered names
    (``reloc.registry``); checkpoints: folder of ``<method>.pt`` (loaded if present; trained ones are
    written there; default ``out/checkpoints``); train: training dataset directory -- or train_dataset:
    the training split -- (needed for any method without a checkpoint);
    preset: model/training preset for training; iterations: override of the preset's iterations;
    samples: pose samples per image (CVAE samples, BPN/RVL passes); n, m: the score's N and M, for every
    method whose constructor takes them (``sample_count_options``: the CVAE, the CVAE ensemble);
    method_options: constructor options per method, e.g. {"rvl": {"passes": 20}};
    numbing_threshold_m: translation threshold of the numbing analysis (None = off);
    pooled: also evaluate the union of all ``data`` as the scene "pooled"; retrain: ignore checkpoints.
    """

    data: tuple[str, ...] = ()
    out: str = "outputs/eval"
    methods: tuple[str, ...] = field(default_factory=lambda: default_methods(costly=False, combinations=False))
    checkpoints: str | None = None
    train: str | None = None
    preset: str = "cpu"
    iterations: int | None = None
    samples: int = 100
    n: int = 100
    m: int = 100
    seed: int = 0
    method_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    numbing_threshold_m: float | None = None
    closest_fraction: float = 0.1
    pooled: bool = False
    retrain: bool = False
    device: str = "auto"
    figures: bool = True
    progress: bool = True
    datasets: tuple[DatasetSpec, ...] = ()
    train_dataset: DatasetSpec | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", tuple(self.data))
        object.__setattr__(self, "datasets", tuple(self.datasets))
        object.__setattr__(self, "methods", tuple(self.methods))
        if bool(self.data) == bool(self.datasets):
            raise ValueError("need --data TEST_DIR (synth_scenes) or --dataset KIND --root R --scene S, not both")
        if self.train is not None and self.train_dataset is not None:
            raise ValueError("give --train TRAIN_DIR (synth_scenes) or a training split of --dataset, not both")
        for spec in (*self.datasets, *([self.train_dataset] if self.train_dataset else [])):
            if not isinstance(spec, DatasetSpec):
                raise ValueError(f"datasets must be DatasetSpec, got {type(spec).__name__}")
            spec.check()
        if not self.methods:
            raise ValueError("need at least one method")
        for name in self.methods:
            get_method(name)  # one line listing the known names
        if len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods listed twice: {list(self.methods)}")
        unknown = sorted(set(self.method_options) - set(METHODS))
        if unknown:
            raise ValueError(f"method_options for unknown methods: {unknown}")
        for name, opts in self.method_options.items():
            make_method(name, **opts)  # unknown options listed
        if self.checkpoints is None and self.train is None and self.train_dataset is None:
            raise ValueError("need --train TRAIN_DIR (to train) or --checkpoints DIR (to load), or both")
        get_preset(self.preset)
        for name in ("samples", "n", "m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                raise ValueError(f"--{name} must be an integer in [1, 100000], got {v!r}")
        if self.iterations is not None and not 1 <= self.iterations <= 10_000_000:
            raise ValueError(f"--iterations must be in [1, 10000000], got {self.iterations}")
        if self.numbing_threshold_m is not None and not self.numbing_threshold_m > 0:
            raise ValueError(f"--numbing-threshold must be > 0 metres, got {self.numbing_threshold_m}")
        if not 0.0 < self.closest_fraction <= 1.0:
            raise ValueError(f"closest_fraction must be in (0, 1], got {self.closest_fraction}")
        for d in self.data:
            if not Path(d).is_dir():
                raise FileNotFoundError(f"--data {d}: no such dataset folder")
        self.scene_names()
        check_output_dir(self.out, "evaluation output folder")
        if self.checkpoints is not None:
            check_output_dir(self.checkpoints, "checkpoint folder")

    def scene_names(self) -> list[str]:
        """The report's scene name of each test set (``data`` folders or ``datasets`` splits)."""
        return scene_names(self.data) if self.data else spec_scene_names(self.datasets)

    @property
    def train_label(self) -> str | None:
        """The training data, as checkpoint metadata names it."""
        return self.train_dataset.label if self.train_dataset is not None else self.train

    def options_for(self, name: str) -> dict[str, Any]:
        """``n`` / ``m`` where the method takes them (``sample_count_options``), then ``method_options``."""
        counts = {k: getattr(self, k) for k in getattr(get_method(name), "sample_count_options", ())}
        return {**counts, **self.method_options.get(name, {})}

    def model_methods(self) -> list[str]:
        """The methods to load or train: the listed model methods and every combination's components."""
        return model_methods(self.methods)


def scene_names(paths: tuple[str, ...]) -> list[str]:
    """One distinct report name per dataset folder (``test``, or ``corridor/test`` where names clash)."""
    names = [Path(p).resolve().name for p in paths]
    if len(set(names)) < len(names):  # e.g. corridor/test and hall/test
        names = [f"{Path(p).resolve().parent.name}/{Path(p).resolve().name}" for p in paths]
    if len(set(names)) < len(names):
        raise ValueError(f"--data directories must have distinct names, got {list(paths)}")
    return names


def spec_scene_names(specs: tuple[DatasetSpec, ...]) -> list[str]:
    """One distinct report name per dataset split: its scene (``chess``), or ``chess/test`` where the
    same scene comes with several splits."""
    names = [s.name for s in specs]
    if len(set(names)) < len(names):
        names = [f"{s.name}/{s.split}" for s in specs]
    if len(set(names)) < len(names):
        raise ValueError(f"--dataset splits must be distinct, got {[s.label for s in specs]}")
    return names


def _test_sets(cfg: EvaluateConfig, size: int) -> Iterator[PoseDataset]:
    """The test sets, one at a time, in memory: synth_scenes folders as stored, dataset splits fitted to
    ``size``."""
    for path in cfg.data:
        yield load_synthetic(path, split="all", in_memory=True)
    for spec in cfg.datasets:
        yield open_dataset(spec, image_size=size, progress=cfg.progress)


def _train_set(cfg: EvaluateConfig, size: int) -> PoseDataset:
    if cfg.train_dataset is not None:
        return open_dataset(cfg.train_dataset, image_size=size, progress=cfg.progress)
    return load_synthetic(cfg.train, split="all", in_memory=True)


def frame_labels(ds: PoseDataset) -> tuple[FrameLabels, bool]:
    """Per-frame OOD labels of a test set and whether it has any: synth_scenes meta
    (:meth:`FrameLabels.from_meta`), else every frame an in-distribution test frame."""
    if "split" in ds.meta and "ood_family" in ds.meta:
        return FrameLabels.from_meta(ds.meta), True
    n = len(ds)
    return FrameLabels.build([IN_DISTRIBUTION] * n, np.zeros(n), np.zeros(n)), False


def _backbone_key(model: Any) -> tuple:
    """Models with equal keys compute identical raw features (frozen backbone, same preprocessing)."""
    c = model.config
    return (c.backbone, c.image_size, c.resize_shorter, backbone_fingerprint(model.backbone))


def _obtain_methods(cfg: EvaluateConfig, ckpt_dir: Path, device: torch.device) -> tuple[dict, dict]:
    """Load or train every model method. -> ({name: method}, {name: training seconds or None})."""
    preset = get_preset(cfg.preset)
    model_cfg = preset.model
    train_cfg = preset.train if cfg.iterations is None else preset.train.replace(iterations=cfg.iterations)
    methods: dict[str, UncertaintyMethod] = {}
    train_seconds: dict[str, float | None] = {}
    train_ds = train_raw = None
    for name in cfg.model_methods():
        path = ckpt_dir / f"{name}.pt"
        if path.is_file() and not cfg.retrain:
            logger.info("loading %s from %s", name, path)
            methods[name] = load_method(path, name=name, map_location=device, **cfg.options_for(name))
            train_seconds[name] = None
            continue
        if cfg.train_label is None:
            raise FileNotFoundError(f"no checkpoint {path} for {name!r} and no --train dataset to train it on")
        if train_ds is None:
            train_ds = _train_set(cfg, model_cfg.resize_shorter)
        method = make_method(name, **cfg.options_for(name))
        raw = None
        if method.accepts_features and model_cfg.freeze_backbone and train_cfg.cache_features:
            if train_raw is None:  # every method builds the same seeded frozen backbone: extract once
                (train_raw,) = shared_features(model_cfg, train_ds.images, device=device, progress=cfg.progress)
            raw = train_raw
        logger.info("training %s on %s (%d frames, preset %s)", name, cfg.train_label, len(train_ds), cfg.preset)
        t0 = time.perf_counter()
        result = method.fit(
            None if raw is not None else train_ds.images,
            torch.as_tensor(train_ds.world_from_cam),
            raw_features=raw,
            train_cfg=train_cfg,
            model_cfg=model_cfg,
            progress=cfg.progress,
            device=device,
        )
        train_seconds[name] = time.perf_counter() - t0
        method.save(
            path,
            meta={
                "preset": cfg.preset,
                "train_config": train_cfg.to_dict(),
                "data": str(cfg.train_label),
                "final_diagnostics": result.final,
                "ms_per_iter": result.ms_per_iter,
            },
        )
        methods[name] = method
    return methods, train_seconds


def _save_prediction(path: Path, pred: Prediction, names: list[str], gt: np.ndarray, labels: FrameLabels) -> None:
    arrays = {
        "names": np.asarray(names),
        "point": pred.point.numpy(),
        "uncertainty": pred.uncertainty.numpy(),
        "gt_world_from_cam": gt,
        "family": labels.family,
        "level": labels.level,
        "distance": labels.distance,
        "in_distribution": labels.in_distribution,
    }
    if pred.samples is not None:
        arrays["samples"] = pred.samples.numpy()
    atomic_savez(path, **arrays)


def _metrics(
    cfg: EvaluateConfig,
    name: str,
    pred: Prediction,
    gt: np.ndarray,
    labels: FrameLabels,
    names: list[str],
    scene: str,
    has_labels: bool = True,
) -> dict:
    est = pose_estimate(name, pred).double().numpy()
    u, n_bad = finite_uncertainty(pred.uncertainty)
    ood = ~labels.in_distribution
    m = evaluate_predictions(
        est,
        gt,
        u,
        is_ood=ood if (ood.any() and not ood.all()) else None,
        distance=labels.distance if has_labels else None,
        numbing_threshold_m=cfg.numbing_threshold_m,
        scene_name=scene,
        names=names,
        closest_fraction=cfg.closest_fraction,
    )
    m["n_nonfinite_uncertainty"] = n_bad
    m["per_image"].update(ood_family=labels.family, ood_level=labels.level)  # the report's uncertainty by level
    if (labels.family == IN_DISTRIBUTION).any() and labels.axes():
        m["axes"] = evaluate_axes(
            est,
            gt,
            u,
            labels,
            numbing_threshold_m=cfg.numbing_threshold_m,
            closest_fraction=cfg.closest_fraction,
            scene_name=scene,
        )["axes"]
    return m


def _combine(
    cfg: EvaluateConfig, name: str, fitted: dict, preds: dict[str, Prediction], labels: FrameLabels
) -> Prediction:
    """A combination's prediction from its components', standardised on the frames' in-distribution part."""
    context = EvalContext(labels.family, labels.in_distribution, cfg.seed)
    return combine_fitted(name, cfg.options_for(name), fitted, preds, context)


def main(cfg: EvaluateConfig) -> Path:
    """Train/load, predict, evaluate, write the report; returns the output folder."""
    out = check_output_dir(cfg.out, "evaluation output folder")
    ckpt_dir = Path(cfg.checkpoints) if cfg.checkpoints else out / "checkpoints"
    set_threads()
    device = pick_device(cfg.device)
    fitted, train_seconds = _obtain_methods(cfg, ckpt_dir, device)
    scenes = cfg.scene_names()
    size = max(m.model.config.resize_shorter for m in fitted.values())
    results: dict[str, dict[str, dict]] = {name: {} for name in cfg.methods}
    timings: dict[str, dict] = {
        name: {"train_seconds": train_seconds.get(name), "predict_ms_per_image": {}} for name in cfg.model_methods()
    }
    parts: list[tuple[list[str], np.ndarray, FrameLabels, dict[str, Prediction]]] = []
    labelled = []
    for scene, ds in zip(scenes, _test_sets(cfg, size)):
        gt = np.asarray(ds.world_from_cam, dtype=np.float64)
        labels, has_labels = frame_labels(ds)
        labelled.append(has_labels)
        names = list(ds.names)
        shared: dict[tuple, torch.Tensor] = {}  # raw features per backbone, computed once per dataset
        preds: dict[str, Prediction] = {}
        for name in cfg.model_methods():
            method = fitted[name]
            raw = None
            if method.accepts_features and method.model.config.freeze_backbone:
                key = _backbone_key(method.model)
                if key not in shared:
                    shared[key] = method.raw_features(ds.images, progress=cfg.progress)
                raw = shared[key]
            gen = torch.Generator(device=device).manual_seed(cfg.seed)
            t0 = time.perf_counter()
            preds[name] = method.predict(
                None if raw is not None else ds.images,
                raw_features=raw,
                n_samples=cfg.samples,
                generator=gen,
                progress=cfg.progress,
            )
            timings[name]["predict_ms_per_image"][scene] = 1000 * (time.perf_counter() - t0) / len(ds.images)
        for name in cfg.methods:
            if get_method(name).components:
                preds[name] = _combine(cfg, name, fitted, preds, labels)
            _save_prediction(out / "predictions" / slug(name) / f"{slug(scene)}.npz", preds[name], names, gt, labels)
            r = results[name][scene] = _metrics(cfg, name, preds[name], gt, labels, names, scene, has_labels)
            logger.info(
                "%s on %s: median %.3f m / %.2f deg, Spearman %.2f / %.2f",
                name,
                scene,
                r["median_translation_m"],
                r["median_rotation_deg"],
                r["spearman_translation"],
                r["spearman_rotation"],
            )
        parts.append(([f"{scene}/{x}" for x in names], gt, labels, preds))
    report_scenes = list(scenes)
    if cfg.pooled and len(scenes) > 1:
        names = [n for p in parts for n in p[0]]
        gt = np.concatenate([p[1] for p in parts])
        labels = FrameLabels(
            *(
                np.concatenate([getattr(p[2], k) for p in parts])
                for k in ("family", "level", "distance", "in_distribution")
            )
        )
        pooled = {name: Prediction.cat([p[3][name] for p in parts]) for name in cfg.model_methods()}
        for name in cfg.methods:
            pred = _combine(cfg, name, fitted, pooled, labels) if get_method(name).components else pooled[name]
            results[name]["pooled"] = _metrics(cfg, name, pred, gt, labels, names, "pooled", all(labelled))
        report_scenes.append("pooled")
    write_report(results, out, scenes=report_scenes, figures=cfg.figures)
    atomic_write_json(out / "timings.json", timings)
    return out
