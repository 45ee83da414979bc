"""The uncertainty benchmark: CVAE vs BPN, RVL and HR-APR on synthetic scenes, across seeds.

For each scene family (ambiguous corridor, corridor with landmarks, symmetric room, ceiling hall)
and seed: render the mapped trajectory (training), in-distribution test views and every OOD family
at its graded levels; train all methods on the same frozen backbone features (seeded random
ResNet-18, the ``cpu`` preset) and the same data; evaluate per OOD axis:

* Spearman rho(uncertainty, translation error), rho(uncertainty, rotation error),
  rho(uncertainty, distance to the mapped trajectory) — test + that axis's OOD frames;
* AUROC in-distribution vs the far half of the axis's levels (higher uncertainty = OOD);
* AUSE (translation), median errors on the in-distribution test set (closest 10 % of 100 samples
  for sampling methods, the single prediction for HR-APR);
* mode recovery on ambiguous families: the share of samples within 0.3 m / 10 deg of ANY pose
  that looks identical under the scene's symmetry, and the number of symmetric modes covered;

then aggregate mean ± std over seeds. The numbing experiment (``numbing=True``) sweeps yaw
0 -> 180 deg, lateral offset 0 -> the wall and light 1 -> 0.05 finely on the first family and seed,
plots mean ± sd of uncertainty (rank-normalised per method) and of error against the distance, marks
where each method's uncertainty stops growing, and reports rho before/after filtering large errors.

    python -m reloc.cli benchmark --quick          # one seed, one family, minutes (CI runs it)
    python examples/uncertainty_benchmark.py       # the full run (5 seeds, 4 families)
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

logger = logging.getLogger(__name__)

__all__ = ["BenchmarkConfig", "FAMILY_SPECS", "main", "mode_recovery"]

# benchmark family name -> (synth_scenes family, params)
FAMILY_SPECS: dict[str, tuple[str, dict]] = {
    "corridor": ("corridor", {"landmarks": 0}),
    "corridor_landmarks": ("corridor", {"landmarks": 4}),
    "room": ("room", {"landmarks": 0}),
    "hall": ("hall", {"landmarks": 0}),
}
AMBIGUOUS = {"corridor", "room", "hall"}
SAMPLING = {"cvae", "bpn", "rvl"}


@dataclass(frozen=True)
class BenchmarkConfig:
    out: str = "outputs/benchmark"
    families: tuple[str, ...] = ("corridor", "corridor_landmarks", "room", "hall")
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    methods: tuple[str, ...] = ("cvae", "bpn", "rvl", "hrapr")
    ood_families: tuple[str, ...] = ("lateral", "yaw", "light", "unseen")
    image_size: int = 64
    train_frames: int = 500
    test_frames: int = 60
    ood_frames: int = 16
    iterations: int = 800
    preset: str = "cpu"
    free_bits: float | None = None  # None: the preset's
    n: int = 32
    m: int = 32
    samples: int = 100
    bpn_passes: int = 100
    rvl_passes: int = 8
    rvl_train_masks: int = 4
    hrapr_radius: float = 0.3
    mode_tol_m: float = 0.3
    mode_tol_deg: float = 10.0
    numbing: bool = True
    numbing_frames: int = 10
    numbing_threshold_m: float = 1.0
    cvae_model_overrides: dict = field(default_factory=dict)
    combine: bool = True  # also evaluate "cvae+hrapr" (standardised sum) and "cvae+hrapr-learned", numbing fixes
    store_frames: bool = True  # keep per-frame uncertainties, OOD family and level in results.json

    @classmethod
    def quick(cls, out: str = "outputs/benchmark_quick") -> BenchmarkConfig:
        return cls(
            out=out,
            families=("corridor",),
            seeds=(0,),
            train_frames=400,
            test_frames=40,
            ood_frames=10,
            iterations=400,
            rvl_passes=8,
            rvl_train_masks=2,
            bpn_passes=30,
            samples=50,
            numbing_frames=6,
        )

    def __post_init__(self) -> None:
        unknown = set(self.families) - set(FAMILY_SPECS)
        if unknown:
            raise ValueError(f"unknown benchmark families {sorted(unknown)}; choose from {sorted(FAMILY_SPECS)}")
        from reloc.methods import UNCERTAINTY_METHODS

        bad = set(self.methods) - set(UNCERTAINTY_METHODS)
        if bad:
            raise ValueError(f"unknown methods {sorted(bad)}; choose from {sorted(UNCERTAINTY_METHODS)}")
        if not self.seeds:
            raise ValueError("need at least one seed")


# ----------------------------------------------------------------------------------------------
# metrics beyond reloc.metrics


def mode_recovery(samples: np.ndarray, sym: np.ndarray, tol_m: float, tol_deg: float) -> tuple[float, float, int]:
    """Mode recovery for one image. samples: (S, 4, 4); sym: (K, 4, 4) poses that look identical
    under the scene's symmetry (``Scene.symmetric_poses``).

    Returns (share of samples within tol_m / tol_deg of any symmetric pose,
    number of symmetric poses with >= 1 sample within tolerance, K).
    """
    t = np.linalg.norm(samples[:, None, :3, 3] - sym[None, :, :3, 3], axis=-1)  # (S, K)
    tr = np.einsum("sij,kij->sk", samples[:, :3, :3], sym[:, :3, :3])
    ang = np.degrees(np.arccos(np.clip((tr - 1) / 2, -1, 1)))
    near = (t < tol_m) & (ang < tol_deg)
    return float(near.any(1).mean()), float(near.any(0).sum()), int(len(sym))


def _saturation_level(levels: np.ndarray, means: np.ndarray) -> float | None:
    """First level after which the mean uncertainty stops growing (no later level exceeds it by 5%
    of the total range); None if it keeps growing to the end."""
    rng = float(means.max() - means.min()) or 1.0
    for i in range(len(levels) - 1):
        if means[i + 1 :].max() < means[i] + 0.05 * rng and means[i] > means[0] + 0.2 * rng:
            return float(levels[i])
    return None


# ----------------------------------------------------------------------------------------------


def _render_sets(scene, renderer, cfg: BenchmarkConfig, rng: np.random.Generator):
    """-> train (T, images), list of eval frames dicts (T, images, family, level, distance)."""
    from synth_scenes import distance_to_trajectory

    train_T = scene.mapped_trajectory(cfg.train_frames, rng)
    train_img = renderer.render_many(scene, train_T)
    ref = scene.reference_trajectory()
    sets = []
    test_T = scene.test_poses(cfg.test_frames, rng)
    sets.append(("test", 0.0, test_T, renderer.render_many(scene, test_T), 1.0))
    for fam in cfg.ood_families:
        for lv in scene.default_levels(fam):
            if (fam == "light" and lv >= 1.0) or (fam != "light" and lv == 0):
                continue
            T = scene.ood_poses(fam, lv, cfg.ood_frames, rng)
            ls = scene.ood_light_scale(fam, lv)
            sets.append((fam, float(lv), T, renderer.render_many(scene, T, light_scale=ls), ls))
    frames = {"family": [], "level": [], "T": [], "images": [], "dist_m": [], "dist_deg": [], "light": []}
    for fam, lv, T, img, ls in sets:
        d_m, d_deg = distance_to_trajectory(T, ref)
        frames["family"] += [fam] * len(T)
        frames["level"] += [lv] * len(T)
        frames["T"].append(T)
        frames["images"].append(img)
        frames["dist_m"].append(d_m)
        frames["dist_deg"].append(d_deg)
        frames["light"] += [ls] * len(T)
    out = {
        k: (np.concatenate(v) if k in ("T", "images", "dist_m", "dist_deg") else np.array(v)) for k, v in frames.items()
    }
    return train_T, train_img, out


def _axis_distance(frames: dict, axis: str) -> np.ndarray:
    if axis in ("yaw", "pitch"):
        return frames["dist_deg"]
    if axis == "light":
        return np.abs(np.log(frames["light"]))
    if axis == "unseen":
        return frames["dist_m"]
    return frames["dist_m"]


def _make_method(name: str, cfg: BenchmarkConfig):
    from reloc.methods import make_method

    opts = {
        "cvae": {"n": cfg.n, "m": cfg.m},
        "bpn": {"passes": cfg.bpn_passes},
        "rvl": {"passes": cfg.rvl_passes, "train_masks": cfg.rvl_train_masks},
        "hrapr": {"radius": cfg.hrapr_radius},
    }[name]
    return make_method(name, **opts)


def _evaluate(pred, frames: dict, cfg: BenchmarkConfig, method: str, scene, ambiguous: bool) -> dict:
    from reloc.metrics import auroc, ause, closest_fraction_errors, filtered_spearman, pose_errors, spearman

    gt = frames["T"]
    u = pred.uncertainty.double().numpy()
    if pred.samples is not None and method in SAMPLING:
        t_err, r_err = closest_fraction_errors(pred.samples.double().numpy(), gt, 0.1)
    else:
        t_err, r_err = pose_errors(pred.point.double().numpy(), gt)
    fam = frames["family"]
    test = fam == "test"
    res: dict[str, Any] = {
        "median_t_err_m": float(np.median(t_err[test])),
        "median_r_err_deg": float(np.median(r_err[test])),
        "finite_uncertainty": bool(np.isfinite(u).all()),
        "n_uncertainty_over_1e3": int((u > 1e3).sum()),
        "axes": {},
    }
    u = np.nan_to_num(u, nan=1e9, posinf=1e9, neginf=-1e9)
    for axis in cfg.ood_families:
        sel = test | (fam == axis)
        levels = np.unique(frames["level"][fam == axis])
        if len(levels) == 0:
            continue
        k = len(levels) // 2  # the far half, the same size on every axis (light: smallest scales are farthest)
        far_levels = levels[k:] if axis != "light" else levels[: len(levels) - k]
        far = (fam == axis) & np.isin(frames["level"], far_levels)
        dist = _axis_distance(frames, axis)
        rho_f, n_kept = filtered_spearman(u[sel], t_err[sel], cfg.numbing_threshold_m)
        res["axes"][axis] = {
            "rho_t": spearman(u[sel], t_err[sel]),
            "rho_r": spearman(u[sel], r_err[sel]),
            "rho_dist": spearman(u[sel], dist[sel]),
            "auroc": auroc(np.concatenate([u[test], u[far]]), np.r_[np.zeros(test.sum()), np.ones(far.sum())]),
            "ause_t": ause(u[sel], t_err[sel]),
            "rho_t_filtered": rho_f,
            "n_filtered": n_kept,
        }
    pooled = np.isin(fam, list(cfg.ood_families)) & (fam != "test")
    res["auroc_pooled"] = auroc(
        np.concatenate([u[test], u[pooled]]), np.r_[np.zeros(test.sum()), np.ones(pooled.sum())]
    )
    res["rho_t_all"] = spearman(u, t_err)
    res["rho_r_all"] = spearman(u, r_err)
    if ambiguous and pred.samples is not None:
        shares, covered, ks = [], [], []
        for i in np.flatnonzero(test):
            sym = scene.symmetric_poses(gt[i])
            s, c, k = mode_recovery(pred.samples[i].double().numpy(), sym, cfg.mode_tol_m, cfg.mode_tol_deg)
            shares.append(s)
            covered.append(c)
            ks.append(k)
        res["mode_share"] = float(np.mean(shares))
        res["modes_covered"] = float(np.mean(covered))
        res["modes_total"] = float(np.mean(ks))
    elif ambiguous:
        near = []
        for i in np.flatnonzero(test):
            sym = scene.symmetric_poses(gt[i])
            s, c, k = mode_recovery(pred.point[i : i + 1].double().numpy(), sym, cfg.mode_tol_m, cfg.mode_tol_deg)
            near.append(s)
        res["mode_share"] = float(np.mean(near))
        res["modes_covered"] = float(np.mean(near))
        res["modes_total"] = float(np.mean([len(scene.symmetric_poses(gt[i])) for i in np.flatnonzero(test)]))
    return res


def _numbing(scene, renderer, fitted: dict, raw_fn, cfg: BenchmarkConfig, out: Path) -> dict:
    """Fine sweeps of distance from the mapped trajectory; uncertainty and error vs distance."""
    from reloc.metrics import closest_fraction_errors, filtered_spearman, pose_errors, spearman
    from synth_scenes import distance_to_trajectory

    rng = np.random.default_rng(12345)
    ref = scene.reference_trajectory()
    probe = scene.ood_poses("lateral", 0.0, 4, np.random.default_rng(0))
    max_lat = 0.0
    for lv in np.linspace(0.0, 3.0, 61):  # largest lateral offset that stays in free space
        T = probe.copy()
        T[:, :3, 3] += np.array([lv, 0, 0])
        if not all(scene.free_space_contains(p) for p in T[:, :3, 3]):
            break
        max_lat = lv
    sweeps = {
        "yaw": np.linspace(0, math.pi, 13),
        "lateral": np.linspace(0, max_lat, 9),
        "light": np.array([1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05]),
    }
    result: dict[str, Any] = {}
    for axis, levels in sweeps.items():
        per_method: dict[str, dict[str, list]] = {
            m: {"u_mean": [], "u_sd": [], "t_mean": [], "t_sd": [], "u": [], "t": []} for m in fitted
        }
        dist_axis = []
        for lv in levels:
            fam = "light" if axis == "light" else axis
            try:
                T = scene.ood_poses(fam, float(lv), cfg.numbing_frames, rng)
            except ValueError:
                continue
            ls = scene.ood_light_scale(fam, float(lv))
            imgs = renderer.render_many(scene, T, light_scale=ls)
            d_m, d_deg = distance_to_trajectory(T, ref)
            dist_axis.append(
                float(np.mean(d_deg if axis == "yaw" else (d_m if axis == "lateral" else [abs(math.log(ls))])))
            )
            for name, meth in fitted.items():
                pred = meth.predict(
                    imgs,
                    raw_features=raw_fn(imgs) if meth.accepts_features else None,
                    n_samples=cfg.samples,
                    generator=torch.Generator().manual_seed(7),
                )
                u = pred.uncertainty.double().numpy()
                if pred.samples is not None and name in SAMPLING:
                    t_err, _ = closest_fraction_errors(pred.samples.double().numpy(), T, 0.1)
                else:
                    t_err, _ = pose_errors(pred.point.double().numpy(), T)
                pm = per_method[name]
                pm["u_mean"].append(float(np.median(u)))
                pm["u_sd"].append(float(np.percentile(u, 75) - np.percentile(u, 25)))
                pm["t_mean"].append(float(np.mean(t_err)))
                pm["t_sd"].append(float(np.std(t_err)))
                pm["u"] += u.tolist()
                pm["t"] += t_err.tolist()
        summary = {}
        for name, pm in per_method.items():
            u_all, t_all = np.array(pm.pop("u")), np.array(pm.pop("t"))
            rho_f, n_kept = filtered_spearman(u_all, t_all, cfg.numbing_threshold_m)
            summary[name] = {
                **pm,
                "saturates_at": _saturation_level(np.array(dist_axis), np.array(pm["u_mean"])),
                "rho_t": spearman(u_all, t_all),
                "rho_t_filtered": rho_f,
                "n_kept": n_kept,
                "n": len(u_all),
            }
        result[axis] = {"distance": dist_axis, "methods": summary}
    _plot_numbing(result, out / "numbing.png")
    return result


def _plot_numbing(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes_names = list(result)
    fig, axes = plt.subplots(2, len(axes_names), figsize=(4.2 * len(axes_names), 6.5), squeeze=False)
    xlabel = {"yaw": "rotation to map (deg)", "lateral": "distance to map (m)", "light": "|ln light scale|"}
    for j, axis in enumerate(axes_names):
        d = np.array(result[axis]["distance"])
        for name, pm in result[axis]["methods"].items():
            u = np.array(pm["u_mean"])
            lo, hi = np.nanmin(u), np.nanmax(u)
            scale = (hi - lo) or 1.0
            line = axes[0, j].plot(d, (u - lo) / scale, marker="o", label=name)[0]
            axes[0, j].fill_between(
                d,
                (u - 0.5 * np.array(pm["u_sd"]) - lo) / scale,
                (u + 0.5 * np.array(pm["u_sd"]) - lo) / scale,
                alpha=0.15,
                color=line.get_color(),
            )
            if pm["saturates_at"] is not None:
                axes[0, j].axvline(pm["saturates_at"], color=line.get_color(), ls=":", lw=1)
            axes[1, j].errorbar(
                d, pm["t_mean"], yerr=pm["t_sd"], marker=".", capsize=2, label=name, color=line.get_color()
            )
        axes[0, j].set_title(f"{axis}: uncertainty (median, scaled; IQR)", fontsize=10)
        axes[1, j].set_title(f"{axis}: t-error (closest 10% / point)", fontsize=10)
        axes[1, j].set_xlabel(xlabel.get(axis, axis))
    axes[0, 0].legend()
    axes[1, 0].set_ylabel("translation error (m)")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


def mean_std(values: list) -> str:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return "n/a"
    return f"{v.mean():.2f} ± {v.std():.2f}" if len(v) > 1 else f"{v.mean():.2f}"


def _methods_in(runs: list[dict], cfg: BenchmarkConfig) -> list[str]:
    extra = sorted({m for r in runs for m in r["methods"]} - set(cfg.methods))
    return [*cfg.methods, *extra]


def _tables(runs: list[dict], cfg: BenchmarkConfig) -> str:
    lines = []
    for family in cfg.families:
        fr = [r for r in runs if r["family"] == family]
        if not fr:
            continue
        lines += [
            f"\n### {family} ({len({r['seed'] for r in fr})} seeds, mean ± std)\n",
            "| method | axis | ρ(u, t-err) | ρ(u, r-err) | ρ(u, distance) | AUROC far vs test | AUSE t (m) |"
            " ρ(u, t-err) err<thr |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for method in _methods_in(fr, cfg):
            mr = [r["methods"][method] for r in fr if method in r["methods"]]
            for axis in cfg.ood_families:
                ax = [m["axes"].get(axis) for m in mr if axis in m["axes"]]
                if not ax:
                    continue
                g = lambda k: mean_std([a[k] for a in ax])  # noqa: E731
                lines.append(
                    f"| {method} | {axis} | {g('rho_t')} | {g('rho_r')} | {g('rho_dist')} | {g('auroc')} | "
                    f"{g('ause_t')} | {g('rho_t_filtered')} |"
                )
        lines += [
            "",
            "| method | median t-err test (m) | median r-err test (°) | AUROC pooled OOD | mode share | "
            "modes covered / total | #u > 1e3 |",
            "|---|---|---|---|---|---|---|",
        ]
        for method in _methods_in(fr, cfg):
            mr = [r["methods"][method] for r in fr if method in r["methods"]]
            g = lambda k: mean_std([m.get(k) for m in mr])  # noqa: E731
            modes = (
                f"{mean_std([m.get('modes_covered') for m in mr])} / {mean_std([m.get('modes_total') for m in mr])}"
                if "modes_total" in mr[0]
                else "n/a"
            )
            lines.append(
                f"| {method} | {g('median_t_err_m')} | {g('median_r_err_deg')} | {g('auroc_pooled')} | "
                f"{g('mode_share') if 'mode_share' in mr[0] else 'n/a'} | {modes} | "
                f"{sum(m['n_uncertainty_over_1e3'] for m in mr)} |"
            )
    return "\n".join(lines)


def main(cfg: BenchmarkConfig, progress: bool = True) -> Path:
    from reloc.config import get_preset
    from reloc.model import CVAE
    from reloc.train import extract_features, set_threads
    from synth_scenes import get_renderer, make_scene

    set_threads()
    t_start = time.perf_counter()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    preset = get_preset(cfg.preset)
    renderer = get_renderer(cfg.image_size, cfg.image_size)
    runs, numbing = [], None
    for family in cfg.families:
        sfam, params = FAMILY_SPECS[family]
        scene = make_scene(sfam, seed=0, **params)
        for seed in cfg.seeds:
            t0 = time.perf_counter()
            rng = np.random.default_rng(seed)
            train_T, train_img, frames = _render_sets(scene, renderer, cfg, rng)
            mcfg = preset.model.replace(image_size=cfg.image_size, resize_shorter=cfg.image_size, backbone_seed=seed)
            tover = {"iterations": cfg.iterations, "seed": seed, "log_every": cfg.iterations}
            if cfg.free_bits is not None:
                tover["free_bits"] = cfg.free_bits
            tcfg = preset.train.replace(**tover)
            run = {"family": family, "seed": seed, "methods": {}, "timings": {}}
            fitted, preds, raw_train, raw_eval = {}, {}, None, None
            for method in cfg.methods:
                tm = time.perf_counter()
                meth = _make_method(method, cfg)
                m_cfg = mcfg.replace(**cfg.cvae_model_overrides) if method == "cvae" else mcfg
                if meth.accepts_features:
                    if raw_train is None:
                        feat_model = CVAE(mcfg)  # the shared frozen backbone (same seed for every method)
                        raw_train = extract_features(feat_model, train_img)
                        raw_eval = extract_features(feat_model, frames["images"])
                    result = meth.fit(None, train_T, raw_features=raw_train, train_cfg=tcfg, model_cfg=m_cfg)
                    pred = meth.predict(
                        raw_features=raw_eval, n_samples=cfg.samples, generator=torch.Generator().manual_seed(seed)
                    )
                else:
                    result = meth.fit(train_img, train_T, train_cfg=tcfg, model_cfg=m_cfg)
                    pred = meth.predict(
                        frames["images"], n_samples=cfg.samples, generator=torch.Generator().manual_seed(seed)
                    )
                ev = _evaluate(pred, frames, cfg, method, scene, family in AMBIGUOUS)
                if method == "cvae":
                    ev["final_kl"] = result.final.get("kl")
                    ev["z_sensitivity_m"] = result.final.get("z_sensitivity_m")
                    ev["collapsed"] = result.collapsed
                run["methods"][method] = ev
                run["timings"][method] = time.perf_counter() - tm
                fitted[method] = meth
                preds[method] = pred
            if cfg.combine and "cvae" in preds and "hrapr" in preds:
                # numbing fix [beyond the paper]: the CVAE likelihood with an HR-APR-like similarity,
                # (1) standardised on the in-distribution test frames and summed, (2) a logistic
                # regression fitted leave-one-OOD-axis-out (reloc.combine); errors are the CVAE's samples
                from reloc.combine import cross_fitted_logistic, standardized_sum
                from reloc.methods import Prediction

                test = frames["family"] == "test"
                signals = [
                    np.nan_to_num(preds[k].uncertainty.double().numpy(), nan=1e9, posinf=1e9, neginf=-1e9)
                    for k in ("cvae", "hrapr")
                ]
                combos = {"cvae+hrapr": (standardized_sum(signals, test), None)}
                if len(set(frames["family"][~test])) >= 2:  # leave-one-axis-out needs two OOD axes
                    combos["cvae+hrapr-learned"] = cross_fitted_logistic(signals, frames["family"], seed=seed)
                for key, (u, w) in combos.items():
                    comb = Prediction(preds["cvae"].point, torch.from_numpy(u).float(), preds["cvae"].samples)
                    run["methods"][key] = _evaluate(comb, frames, cfg, "cvae", scene, family in AMBIGUOUS)
                    if w is not None:
                        run["methods"][key]["weights_cvae_hrapr_bias"] = [float(x) for x in w]
                    logger.info(
                        "%s seed %d %s: AUROC pooled %.2f", family, seed, key, run["methods"][key]["auroc_pooled"]
                    )
            if cfg.store_frames:  # per-frame values, for analyses after the fact
                run["frames"] = {
                    "family": frames["family"].tolist(),
                    "level": np.asarray(frames["level"]).tolist(),
                    "uncertainty": {
                        k: [x if math.isfinite(x) else None for x in p.uncertainty.double().tolist()]
                        for k, p in preds.items()
                    },
                }  # non-finite -> null (valid JSON)
            run["seconds"] = time.perf_counter() - t0
            runs.append(run)
            if cfg.numbing and numbing is None:
                feat_model = CVAE(mcfg)
                numbing = _numbing(scene, renderer, fitted, lambda im: extract_features(feat_model, im), cfg, out)
            _write(
                out / "results.json",
                {
                    "config": asdict(cfg),
                    "runs": runs,
                    "numbing": numbing,
                    "wall_seconds": time.perf_counter() - t_start,
                },
            )
    tables = _tables(runs, cfg)
    wall = time.perf_counter() - t_start
    header = (
        f"# Uncertainty benchmark\n\nseeds {list(cfg.seeds)}, families {list(cfg.families)}, "
        f"{cfg.image_size} px, {cfg.train_frames} training frames, {cfg.iterations} iterations, "
        f"CVAE N = M = {cfg.n}/{cfg.m}, wall time {wall / 60:.1f} min on {torch.get_num_threads()} threads.\n"
    )
    numbing_md = _numbing_table(numbing) if numbing else ""
    (out / "tables.md").write_text(header + tables + "\n" + numbing_md + "\n")
    _write(out / "results.json", {"config": asdict(cfg), "runs": runs, "numbing": numbing, "wall_seconds": wall})
    print(header + tables + "\n" + numbing_md)
    return out


def _numbing_table(numbing: dict) -> str:
    lines = [
        "\n### Numbing (first family, first seed): where uncertainty stops growing\n",
        "| axis | method | saturates at (distance) | ρ(u, t-err) | ρ(u, t-err), err < thr (n kept) |",
        "|---|---|---|---|---|",
    ]
    for axis, r in numbing.items():
        for name, pm in r["methods"].items():
            sat = "keeps growing" if pm["saturates_at"] is None else f"{pm['saturates_at']:.2f}"
            lines.append(
                f"| {axis} | {name} | {sat} | {pm['rho_t']:.2f} | {pm['rho_t_filtered']:.2f} ({pm['n_kept']}/{pm['n']}) |"
            )
    return "\n".join(lines)


def _write(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(
        json.dumps(obj, indent=1, default=lambda x: None if isinstance(x, float) and not math.isfinite(x) else str(x))
    )
    os.replace(tmp, path)
