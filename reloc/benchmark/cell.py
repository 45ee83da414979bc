"""One benchmark cell: a (family, seed) pair, every method trained and evaluated on the same data.

The public stage API shared by the benchmark, the ablation and the distributed executors:

* :func:`prepare_cell` renders the data and computes the shared frozen-backbone features;
* :func:`fit_methods` trains every model method of the configuration on them;
* :func:`evaluate_method` evaluates one method's predictions with the one evaluation stack
  (:func:`reloc.evaluation.axes.evaluate_axes`) plus mode recovery on ambiguous families;
* :func:`run_cell` does all three and returns the cell's JSON-able result.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from reloc.benchmark.config import FAMILY_SPECS, BenchmarkConfig
from reloc.benchmark.sets import EvalSets, axis_novelty, pixel_novelty, render_sets
from reloc.config import ModelConfig, TrainConfig, get_preset, replace_checked
from reloc.evaluation.axes import IN_DISTRIBUTION, evaluate_axes, finite_uncertainty
from reloc.evaluation.modes import mode_recovery
from reloc.methods.base import EvalContext, Prediction, UncertaintyMethod, combine_fitted, make_method, shared_features
from reloc.metrics import spearman
from reloc.registry import get_method
from synth_scenes import Scene, get_renderer, make_scene

__all__ = [
    "Cell",
    "prepare_cell",
    "fit_methods",
    "predict_methods",
    "evaluate_method",
    "run_cell",
    "base_configs",
    "uses_shared_features",
    "reported",
    "SIGNAL_PREFIX",
]

SIGNAL_PREFIX = "signal:"
"""Prediction extras under this prefix are further uncertainty signals of a method, reported as ``name/term``."""

logger = logging.getLogger(__name__)


@dataclass
class Cell:
    """A prepared cell: its scene, rendered sets and the shared raw features (None without a frozen backbone)."""

    family: str
    seed: int
    scene: Scene
    sets: EvalSets
    model_cfg: ModelConfig
    train_cfg: TrainConfig
    raw_train: torch.Tensor | None
    raw_eval: torch.Tensor | None
    novelty: np.ndarray


def base_configs(cfg: BenchmarkConfig, seed: int) -> tuple[ModelConfig, TrainConfig]:
    """The preset's model and training configuration at the benchmark's image size, backbone and seed."""
    preset = get_preset(cfg.preset)
    model_over: dict[str, Any] = {"image_size": cfg.image_size, "resize_shorter": cfg.image_size, "backbone_seed": seed}
    if cfg.backbone is not None:
        model_over["backbone"] = cfg.backbone
    if cfg.pretrained is not None:
        model_over["pretrained"] = cfg.pretrained
    train_over: dict[str, Any] = {"iterations": cfg.iterations, "seed": seed, "log_every": cfg.iterations}
    if cfg.free_bits is not None:
        train_over["free_bits"] = cfg.free_bits
    return preset.model.replace(**model_over), preset.train.replace(**train_over)


def prepare_cell(cfg: BenchmarkConfig, family: str, seed: int) -> Cell:
    """Render the cell's data (poses from ``numpy.random.default_rng(seed)``) and its shared features."""
    spec = FAMILY_SPECS[family]
    scene = make_scene(spec.scene_family, seed=0, **dict(spec.params))
    renderer = get_renderer(cfg.image_size, cfg.image_size)
    sets = render_sets(
        scene,
        renderer,
        np.random.default_rng(seed),
        train_frames=cfg.train_frames,
        test_frames=cfg.test_frames,
        ood_frames=cfg.ood_frames,
        ood_families=cfg.ood_families,
    )
    model_cfg, train_cfg = base_configs(cfg, seed)
    raw_train, raw_eval = shared_features(model_cfg, sets.train_images, sets.frames.images) or (None, None)
    novelty = pixel_novelty(sets.train_images, sets.frames.images)
    return Cell(family, seed, scene, sets, model_cfg, train_cfg, raw_train, raw_eval, novelty)


def _method_configs(cfg: BenchmarkConfig, cell: Cell, name: str) -> tuple[ModelConfig, TrainConfig]:
    model_cfg = replace_checked(cell.model_cfg, cfg.model_overrides.get(name, {}), f"model_overrides[{name!r}]")
    train_over = dict(cfg.train_overrides.get(name, {}))
    factor = train_over.pop("iterations_factor", 1)
    if factor != 1:
        train_over["iterations"] = int(cell.train_cfg.iterations * factor)
        train_over["log_every"] = train_over["iterations"]
    train_cfg = replace_checked(cell.train_cfg, train_over, f"train_overrides[{name!r}]")
    return model_cfg, train_cfg


def fit_methods(cfg: BenchmarkConfig, cell: Cell) -> tuple[dict[str, UncertaintyMethod], dict[str, dict]]:
    """Train every model method the configuration needs. -> ({name: fitted}, {name: training summary})."""
    fitted, summary = {}, {}
    for name in cfg.fitted_methods():
        t0 = time.perf_counter()
        method = make_method(name, **cfg.options_for(name))
        model_cfg, train_cfg = _method_configs(cfg, cell, name)
        cached = method.accepts_features and model_cfg.freeze_backbone and cell.raw_train is not None
        if (
            cached
            and model_cfg.backbone_seed == cell.model_cfg.backbone_seed
            and model_cfg.backbone == cell.model_cfg.backbone
        ):
            result = method.fit(
                None,
                cell.sets.train_world_from_cam,
                raw_features=cell.raw_train,
                train_cfg=train_cfg,
                model_cfg=model_cfg,
                progress=cfg.progress,
            )
        else:
            result = method.fit(
                cell.sets.train_images,
                cell.sets.train_world_from_cam,
                train_cfg=train_cfg,
                model_cfg=model_cfg,
                progress=cfg.progress,
            )
        fitted[name] = method
        final = result.final
        summary[name] = {
            "train_seconds": time.perf_counter() - t0,
            "ms_per_iter": result.ms_per_iter,
            "collapsed": result.collapsed,
            **{k: final[k] for k in ("kl", "z_sensitivity_m", "kl_discrete", "components_used") if k in final},
        }
    return fitted, summary


def uses_shared_features(method: UncertaintyMethod, cell: Cell) -> bool:
    model = method.model
    return (
        method.accepts_features
        and cell.raw_eval is not None
        and model is not None
        and model.config.freeze_backbone
        and model.config.backbone_seed == cell.model_cfg.backbone_seed
        and model.config.backbone == cell.model_cfg.backbone
    )


def predict_methods(cfg: BenchmarkConfig, cell: Cell, fitted: dict[str, UncertaintyMethod]) -> dict[str, Prediction]:
    """Predictions of every listed method on the cell's evaluation frames (same generator seed for all)."""
    frames = cell.sets.frames
    preds: dict[str, Prediction] = {}
    for name in cfg.fitted_methods():
        method = fitted[name]
        gen = torch.Generator().manual_seed(cell.seed)
        if uses_shared_features(method, cell):
            preds[name] = method.predict(raw_features=cell.raw_eval, n_samples=cfg.samples, generator=gen)
        else:
            preds[name] = method.predict(frames.images, n_samples=cfg.samples, generator=gen)
    context = EvalContext(frames.labels.family, frames.labels.in_distribution, seed=cell.seed)
    for name in cfg.methods:
        if get_method(name).components:
            preds[name] = combine_fitted(name, cfg.options_for(name), fitted, preds, context)
    for name in cfg.methods:  # a method's extra signals (e.g. the ensemble's terms) are reported as name/term
        for key, value in preds[name].extras.items():
            if key.startswith(SIGNAL_PREFIX):
                preds[f"{name}/{key[len(SIGNAL_PREFIX) :]}"] = preds[name].with_uncertainty(value)
    return preds


def reported(cfg: BenchmarkConfig, preds: dict[str, Prediction]) -> list[str]:
    """The names a cell reports: the listed methods and their signals (``name/term``), in order."""
    out = []
    for name in cfg.methods:
        out.append(name)
        out += [k for k in preds if k.startswith(f"{name}/")]
    return out


def evaluate_method(cfg: BenchmarkConfig, cell: Cell, name: str, pred: Prediction) -> dict[str, Any]:
    """Metrics of one method (or ``method/signal``) on the cell (evaluation stack + mode recovery)."""
    frames = cell.sets.frames
    cls = get_method(name.split("/")[0])
    use_samples = cls.sampling or bool(cls.components and pred.samples is not None)
    est = pred.samples if (use_samples and pred.samples is not None) else pred.point
    res = evaluate_axes(
        est.double().numpy(),
        frames.world_from_cam,
        pred.uncertainty.double().numpy(),
        frames.labels,
        axes=cfg.ood_families,
        numbing_threshold_m=cfg.numbing_threshold_m,
        scene_name=f"{cell.family}/s{cell.seed}",
    )
    if FAMILY_SPECS[cell.family].ambiguous:
        test = np.flatnonzero(frames.labels.family == IN_DISTRIBUTION)
        shares, covered, totals = [], [], []
        for i in test:
            sym = cell.scene.symmetric_poses(frames.world_from_cam[i])
            s = pred.samples[i] if pred.samples is not None else pred.point[i : i + 1]
            share, cov, k = mode_recovery(s.double().numpy(), sym, cfg.mode_tol_m, cfg.mode_tol_deg)
            shares.append(share)
            covered.append(cov)
            totals.append(k)
        res["mode_share"] = float(np.mean(shares))
        res["modes_covered"] = float(np.mean(covered))
        res["modes_total"] = float(np.mean(totals))
        # what the score measures: rho(uncertainty, modes the samples cover) on in-distribution views
        u_test = finite_uncertainty(pred.uncertainty)[0][test]
        res["spearman_uncertainty_modes"] = spearman(u_test, np.asarray(covered)) if pred.samples is not None else None
    if "weights" in pred.extras:
        res["weights"] = pred.extras["weights"][0].tolist()
    return res


def run_cell(cfg: BenchmarkConfig, family: str, seed: int, *, return_fitted: bool = False) -> dict[str, Any]:
    """Prepare, fit, predict and evaluate one cell. -> JSON-able dict (``_fitted`` / ``_cell`` added with
    ``return_fitted``, for the numbing experiment)."""
    t0 = time.perf_counter()
    cell = prepare_cell(cfg, family, seed)
    t_data = time.perf_counter() - t0
    fitted, training = fit_methods(cfg, cell)
    preds = predict_methods(cfg, cell, fitted)
    frames = cell.sets.frames
    out: dict[str, Any] = {
        "family": family,
        "seed": seed,
        "config_digest": cfg.cell_digest(),
        "methods": {name: evaluate_method(cfg, cell, name, preds[name]) for name in reported(cfg, preds)},
        "training": training,
        "novelty_auroc": axis_novelty(cell.novelty, frames.labels),
        "timings": {"data_seconds": t_data},
    }
    for name in cfg.methods:
        logger.info(
            "%s seed %d %s: AUROC pooled %.3f",
            family,
            seed,
            name,
            out["methods"][name]["overall"].get("auroc_ood", float("nan")),
        )
    if cfg.store_frames:
        out["frames"] = {
            "family": frames.labels.family.tolist(),
            "level": frames.labels.level.tolist(),
            "in_distribution": frames.labels.in_distribution.tolist(),
            "novelty": cell.novelty.tolist(),
            "uncertainty": {  # the listed methods and their signals (name/term), so both get pooled AUROCs
                k: finite_uncertainty(preds[k].uncertainty)[0].tolist() for k in reported(cfg, preds)
            },
        }
    out["seconds"] = time.perf_counter() - t0
    if return_fitted:
        out["_fitted"] = fitted
        out["_cell"] = cell
    return out
