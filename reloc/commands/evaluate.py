"""``reloc evaluate``: train (or load) uncertainty methods and evaluate them on synth_scenes datasets.

Examples::

    # train all four methods on the mapped trajectory, evaluate on a test and an OOD set
    reloc evaluate --train data/corridor/train --data data/corridor/test --data data/corridor/ood \\
        --methods cvae bpn rvl hrapr --preset cpu --out outputs/eval --n 32 --m 32

    # reuse checkpoints (DIR/<method>.pt); with --train, missing ones are trained and written there
    reloc evaluate --checkpoints outputs/ckpt --data data/corridor/test --out outputs/eval

Each ``--data`` directory is one scene of the report (named after the directory); ``--pooled``
adds their union as one more scene, so that test and OOD frames are ranked together (AUROC).
Frames with ``meta["split"] == "ood"`` and ``level > 0`` are the OOD positives; ``auroc_ood``
is reported where a scene has both kinds. Sampling methods (CVAE, BPN, RVL) are scored with the
closest-10 % rule on ``--samples`` samples per image, HR-APR on its single prediction
(METHOD.md §8). Backbone features are computed once per dataset and shared by every method that
accepts them (same frozen backbone); RVL runs its own backbone passes.

Writes into ``--out``: the report of :func:`reloc.evaluation.report.write_report`
(``metrics.json``, ``table.md``, ``table.csv``, ``per_image/``, ``figures/``),
``predictions/<method>/<scene>.npz`` (point, samples, uncertainty, names) and ``timings.json``
(training seconds, prediction milliseconds per image).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["HELP", "EvaluateConfig", "main", "configure_parser", "run", "load_scene", "ood_labels"]

HELP = "evaluate trained methods on a dataset (the paper's protocol)"

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluateConfig:
    """Inputs of :func:`main`.

    data: test dataset directories (one scene each); methods: names in ``reloc.methods.UNCERTAINTY_METHODS``;
    checkpoints: folder of ``<method>.pt`` (loaded if present; trained ones are written there);
    train: training dataset directory (needed for any method without a checkpoint);
    preset: model/training preset for training; iterations: override of the preset's iterations;
    samples: pose samples per image (CVAE samples, BPN/RVL passes); n, m: the CVAE score's N and M;
    method_options: extra constructor options per method, e.g. {"rvl": {"passes": 20}} (those of methods
        not evaluated are ignored);
    numbing_threshold_m: translation threshold of the numbing analysis (None = off);
    pooled: also evaluate the union of all ``data`` as the scene "pooled"; retrain: ignore existing checkpoints.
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
    method_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    numbing_threshold_m: float | None = None
    closest_fraction: float = 0.1
    pooled: bool = False
    retrain: bool = False
    device: str = "auto"
    figures: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        from reloc.config import get_preset
        from reloc.methods import UNCERTAINTY_METHODS, get_method

        if not self.data:
            raise ValueError("need at least one --data directory")
        if not self.methods:
            raise ValueError("need at least one method")
        for name in self.methods:
            get_method(name)  # clear error listing the known names
        unknown = set(self.method_options) - set(UNCERTAINTY_METHODS)
        if unknown:
            raise ValueError(f"method_options for unknown methods: {sorted(unknown)}")
        if len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods listed twice: {list(self.methods)}")
        if self.checkpoints is None and self.train is None:
            raise ValueError("need --train TRAIN_DIR (to train) or --checkpoints DIR (to load), or both")
        get_preset(self.preset)
        for name, val in (("samples", self.samples), ("n", self.n), ("m", self.m)):
            if val < 1:
                raise ValueError(f"--{name} must be >= 1, got {val}")
        if self.iterations is not None and self.iterations < 1:
            raise ValueError(f"--iterations must be >= 1, got {self.iterations}")
        if self.numbing_threshold_m is not None and not self.numbing_threshold_m > 0:
            raise ValueError(f"--numbing-threshold must be > 0 metres, got {self.numbing_threshold_m}")


# ----------------------------------------------------------------------------------------------
# data


def load_scene(path: str | os.PathLike):
    """A synth_scenes dataset (``.images``, ``.world_from_cam``, ``.meta``); the tests replace this."""
    from synth_scenes import load_dataset

    return load_dataset(path)


def ood_labels(meta: dict) -> Any:
    """True for OOD frames: ``split == "ood"`` and ``level > 0``. -> (N,) bool numpy array."""
    import numpy as np

    split = np.asarray(meta["split"]).astype(str)
    level = np.asarray(meta.get("level", np.ones(len(split))), dtype=float)
    return (split == "ood") & (level > 0)


def _scene_names(paths: tuple[str, ...]) -> list[str]:
    names = [Path(p).resolve().name for p in paths]
    if len(set(names)) < len(names):  # e.g. corridor/test and hall/test
        names = [f"{Path(p).resolve().parent.name}/{Path(p).resolve().name}" for p in paths]
    if len(set(names)) < len(names):
        raise ValueError(f"--data directories must have distinct names, got {list(paths)}")
    return names


# ----------------------------------------------------------------------------------------------
# methods


def _backbone_key(model) -> tuple:
    """Models with equal keys compute identical raw features (frozen backbone, same preprocessing)."""
    from reloc.backbones import backbone_fingerprint

    c = model.config
    return (c.backbone, c.image_size, c.resize_shorter, backbone_fingerprint(model.backbone))


def _obtain_methods(cfg: EvaluateConfig, device) -> tuple[dict, dict]:
    """Load or train every method. -> ({name: method}, {name: training seconds or None})."""
    import torch

    from reloc.baselines import PoseRegressor
    from reloc.config import get_preset
    from reloc.methods import get_method, make_method
    from reloc.train import extract_features

    preset = get_preset(cfg.preset)
    mcfg = preset.model
    tcfg = preset.train if cfg.iterations is None else preset.train.replace(iterations=cfg.iterations)
    ckpt_dir = Path(cfg.checkpoints) if cfg.checkpoints else Path(cfg.out) / "checkpoints"
    methods, train_seconds = {}, {}
    train_ds = train_raw = None
    for name in cfg.methods:
        options = dict(cfg.method_options.get(name, {}))
        if name == "cvae":
            options = {"n": cfg.n, "m": cfg.m, **options}
        path = ckpt_dir / f"{name}.pt"
        if path.is_file() and not cfg.retrain:
            logger.info("loading %s from %s", name, path)
            methods[name] = get_method(name).load(path, map_location=device, **options)
            train_seconds[name] = None
            continue
        if cfg.train is None:
            raise FileNotFoundError(f"no checkpoint {path} for {name!r} and no --train dataset to train it on")
        if train_ds is None:
            train_ds = load_scene(cfg.train)
        method = make_method(name, **options)
        raw = None
        if method.accepts_features and mcfg.freeze_backbone and tcfg.cache_features:
            if train_raw is None:  # every method builds the same seeded frozen backbone: extract once
                with torch.random.fork_rng(devices=[]):
                    extractor = PoseRegressor(mcfg).to(device)
                train_raw = extract_features(extractor, train_ds.images, progress=cfg.progress)
            raw = train_raw
        logger.info("training %s on %s (%d frames, preset %s)", name, cfg.train, len(train_ds.images), cfg.preset)
        t0 = time.perf_counter()
        result = method.fit(
            train_ds.images,
            torch.as_tensor(train_ds.world_from_cam),
            raw_features=raw,
            train_cfg=tcfg,
            model_cfg=mcfg,
            progress=cfg.progress,
            device=device,
        )
        train_seconds[name] = time.perf_counter() - t0
        method.save(
            path,
            meta={
                "preset": cfg.preset,
                "train_config": tcfg.to_dict(),
                "data": str(cfg.train),
                "final_diagnostics": result.final,
                "ms_per_iter": result.ms_per_iter,
            },
        )
        methods[name] = method
    return methods, train_seconds


# ----------------------------------------------------------------------------------------------
# the stage


def main(cfg: EvaluateConfig) -> Path:
    """Train/load, predict, evaluate, write the report; returns the output folder."""
    import numpy as np
    import torch

    from reloc.evaluation.protocol import evaluate_predictions
    from reloc.evaluation.report import slug, write_report
    from reloc.train import pick_device, set_threads

    set_threads()
    device = pick_device(cfg.device)
    out = Path(cfg.out)
    methods, train_seconds = _obtain_methods(cfg, device)

    scene_names = _scene_names(cfg.data)
    datasets = {name: load_scene(path) for name, path in zip(scene_names, cfg.data)}
    if cfg.pooled and len(datasets) > 1:
        datasets["pooled"] = None  # filled from the per-scene predictions below

    results: dict[str, dict[str, dict]] = {name: {} for name in methods}
    timings: dict[str, dict] = {
        name: {"train_seconds": train_seconds[name], "predict_ms_per_image": {}} for name in methods
    }
    for scene, ds in datasets.items():
        if ds is None:
            continue
        n_frames = len(ds.images)
        gt = np.asarray(ds.world_from_cam, dtype=np.float64)
        is_ood = ood_labels(ds.meta)
        names = [str(x) for x in ds.meta["name"]] if "name" in ds.meta else [f"{i:06d}" for i in range(n_frames)]
        shared: dict[tuple, torch.Tensor] = {}  # raw features per backbone, computed once per dataset
        for name, method in methods.items():
            raw = None
            if method.accepts_features and method.model.config.freeze_backbone:
                key = _backbone_key(method.model)
                if key not in shared:
                    t0 = time.perf_counter()
                    shared[key] = method.raw_features(ds.images, progress=cfg.progress)
                    timings[name].setdefault("feature_ms_per_image", {})[scene] = (
                        1000 * (time.perf_counter() - t0) / n_frames
                    )
                raw = shared[key]
            generator = torch.Generator(device=device).manual_seed(cfg.seed)
            t0 = time.perf_counter()
            pred = method.predict(
                None if raw is not None else ds.images,
                raw_features=raw,
                n_samples=cfg.samples,
                generator=generator,
                progress=cfg.progress,
            )
            timings[name]["predict_ms_per_image"][scene] = 1000 * (time.perf_counter() - t0) / n_frames
            _save_prediction(out / "predictions" / slug(name) / f"{slug(scene)}.npz", pred, names, gt, is_ood)
            results[name][scene] = _evaluate(evaluate_predictions, pred, gt, is_ood, names, scene, cfg)
            logger.info(
                "%s on %s: median %.3f m / %.2f deg, Spearman %.2f / %.2f",
                name,
                scene,
                results[name][scene]["median_translation_m"],
                results[name][scene]["median_rotation_deg"],
                results[name][scene]["spearman_translation"],
                results[name][scene]["spearman_rotation"],
            )
    if "pooled" in datasets:
        for name in methods:
            parts = [
                np.load(out / "predictions" / slug(name) / f"{slug(s)}.npz", allow_pickle=False) for s in scene_names
            ]
            pred = _PooledPrediction(parts)
            names = [f"{s}/{x}" for s, p in zip(scene_names, parts) for x in p["names"]]
            results[name]["pooled"] = _evaluate(evaluate_predictions, pred, pred.gt, pred.is_ood, names, "pooled", cfg)

    write_report(results, out, scenes=list(datasets), figures=cfg.figures)
    _write_json(out / "timings.json", timings)
    return out


def _evaluate(evaluate_predictions, pred, gt, is_ood, names, scene, cfg: EvaluateConfig) -> dict:
    import numpy as np

    est = pred.samples if pred.samples is not None else pred.point
    labels = is_ood if (is_ood.any() and not is_ood.all()) else None  # AUROC needs both kinds
    return evaluate_predictions(
        np.asarray(est, dtype=np.float64),
        gt,
        np.asarray(pred.uncertainty, dtype=np.float64),
        is_ood=labels,
        numbing_threshold_m=cfg.numbing_threshold_m,
        scene_name=scene,
        names=names,
        closest_fraction=cfg.closest_fraction,
    )


class _PooledPrediction:
    """The union of saved per-scene predictions (point, samples, uncertainty, gt, OOD labels)."""

    def __init__(self, parts) -> None:
        import numpy as np

        self.point = np.concatenate([p["point"] for p in parts])
        self.uncertainty = np.concatenate([p["uncertainty"] for p in parts])
        has = ["samples" in p.files for p in parts]
        self.samples = np.concatenate([p["samples"] for p in parts]) if all(has) else None
        self.gt = np.concatenate([p["gt_world_from_cam"] for p in parts])
        self.is_ood = np.concatenate([p["is_ood"] for p in parts])


def _save_prediction(path: Path, pred, names, gt, is_ood) -> None:
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "names": np.asarray(names),
        "point": pred.point.numpy(),
        "uncertainty": pred.uncertainty.numpy(),
        "gt_world_from_cam": gt,
        "is_ood": is_ood,
    }
    if pred.samples is not None:
        arrays["samples"] = pred.samples.numpy()
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


# ----------------------------------------------------------------------------------------------
# command line


def configure_parser(parser: argparse.ArgumentParser) -> None:
    from reloc.methods import UNCERTAINTY_METHODS

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = (
        "Each --data directory is one scene; frames with split 'ood' and level > 0 count as OOD.\n"
        "Checkpoints are DIR/<method>.pt; with --train, missing ones are trained and written there\n"
        "(default DIR: OUT/checkpoints)."
    )
    parser.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="TEST_DIR",
        help="synth_scenes test/OOD dataset (repeat for several scenes)",
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        default=list(UNCERTAINTY_METHODS),
        metavar="NAME",
        help=f"methods to evaluate (default: all of {', '.join(UNCERTAINTY_METHODS)})",
    )
    parser.add_argument("--checkpoints", metavar="DIR", help="folder of <method>.pt checkpoints")
    parser.add_argument("--train", metavar="TRAIN_DIR", help="training dataset for methods without a checkpoint")
    parser.add_argument("--preset", default="cpu", help="model/training preset: paper, cpu, tiny (default cpu)")
    parser.add_argument("--iterations", type=int, help="override the preset's training iterations")
    parser.add_argument("--retrain", action="store_true", help="train even where a checkpoint exists")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--samples", type=int, default=100, help="pose samples per image: CVAE samples, BPN/RVL passes (default 100)"
    )
    parser.add_argument("--n", type=int, default=100, help="CVAE score: generated poses N (default 100)")
    parser.add_argument("--m", type=int, default=100, help="CVAE score: importance samples M (default 100)")
    parser.add_argument("--rvl-passes", type=int, help="RVL passes (default: --samples); each is a backbone pass")
    parser.add_argument(
        "--pass-uncertainty",
        choices=("nll", "variance", "rotation_variance"),
        help="BPN/RVL uncertainty (default nll: NLL of the mean under the passes)",
    )
    parser.add_argument("--radius", type=float, help="HR-APR neighbour radius in metres (default 0.2)")
    parser.add_argument(
        "--numbing-threshold",
        type=float,
        metavar="M",
        dest="numbing_threshold_m",
        help="also report correlations on images with translation error < M metres",
    )
    parser.add_argument("--pooled", action="store_true", help="also evaluate all --data together (scene 'pooled')")
    parser.add_argument("--seed", type=int, default=0, help="seed of the prediction generators")
    parser.add_argument("--device", default="auto", help="auto (cuda if available), cpu, cuda:0, ...")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true")


def _method_options(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    opts: dict[str, dict[str, Any]] = {}
    methods = set(args.methods)
    if args.rvl_passes is not None and "rvl" in methods:
        opts.setdefault("rvl", {})["passes"] = args.rvl_passes
    if args.pass_uncertainty is not None:
        for name in ("bpn", "rvl"):
            if name in methods:
                opts.setdefault(name, {})["uncertainty"] = args.pass_uncertainty
    if args.radius is not None and "hrapr" in methods:
        opts.setdefault("hrapr", {})["radius"] = args.radius
    return opts


def run(args: argparse.Namespace) -> int:
    cfg = EvaluateConfig(
        data=tuple(args.data),
        out=args.out,
        methods=tuple(args.methods),
        checkpoints=args.checkpoints,
        train=args.train,
        preset=args.preset,
        iterations=args.iterations,
        samples=args.samples,
        n=args.n,
        m=args.m,
        seed=args.seed,
        method_options=_method_options(args),
        numbing_threshold_m=args.numbing_threshold_m,
        pooled=args.pooled,
        retrain=args.retrain,
        device=args.device,
        figures=not args.no_figures,
        progress=not args.no_progress,
    )
    out = main(cfg)
    print((out / "table.md").read_text(encoding="utf-8"), end="")
    print(f"\nwrote {out / 'metrics.json'}")
    return 0


if __name__ == "__main__":
    import sys

    from reloc.cli import main as cli_main

    sys.exit(cli_main(["evaluate", *sys.argv[1:]]))
