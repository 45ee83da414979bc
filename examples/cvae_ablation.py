"""Make the CVAE work, or show why not: options of the model and of its training, across seeds.

    python examples/cvae_ablation.py [--seeds 0 1 2] [--out outputs/ablation] [--group first|second|all] [--variants NAME ...]

On the ambiguous corridor (the benchmark's data pipeline, 64 px), trains the CVAE with one option
changed at a time against the ``cpu`` preset (free bits 2 nats): the paper's plain KL warm-up
(free bits 0), free bits 4, an image-conditioned encoder, a 4-d latent, periodic (Fourier)
features of z, a sigmoid-bounded translation output, K = 32 MC samples, 3x the iterations, the
landmark corridor (unambiguous) for contrast, and (second group) input-dependent noise, a discrete
latent component (C = 8, with free bits 2 and 0), the paper's sampling scale (K = 100, batch 128, at
1x and 3x the iterations), a fine-tuned (trainable) backbone and the median instead of the mean
of the samples' log-likelihoods (robustness to decoder extrapolation). ``--variants`` runs a subset (names
or unique substrings). Reports per option, mean ± std over seeds:
pooled OOD AUROC, AUROC per axis, rho(u, t-err), mode share, KL, z-sensitivity, #collapsed, and
#scores > 1e3 (decoder extrapolation). Then the score estimator's spread vs N = M and its cost on
the bundled model. Writes ``ablation.json`` and ``ablation.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

VARIANTS: dict[str, dict] = {
    "cpu preset (free bits 2)": {},
    "paper KL warm-up only (free bits 0)": {"train": {"free_bits": 0.0}},
    "free bits 4": {"train": {"free_bits": 4.0}},
    "image-conditioned encoder": {"model": {"encoder_uses_image": True}},
    "latent 4-d": {"model": {"latent_dim": 4}},
    "Fourier features of z (8, scale 1)": {"model": {"z_fourier_features": 8, "z_fourier_scale": 1.0}},
    "bounded translation": {"model": {"bounded_translation": True}},
    "K = 32": {"train": {"mc_samples": 32}},
    "3x iterations": {"train": {"iterations_factor": 3}},
    "landmark corridor (unambiguous)": {"family": "corridor_landmarks"},
    "input-dependent noise": {"model": {"noise_model": "heteroscedastic"}},
    "discrete latent C = 8": {"model": {"latent_components": 8}},
    "discrete latent C = 8, free bits 0": {"model": {"latent_components": 8}, "train": {"free_bits": 0.0}},
    "K = 100, batch 128": {"train": {"mc_samples": 100, "batch_size": 128}},
    "K = 100, batch 128, 3x iterations": {"train": {"mc_samples": 100, "batch_size": 128, "iterations_factor": 3}},
    "fine-tuned backbone": {"model": {"freeze_backbone": False}, "train": {"cache_features": False}},
    "median over samples (robust score)": {"method": {"aggregate": "median"}},
}


FIRST_GROUP = list(VARIANTS)[:10]  # the first study (docs/benchmark.md, "Ablation")
GROUPS = {
    "first": FIRST_GROUP,
    "second": [n for n in VARIANTS if n not in FIRST_GROUP] + [FIRST_GROUP[0]],
    "all": list(VARIANTS),
}


def select_variants(patterns: list[str] | None, group: str = "all") -> dict[str, dict]:
    """The variants named by ``patterns`` (exact names or unique substrings); the ``group``'s when None/empty."""
    if not patterns:
        return {n: VARIANTS[n] for n in GROUPS[group]}
    chosen = {}
    for pat in patterns:
        hits = [n for n in VARIANTS if n == pat] or [n for n in VARIANTS if pat in n]
        if len(hits) != 1:
            raise SystemExit(f"--variants {pat!r} matches {hits or 'nothing'}; choose from {list(VARIANTS)}")
        chosen[hits[0]] = VARIANTS[hits[0]]
    return chosen


def run_variant(name: str, spec: dict, seed: int, base) -> dict:
    from reloc.benchmark import AMBIGUOUS, FAMILY_SPECS, _evaluate, _render_sets
    from reloc.config import get_preset
    from reloc.methods import make_method
    from reloc.model import CVAE
    from reloc.train import extract_features
    from synth_scenes import get_renderer, make_scene

    family = spec.get("family", "corridor")
    sfam, params = FAMILY_SPECS[family]
    scene = make_scene(sfam, seed=0, **params)
    renderer = get_renderer(base.image_size, base.image_size)
    train_T, train_img, frames = _render_sets(scene, renderer, base, np.random.default_rng(seed))
    preset = get_preset("cpu")
    mcfg = preset.model.replace(image_size=base.image_size, resize_shorter=base.image_size, backbone_seed=seed)
    model_cfg = mcfg.replace(**spec.get("model", {}))
    tover = dict(spec.get("train", {}))
    iters = base.iterations * tover.pop("iterations_factor", 1)
    tcfg = preset.train.replace(iterations=iters, seed=seed, log_every=iters, **tover)
    meth = make_method("cvae", n=base.n, m=base.m, **spec.get("method", {}))
    t0 = time.perf_counter()
    gen = torch.Generator().manual_seed(seed)
    if model_cfg.freeze_backbone:
        feat_model = CVAE(mcfg)
        raw_train, raw_eval = extract_features(feat_model, train_img), extract_features(feat_model, frames["images"])
        res = meth.fit(None, train_T, raw_features=raw_train, train_cfg=tcfg, model_cfg=model_cfg)
        pred = meth.predict(raw_features=raw_eval, n_samples=base.samples, generator=gen)
    else:  # the backbone (same seeded initialisation) is trained with the CVAE on the images
        res = meth.fit(train_img, train_T, train_cfg=tcfg, model_cfg=model_cfg, progress=False)
        pred = meth.predict(frames["images"], n_samples=base.samples, generator=gen)
    ev = _evaluate(pred, frames, base, "cvae", scene, family in AMBIGUOUS)
    ev.update(
        kl=res.final["kl"],
        z_sensitivity_m=res.final["z_sensitivity_m"],
        collapsed=res.collapsed,
        seconds=time.perf_counter() - t0,
        ms_per_iter=res.ms_per_iter,
        kl_discrete=res.final.get("kl_discrete"),
        components_used=res.final.get("components_used"),
    )
    return ev


def estimator_study(levels=(8, 16, 32, 100), repeats: int = 5) -> list[dict]:
    """Spread of the score across generator seeds vs N = M, and its cost, on the bundled model."""
    from envs.cvae_reloc import bundled_checkpoint_path
    from reloc import load_checkpoint
    from synth_scenes import get_renderer, make_scene

    model = load_checkpoint(bundled_checkpoint_path())
    scene = make_scene("corridor", seed=0, landmarks=0)
    rng = np.random.default_rng(0)
    T = np.concatenate([scene.test_poses(16, rng), scene.ood_poses("yaw", 1.2, 16, rng)])
    feats = model.features(get_renderer(model.config.image_size, model.config.image_size).render_many(scene, T))
    ref = torch.stack(
        [
            model.epistemic_score(features=feats, n=100, m=100, generator=torch.Generator().manual_seed(100 + r))
            for r in range(3)
        ]
    ).mean(0)
    out = []
    for nm in levels:
        t = time.perf_counter()
        runs = torch.stack(
            [
                model.epistemic_score(features=feats, n=nm, m=nm, generator=torch.Generator().manual_seed(r))
                for r in range(repeats)
            ]
        )
        dt = (time.perf_counter() - t) / (repeats * len(T))
        from scipy.stats import spearmanr

        out.append(
            {
                "N=M": nm,
                "ms_per_image": 1000 * dt,
                "sd_across_seeds": float(runs.std(0).median()),
                "spearman_vs_N=M=100": float(spearmanr(runs.mean(0), ref).statistic),
                "spearman_between_two_runs": float(spearmanr(runs[0], runs[1]).statistic),
            }
        )
    return out


def _ms(v):
    from reloc.benchmark import mean_std

    return mean_std(list(v))


def main(
    seeds=(0, 1, 2),
    out="outputs/ablation",
    variants: list[str] | None = None,
    estimator: bool = True,
    group: str = "all",
) -> Path:
    from reloc.benchmark import BenchmarkConfig
    from reloc.train import set_threads

    set_threads()
    base = dataclasses.replace(BenchmarkConfig(), train_frames=500, iterations=800, ood_frames=16, test_frames=60)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results = {}
    for name, spec in select_variants(variants, group).items():
        results[name] = [run_variant(name, spec, s, base) for s in seeds]
        print(name, "AUROC pooled", _ms([r["auroc_pooled"] for r in results[name]]), flush=True)
    est = estimator_study() if estimator else []
    lines = [
        f"seeds {list(seeds)}, ambiguous corridor, 64 px, 500 training frames, 800 iterations (unless noted), "
        f"N = M = 32; wall time {(time.perf_counter() - t_start) / 60:.1f} min\n",
        "| variant | AUROC pooled | AUROC lateral | AUROC yaw | AUROC light | AUROC unseen | ρ(u, t-err) | mode share | t-err closest 10 % (m) | KL (nats) | z-sens (m) | collapsed | #u>1e3 | ms / it |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, rs in results.items():
        ax = lambda a: _ms([r["axes"][a]["auroc"] for r in rs if a in r["axes"]])  # noqa: E731
        lines.append(
            f"| {name} | {_ms([r['auroc_pooled'] for r in rs])} | {ax('lateral')} | {ax('yaw')} | {ax('light')} | "
            f"{ax('unseen')} | {_ms([r['rho_t_all'] for r in rs])} | {_ms([r.get('mode_share') for r in rs])} | "
            f"{_ms([r['median_t_err_m'] for r in rs])} | "
            f"{_ms([r['kl'] for r in rs])} | {_ms([r['z_sensitivity_m'] for r in rs])} | "
            f"{sum(r['collapsed'] for r in rs)}/{len(rs)} | {sum(r['n_uncertainty_over_1e3'] for r in rs)} | "
            f"{np.mean([r.get('ms_per_iter', np.nan) for r in rs]):.0f} |"
        )
    if est:
        lines += [
            "",
            "Score estimator (bundled model, 16 test + 16 yaw-1.2 views, 5 generator seeds):",
            "",
            "| N = M | ms / image | median sd across seeds (nats) | ρ vs N = M = 100 | ρ between two runs |",
            "|---|---|---|---|---|",
        ]
    for e in est:
        lines.append(
            f"| {e['N=M']} | {e['ms_per_image']:.1f} | {e['sd_across_seeds']:.3f} | "
            f"{e['spearman_vs_N=M=100']:.3f} | {e['spearman_between_two_runs']:.3f} |"
        )
    md = "\n".join(lines)
    (out / "ablation.md").write_text(md + "\n")
    tmp = out / "ablation.json.tmp"
    tmp.write_text(json.dumps({"results": results, "estimator": est}, indent=1, default=str))
    os.replace(tmp, out / "ablation.json")
    print(md)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--out", default="outputs/ablation")
    ap.add_argument("--variants", nargs="*", help="run only these variants (names or unique substrings)")
    ap.add_argument(
        "--group",
        choices=sorted(GROUPS),
        default="all",
        help="first = the original 10 variants, second = the options added after (+ the preset for reference)",
    )
    ap.add_argument("--no-estimator", action="store_true", help="skip the N/M estimator study")
    a = ap.parse_args()
    main(tuple(a.seeds), a.out, a.variants, not a.no_estimator, a.group)
