"""Aggregating benchmark cells: mean ± std over seeds, control vs signal axes, Markdown tables.

Metric names are the evaluation stack's (:mod:`reloc.evaluation.protocol`): per axis
``spearman_translation``, ``spearman_rotation``, ``spearman_distance``, ``auroc_ood_far`` (far half
of the levels vs test), ``auroc_ood`` (all levels), ``ause_translation``,
``spearman_translation_filtered``; overall ``auroc_ood`` (all OOD frames pooled).

**Controls are not signals.** An axis whose far views a nearest-neighbour detector on raw pixels cannot
tell from the mapped views (pixel-novelty AUROC below ``novelty_threshold``, mean over seeds) is a
*control*: there AUROC ~ 0.5 is the correct answer for any image-based method. The headline
``auroc_distinguishable`` pools only the other (signal) axes; controls are reported separately.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from reloc.benchmark.config import BenchmarkConfig
from reloc.evaluation.axes import IN_DISTRIBUTION
from reloc.metrics import auroc

__all__ = ["mean_std", "axis_kinds", "distinguishable_auroc", "summarize", "format_tables"]


def mean_std(values: Sequence[float | None]) -> str:
    """'m ± s' over the finite values (population std), 'm' for one value, 'n/a' for none."""
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return "n/a"
    return f"{v.mean():.2f} ± {v.std():.2f}" if len(v) > 1 else f"{v.mean():.2f}"


def _stats(values: Sequence[float | None]) -> dict[str, Any]:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return {"mean": float(np.mean(v)) if v else None, "std": float(np.std(v)) if v else None, "values": v}


def axis_kinds(cells: list[dict], threshold: float) -> dict[str, dict[str, str]]:
    """{family: {axis: "signal" | "control"}} from the cells' pixel-novelty AUROCs (mean over seeds)."""
    out: dict[str, dict[str, str]] = {}
    for family in dict.fromkeys(c["family"] for c in cells):
        per_axis: dict[str, list[float]] = {}
        for c in cells:
            if c["family"] == family:
                for axis, v in c.get("novelty_auroc", {}).items():
                    per_axis.setdefault(axis, []).append(v)
        out[family] = {a: ("signal" if np.mean(v) >= threshold else "control") for a, v in per_axis.items()}
    return out


def distinguishable_auroc(cell: dict, method: str, signal_axes: Sequence[str]) -> float | None:
    """Pooled AUROC of one cell over the OOD frames of the signal axes only (needs stored frames)."""
    frames = cell.get("frames")
    if not frames or method not in frames["uncertainty"] or not signal_axes:
        return None
    fam = np.asarray(frames["family"])
    ind = np.asarray(frames["in_distribution"], dtype=bool)
    u = np.asarray(frames["uncertainty"][method], dtype=float)
    sel = (fam == IN_DISTRIBUTION) | (np.isin(fam, list(signal_axes)) & ~ind)
    return auroc(u[sel], ~ind[sel])


def summarize(cells: list[dict], cfg: BenchmarkConfig) -> dict[str, Any]:
    """{"axis_kinds", "families": {family: {method: {metric or axis/metric: stats}}}}."""
    kinds = axis_kinds(cells, cfg.novelty_threshold)
    fams: dict[str, Any] = {}
    for family in cfg.families:
        fc = [c for c in cells if c["family"] == family]
        if not fc:
            continue
        signal = [a for a, k in kinds.get(family, {}).items() if k == "signal"]
        per_method: dict[str, Any] = {}
        for method in dict.fromkeys(m for c in fc for m in c["methods"]):  # methods and their signals, in order
            mr = [c["methods"][method] for c in fc if method in c["methods"]]
            if not mr:
                continue
            s: dict[str, Any] = {
                "median_translation_m": _stats([m["median_translation_m"] for m in mr]),
                "median_rotation_deg": _stats([m["median_rotation_deg"] for m in mr]),
                "auroc_pooled": _stats([m["overall"].get("auroc_ood") for m in mr]),
                "auroc_distinguishable": _stats([distinguishable_auroc(c, method, signal) for c in fc]),
                "spearman_translation_all": _stats([m["overall"].get("spearman_translation") for m in mr]),
                "n_uncertainty_over_1e3": int(sum(m["n_uncertainty_over_1e3"] for m in mr)),
            }
            for key in ("mode_share", "modes_covered", "modes_total", "spearman_uncertainty_modes"):
                if key in mr[0]:
                    s[key] = _stats([m.get(key) for m in mr])
            signal_rho = [
                np.mean([m["axes"][a]["spearman_translation"] for a in signal if a in m["axes"]]) if signal else None
                for m in mr
            ]
            s["spearman_translation_signal_axes"] = _stats(signal_rho)
            s["axes"] = {
                axis: {
                    key: _stats([m["axes"][axis].get(key) for m in mr if axis in m["axes"]])
                    for key in (
                        "spearman_translation",
                        "spearman_rotation",
                        "spearman_distance",
                        "auroc_ood_far",
                        "auroc_ood",
                        "ause_translation",
                        "spearman_translation_filtered",
                    )
                }
                for axis in cfg.ood_families
                if any(axis in m["axes"] for m in mr)
            }
            train = [c["training"].get(method.split("/")[0], {}) for c in fc]
            if any("kl" in t for t in train):
                s["kl"] = _stats([t.get("kl") for t in train])
                s["collapsed"] = int(sum(bool(t.get("collapsed")) for t in train))
            per_method[method] = s
        fams[family] = per_method
    return {"axis_kinds": kinds, "families": fams}


def _ms(stats: dict | None) -> str:
    if not stats or stats.get("mean") is None:
        return "n/a"
    return mean_std(stats["values"])


def format_tables(summary: dict[str, Any], cells: list[dict], cfg: BenchmarkConfig) -> str:
    """Markdown tables: per family, the main table, the per-axis table and the axes' kinds."""
    lines: list[str] = []
    kinds = summary["axis_kinds"]
    for family, per_method in summary["families"].items():
        n_seeds = len({c["seed"] for c in cells if c["family"] == family})
        k = kinds.get(family, {})
        signal = ", ".join(a for a, v in k.items() if v == "signal") or "none"
        control = ", ".join(a for a, v in k.items() if v == "control") or "none"
        nov = {a: mean_std([c["novelty_auroc"].get(a) for c in cells if c["family"] == family]) for a in k}
        lines += [
            f"\n### {family} ({n_seeds} seeds, mean ± std)\n",
            f"Signal axes: {signal}; control axes (views a pixel nearest-neighbour cannot tell from mapped "
            f"ones, novelty AUROC < {cfg.novelty_threshold}): {control}. Pixel-novelty AUROC per axis: "
            + ", ".join(f"{a} {v}" for a, v in nov.items())
            + ".\n",
            "| method | AUROC signal axes | AUROC all axes | ρ(u, t-err) signal axes | median t-err test (m) | "
            "median r-err test (°) | mode share | modes covered / total | ρ(u, modes) test | KL (nats) | #u > 1e3 |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for method, s in per_method.items():
            modes = f"{_ms(s.get('modes_covered'))} / {_ms(s.get('modes_total'))}" if "modes_total" in s else "n/a"
            lines.append(
                f"| {method} | {_ms(s['auroc_distinguishable'])} | {_ms(s['auroc_pooled'])} | "
                f"{_ms(s['spearman_translation_signal_axes'])} | {_ms(s['median_translation_m'])} | "
                f"{_ms(s['median_rotation_deg'])} | {_ms(s.get('mode_share'))} | {modes} | "
                f"{_ms(s.get('spearman_uncertainty_modes'))} | {_ms(s.get('kl'))} | "
                f"{s['n_uncertainty_over_1e3']} |"
            )
        lines += [
            "",
            "| method | axis | kind | ρ(u, t-err) | ρ(u, r-err) | ρ(u, distance) | AUROC far vs test | AUROC all levels | "
            "AUSE t (m) | ρ(u, t-err) err < thr |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for method, s in per_method.items():
            for axis, a in s["axes"].items():
                lines.append(
                    f"| {method} | {axis} | {k.get(axis, '?')} | {_ms(a['spearman_translation'])} | "
                    f"{_ms(a['spearman_rotation'])} | {_ms(a['spearman_distance'])} | {_ms(a['auroc_ood_far'])} | "
                    f"{_ms(a['auroc_ood'])} | {_ms(a['ause_translation'])} | {_ms(a['spearman_translation_filtered'])} |"
                )
    return "\n".join(lines)
