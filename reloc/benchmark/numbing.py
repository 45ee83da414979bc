"""The numbing experiment (docs/method.md §8): does the uncertainty keep growing with the distance?

Fine sweeps away from the mapped trajectory on one prepared cell: yaw 0 -> 180 deg, lateral offset
0 -> the wall, light 1 -> 0.05. Per level: the median (and IQR) of each method's uncertainty and the
mean translation error; where the median stops growing (:func:`saturation_level`); and rho(u, t-err)
before and after dropping frames with a translation error above the threshold. The figure shows the
rank-normalised uncertainty and the error against the distance.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure

from reloc.benchmark.cell import Cell, uses_shared_features
from reloc.benchmark.config import BenchmarkConfig
from reloc.benchmark.tables import mean_std  # 'n/a' where a correlation is undefined (None, NaN)
from reloc.evaluation.axes import finite_uncertainty, frame_errors
from reloc.evaluation.plots import save_figure
from reloc.methods.base import UncertaintyMethod, shared_features
from reloc.metrics import filtered_spearman, spearman
from reloc.registry import get_method
from synth_scenes import distance_to_trajectory, get_ood_family, get_renderer

__all__ = ["numbing_experiment", "saturation_level", "plot_numbing", "numbing_table"]


def saturation_level(levels: np.ndarray, means: np.ndarray) -> float | None:
    """First level after which the mean uncertainty stops growing (no later level exceeds it by 5 % of
    the total range, and it has risen by 20 % of the range); None if it keeps growing to the end."""
    rng = float(means.max() - means.min()) or 1.0
    for i in range(len(levels) - 1):
        if means[i + 1 :].max() < means[i] + 0.05 * rng and means[i] > means[0] + 0.2 * rng:
            return float(levels[i])
    return None


def _max_lateral(cell: Cell) -> float:
    """The largest lateral offset that keeps a few probe poses in free space."""
    probe = cell.scene.ood_poses("lateral", 0.0, 4, np.random.default_rng(0))
    best = 0.0
    for lv in np.linspace(0.0, 3.0, 61):
        T = probe.copy()
        T[:, :3, 3] += np.array([lv, 0, 0])
        if not all(cell.scene.free_space_contains(p) for p in T[:, :3, 3]):
            break
        best = float(lv)
    return best


def numbing_experiment(
    cfg: BenchmarkConfig, cell: Cell, fitted: dict[str, UncertaintyMethod], out: Path | None
) -> dict:
    """Run the sweeps on ``cell`` with its fitted model methods; writes ``out/numbing.png`` (not with
    ``out=None``: a distributed worker returns the result and the driver plots it)."""
    scene = cell.scene
    renderer = get_renderer(cfg.image_size, cfg.image_size)
    rng = np.random.default_rng(12345)
    ref = scene.reference_trajectory()
    sweeps = {
        "yaw": np.linspace(0, math.pi, 13),
        "lateral": np.linspace(0, _max_lateral(cell), 9),
        "light": np.array([1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05]),
    }
    methods = {k: v for k, v in fitted.items() if not get_method(k).components}
    result: dict[str, Any] = {}
    for axis, levels in sweeps.items():
        family = get_ood_family(axis)
        per: dict[str, dict[str, list]] = {m: {"u_median": [], "u_iqr": [], "t_mean": [], "t_sd": []} for m in methods}
        pooled: dict[str, tuple[list, list]] = {m: ([], []) for m in methods}
        dist_axis, rendered = [], []
        for lv in levels:
            try:
                T = scene.ood_poses(axis, float(lv), cfg.numbing_frames, rng)
            except ValueError:
                continue
            conds = family.frame_conditions(float(lv), len(T))
            images = renderer.render_many(scene, T, conditions=conds)
            d_m, d_deg = distance_to_trajectory(T, ref)
            ls = np.array([c.light_scale for c in conds])
            dist = family.distance(distance_m=d_m, distance_deg=d_deg, light_scale=ls, level=np.full(len(T), float(lv)))
            dist_axis.append(float(np.mean(dist)))
            rendered.append((T, images))
        raws = shared_features(cell.model_cfg, *(images for _, images in rendered))  # the axis' levels at once
        for k, (T, images) in enumerate(rendered):
            raw = raws[k] if raws is not None else None
            for name, method in methods.items():
                gen = torch.Generator().manual_seed(7)
                if raw is not None and uses_shared_features(method, cell):
                    pred = method.predict(raw_features=raw, n_samples=cfg.samples, generator=gen)
                else:
                    pred = method.predict(images, n_samples=cfg.samples, generator=gen)
                u = finite_uncertainty(pred.uncertainty)[0]
                est = pred.samples if (get_method(name).sampling and pred.samples is not None) else pred.point
                t_err, _, _ = frame_errors(est.double().numpy(), T)
                pm = per[name]
                pm["u_median"].append(float(np.median(u)))
                pm["u_iqr"].append(float(np.percentile(u, 75) - np.percentile(u, 25)))
                pm["t_mean"].append(float(np.mean(t_err)))
                pm["t_sd"].append(float(np.std(t_err)))
                pooled[name][0].extend(u.tolist())
                pooled[name][1].extend(t_err.tolist())
        summary = {}
        for name, pm in per.items():
            u_all, t_all = np.array(pooled[name][0]), np.array(pooled[name][1])
            rho_f, n_kept = filtered_spearman(u_all, t_all, cfg.numbing_threshold_m)
            summary[name] = {
                **pm,
                "saturates_at": saturation_level(np.array(dist_axis), np.array(pm["u_median"])),
                "spearman_translation": spearman(u_all, t_all),
                "spearman_translation_filtered": rho_f,
                "numbing_n_kept": n_kept,
                "n": len(u_all),
            }
        result[axis] = {"distance": dist_axis, "distance_unit": family.distance_unit, "methods": summary}
    if out is not None:
        plot_numbing(result, out / "numbing.png")
    return result


def plot_numbing(result: dict, path: Path) -> Path:
    """Uncertainty (median, scaled to [0, 1] per method; IQR band) and t-error against the distance."""
    axes_names = list(result)
    fig = Figure(figsize=(4.2 * len(axes_names), 6.5), layout="constrained")
    axes = fig.subplots(2, len(axes_names), squeeze=False)
    for j, axis in enumerate(axes_names):
        d = np.array(result[axis]["distance"])
        for name, pm in result[axis]["methods"].items():
            u = np.array(pm["u_median"])
            lo, hi = np.nanmin(u), np.nanmax(u)
            scale = (hi - lo) or 1.0
            line = axes[0, j].plot(d, (u - lo) / scale, marker="o", label=name)[0]
            band = 0.5 * np.array(pm["u_iqr"])
            axes[0, j].fill_between(
                d, (u - band - lo) / scale, (u + band - lo) / scale, alpha=0.15, color=line.get_color()
            )
            if pm["saturates_at"] is not None:
                axes[0, j].axvline(pm["saturates_at"], color=line.get_color(), ls=":", lw=1)
            axes[1, j].errorbar(
                d, pm["t_mean"], yerr=pm["t_sd"], marker=".", capsize=2, label=name, color=line.get_color()
            )
        axes[0, j].set_title(f"{axis}: uncertainty (median, scaled; IQR)", fontsize=10)
        axes[1, j].set_title(f"{axis}: t-error (closest 10% / point)", fontsize=10)
        axes[1, j].set_xlabel(f"distance to map ({result[axis]['distance_unit']})")
    axes[0, 0].legend()
    axes[1, 0].set_ylabel("translation error (m)")
    return save_figure(fig, path)


def numbing_table(numbing: dict) -> str:
    """Markdown: where each method's uncertainty stops growing, and rho before/after filtering."""
    lines = [
        "\n### Numbing (first family, first seed): where uncertainty stops growing\n",
        "| axis | method | saturates at (distance) | ρ(u, t-err) | ρ(u, t-err), err < thr (n kept) |",
        "|---|---|---|---|---|",
    ]
    for axis, r in numbing.items():
        for name, pm in r["methods"].items():
            unit = r["distance_unit"].replace("|", "\\|")  # a literal pipe would split the Markdown cell
            sat = "keeps growing" if pm["saturates_at"] is None else f"{pm['saturates_at']:.2f} {unit}"
            lines.append(
                f"| {axis} | {name} | {sat} | {mean_std([pm['spearman_translation']])} | "
                f"{mean_std([pm['spearman_translation_filtered']])} ({pm['numbing_n_kept']}/{pm['n']}) |"
            )
    return "\n".join(lines)
