"""The ``reloc evaluate`` stage: train (or load) uncertainty methods and evaluate them on datasets.

    main(EvaluateConfig(train="data/corridor/train", data=("data/corridor/test", "data/corridor/yaw"),
                        methods=("cvae", "bpn"), out="outputs/eval"))

Each ``data`` directory is one scene of the report (named after the directory); ``pooled`` adds
their union as one more scene, so that test and OOD frames are ranked together. A frame is OOD when
its OOD family says its level is not in distribution (:func:`synth_scenes.ood_labels`: ``light`` at
scale 1 and offsets at level 0 are in distribution); ``auroc_ood`` is reported where a scene has both
kinds. Scenes with test frames and OOD axes also get the per-axis metrics of
:func:`reloc.evaluation.axes.evaluate_axes` under ``axes``. Sampling methods (CVAE, BPN, RVL) are
scored with the closest-10 % rule on ``samples`` samples per image, HR-APR on its single prediction
(METHOD.md §8). Backbone features are computed once per dataset and shared by every method that
accepts them (same frozen backbone); RVL runs its own backbone passes. Combinations (e.g.
``cvae+hrapr``) reuse their fitted components and standardise on the scene's in-distribution frames.

Writes into ``out``: the report of :func:`reloc.evaluation.report.write_report` (``metrics.json``,
``table.md``, ``table.csv``, ``per_image/``, ``figures/``, ``report.html``),
``predictions/<method>/<scene>.npz`` (point, samples, uncertainty, names) and ``timings.json``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reloc.backbones import backbone_fingerprint
from reloc.config import get_preset
from reloc.evaluation.axes import IN_DISTRIBUTION, FrameLabels, evaluate_axes, finite_uncertainty
from reloc.evaluation.protocol import evaluate_predictions
from reloc.evaluation.report import slug, write_report
from reloc.io import atomic_savez, atomic_write_json, check_output_dir
from reloc.methods.base import CombinedMethod, EvalContext, Prediction, UncertaintyMethod, load_method, make_method
from reloc.registry import METHODS, get_method
from reloc.runtime import extract_features, pick_device, set_threads
from synth_scenes import load_dataset

__all__ = ["EvaluateConfig", "main", "scene_names"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluateConfig:
    """Inputs of :func:`main`.

    data: test dataset directories (one scene each); methods: registered names (``reloc.registry``);
    checkpoints: folder of ``<method>.pt`` (loaded if present; trained ones are written there; default
    ``out/checkpoints``); train: training dataset directory (needed for any method without a checkpoint);
    preset: model/training preset for training; iterations: override of the preset's iterations;
    samples: pose samples per image (CVAE samples, BPN/RVL passes); n, m: the CVAE score's N and M;
    method_options: constructor options per method, e.g. {"rvl": {"passes": 20}};
    numbing_threshold_m: translation threshold of the numbing analysis (None = off);
    pooled: also evaluate the union of all ``data`` as the scene "pooled"; retrain: ignore checkpoints.
    """

    data: tuple[str, ...]
    out: str
    methods: tuple[str, ...] = ("cvae", "bpn", "rvl", "hrapr")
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", tuple(self.data))
        object.__setattr__(self, "methods", tuple(self.methods))
        if not self.data:
            raise ValueError("need at least one --data directory")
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
        if self.checkpoints is None and self.train is None:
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
        scene_names(self.data)
        check_output_dir(self.out, "evaluation output folder")
        if self.checkpoints is not None:
            check_output_dir(self.checkpoints, "checkpoint folder")

    def options_for(self, name: str) -> dict[str, Any]:
        opts = dict(self.method_options.get(name, {}))
        if name == "cvae":
            opts = {"n": self.n, "m": self.m, **opts}
        return opts

    def model_methods(self) -> list[str]:
        """The methods to load or train: the listed model methods and every combination's components."""
        out: list[str] = []
        for name in self.methods:
            for part in (*get_method(name).components, name):
                if part not in out and not get_method(part).components:
                    out.append(part)
        return out


def scene_names(paths: tuple[str, ...]) -> list[str]:
    """One distinct report name per dataset folder (``test``, or ``corridor/test`` where names clash)."""
    names = [Path(p).resolve().name for p in paths]
    if len(set(names)) < len(names):  # e.g. corridor/test and hall/test
        names = [f"{Path(p).resolve().parent.name}/{Path(p).resolve().name}" for p in paths]
    if len(set(names)) < len(names):
        raise ValueError(f"--data directories must have distinct names, got {list(paths)}")
    return names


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
        if cfg.train is None:
            raise FileNotFoundError(f"no checkpoint {path} for {name!r} and no --train dataset to train it on")
        if train_ds is None:
            train_ds = load_dataset(cfg.train)
        method = make_method(name, **cfg.options_for(name))
        raw = None
        if method.accepts_features and model_cfg.freeze_backbone and train_cfg.cache_features:
            if train_raw is None:  # every method builds the same seeded frozen backbone: extract once
                with torch.random.fork_rng(devices=[]):
                    extractor = get_method("cvae").model_class(model_cfg).to(device)
                train_raw = extract_features(extractor, train_ds.images, progress=cfg.progress)
            raw = train_raw
        logger.info("training %s on %s (%d frames, preset %s)", name, cfg.train, len(train_ds.images), cfg.preset)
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
                "data": str(cfg.train),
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
    cfg: EvaluateConfig, name: str, pred: Prediction, gt: np.ndarray, labels: FrameLabels, names: list[str], scene: str
) -> dict:
    use_samples = pred.samples is not None and (get_method(name).sampling or bool(get_method(name).components))
    est = (pred.samples if use_samples else pred.point).double().numpy()
    u, n_bad = finite_uncertainty(pred.uncertainty)
    ood = ~labels.in_distribution
    m = evaluate_predictions(
        est,
        gt,
        u,
        is_ood=ood if (ood.any() and not ood.all()) else None,
        distance=labels.distance,
        numbing_threshold_m=cfg.numbing_threshold_m,
        scene_name=scene,
        names=names,
        closest_fraction=cfg.closest_fraction,
    )
    m["n_nonfinite_uncertainty"] = n_bad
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
    cls = get_method(name)
    combo: CombinedMethod = make_method(name, **cfg.options_for(name))  # type: ignore[assignment]
    combo.attach({c: fitted[c] for c in cls.components})
    return combo.combine(
        {c: preds[c] for c in cls.components}, EvalContext(labels.family, labels.in_distribution, cfg.seed)
    )


def main(cfg: EvaluateConfig) -> Path:
    """Train/load, predict, evaluate, write the report; returns the output folder."""
    out = check_output_dir(cfg.out, "evaluation output folder")
    ckpt_dir = Path(cfg.checkpoints) if cfg.checkpoints else out / "checkpoints"
    set_threads()
    device = pick_device(cfg.device)
    fitted, train_seconds = _obtain_methods(cfg, ckpt_dir, device)
    scenes = scene_names(cfg.data)
    results: dict[str, dict[str, dict]] = {name: {} for name in cfg.methods}
    timings: dict[str, dict] = {
        name: {"train_seconds": train_seconds.get(name), "predict_ms_per_image": {}} for name in cfg.model_methods()
    }
    parts: list[tuple[list[str], np.ndarray, FrameLabels, dict[str, Prediction]]] = []
    for scene, path in zip(scenes, cfg.data):
        ds = load_dataset(path)
        gt = np.asarray(ds.world_from_cam, dtype=np.float64)
        labels = FrameLabels.from_meta(ds.meta)
        names = [str(x) for x in ds.meta["name"]]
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
            r = results[name][scene] = _metrics(cfg, name, preds[name], gt, labels, names, scene)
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
    if cfg.pooled and len(cfg.data) > 1:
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
            results[name]["pooled"] = _metrics(cfg, name, pred, gt, labels, names, "pooled")
        report_scenes.append("pooled")
    write_report(results, out, scenes=report_scenes, figures=cfg.figures)
    atomic_write_json(out / "timings.json", timings)
    return out
