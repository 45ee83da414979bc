"""The benchmark with several frozen backbones side by side, in one command.

    reloc benchmark --backbones random pretrained --out outputs/benchmark

runs the same configuration once per backbone into ``out/<label>/`` (each resumable, as any benchmark)
and writes ``out/comparison.md`` / ``out/comparison.json``: per family and method, the headline numbers
of every backbone next to each other.

| label | backbone |
|---|---|
| ``random`` | the ``cpu`` preset's frozen, seeded, randomly initialised ResNet-18 (every number before this) |
| ``pretrained`` | ImageNet EfficientNet-Lite0 (the weights of an installed package: offline), frozen |
| ``random-efficientnet`` | EfficientNet-Lite0, randomly initialised: separates the architecture from the pretraining |
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reloc.benchmark.config import BenchmarkConfig
from reloc.benchmark.executors import LocalExecutor, RayExecutor
from reloc.benchmark.run import main as run_benchmark
from reloc.benchmark.tables import mean_std
from reloc.io import atomic_write_json, atomic_write_text, check_output_dir

__all__ = ["BACKBONE_VARIANTS", "TARGETS", "compare_backbones", "comparison_table", "target_rows", "targets_table"]

BACKBONE_VARIANTS: dict[str, dict[str, Any]] = {
    "random": {"backbone": "resnet18", "pretrained": False},
    "pretrained": {"backbone": "efficientnet_lite0", "pretrained": True},
    "random-efficientnet": {"backbone": "efficientnet_lite0", "pretrained": False},
}

_COLUMNS = (
    ("auroc_distinguishable", "AUROC signal axes"),
    ("auroc_pooled", "AUROC all axes"),
    ("spearman_translation_signal_axes", "ρ(u, t-err) signal axes"),
    ("median_translation_m", "median t-err (m)"),
    ("mode_share", "mode share"),
    ("spearman_uncertainty_modes", "ρ(u, modes) test"),
)


def comparison_table(summaries: dict[str, dict]) -> str:
    """Markdown: one row per (family, method), for each column the backbones' values separated by ' | '."""
    labels = list(summaries)
    header = (
        "| family | method | " + " | ".join(f"{title} ({label})" for _, title in _COLUMNS for label in labels) + " |"
    )
    lines = [header, "|" + "---|" * (2 + len(_COLUMNS) * len(labels))]
    first = summaries[labels[0]]["families"]
    for family, methods in first.items():
        for method in methods:
            cells = []
            for key, _ in _COLUMNS:
                for label in labels:
                    stats = summaries[label]["families"].get(family, {}).get(method, {}).get(key)
                    cells.append(mean_std(stats["values"]) if stats and stats.get("values") else "n/a")
            lines.append(f"| {family} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


TARGETS: dict[str, float] = {"spearman_translation_signal_axes": 0.6, "auroc": 0.9, "room_auroc": 0.5}
"""The targets the benchmark is held to (mean over seeds, signal axes only): ρ(u, t-err) >= 0.6; AUROC >= 0.9
and at least MC dropout's (``bpn``) in the same run; in the room (two modes in distribution) an AUROC
above chance, i.e. not inverted."""


def _mean(stats: dict | None) -> float | None:
    return None if not stats else stats.get("mean")


def _met(value: float | None, threshold: float | None) -> bool | None:
    return None if value is None or threshold is None else bool(value >= threshold)


def _far_signal_auroc(method_summary: dict, signal: Sequence[str]) -> float | None:
    """Mean over the signal axes of the far-half AUROC (each axis: mean over seeds)."""
    vals = [_mean(method_summary["axes"][a]["auroc_ood_far"]) for a in signal if a in method_summary.get("axes", {})]
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def target_rows(summaries: dict[str, dict], methods: Sequence[str] = ("cvae", "cvae-ensemble")) -> list[dict[str, Any]]:
    """Per backbone, family and method: the numbers behind :data:`TARGETS` and whether each is met.

    ``cvae-ensemble``'s uncertainty is its epistemic term (the mutual information). ``auroc_signal`` pools
    every level of the signal axes; ``auroc_far_signal`` averages the far-half
    AUROC of each signal axis; both are compared with MC dropout's (``bpn``) of the same backbone."""
    rows = []
    for label, summary in summaries.items():
        for family, per_method in summary["families"].items():
            signal = [a for a, k in summary["axis_kinds"].get(family, {}).items() if k == "signal"]
            bpn = per_method.get("bpn")
            for method in methods:
                s = per_method.get(method)
                if s is None:
                    continue
                rho = _mean(s.get("spearman_translation_signal_axes"))
                pooled, far = _mean(s.get("auroc_distinguishable")), _far_signal_auroc(s, signal)
                bpn_pooled = _mean(bpn.get("auroc_distinguishable")) if bpn else None
                bpn_far = _far_signal_auroc(bpn, signal) if bpn else None

                row = {
                    "backbone": label,
                    "family": family,
                    "method": method,
                    "signal_axes": signal,
                    "spearman_translation_signal_axes": rho,
                    "auroc_signal": pooled,
                    "auroc_far_signal": far,
                    "bpn_auroc_signal": bpn_pooled,
                    "bpn_auroc_far_signal": bpn_far,
                    "rho_met": _met(rho, TARGETS["spearman_translation_signal_axes"]),
                    "auroc_met": _met(pooled, TARGETS["auroc"]),
                    "auroc_far_met": _met(far, TARGETS["auroc"]),
                    "at_least_bpn": _met(pooled, bpn_pooled),
                    "at_least_bpn_far": _met(far, bpn_far),
                }
                if family == "room":
                    row["room_not_inverted"] = None if pooled is None else bool(pooled > TARGETS["room_auroc"])
                rows.append(row)
    return rows


def targets_table(rows: list[dict[str, Any]]) -> str:
    """Markdown of :func:`target_rows`: value (met / missed) per target."""

    def cell(value, ok) -> str:
        if value is None:
            return "n/a"
        return f"{value:.2f} ({'met' if ok else 'missed'})" if ok is not None else f"{value:.2f}"

    lines = [
        "| backbone | family | method | ρ(u, t-err) signal axes ≥ 0.6 | AUROC signal axes ≥ 0.9 | ≥ BPN's | "
        "AUROC far half, signal axes ≥ 0.9 | ≥ BPN's | room not inverted |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        room = {None: "n/a", True: "yes", False: "no (inverted)"}[r.get("room_not_inverted")]
        lines.append(
            f"| {r['backbone']} | {r['family']} | {r['method']} | "
            f"{cell(r['spearman_translation_signal_axes'], r['rho_met'])} | {cell(r['auroc_signal'], r['auroc_met'])} | "
            f"{cell(r['bpn_auroc_signal'], r['at_least_bpn'])} | {cell(r['auroc_far_signal'], r['auroc_far_met'])} | "
            f"{cell(r['bpn_auroc_far_signal'], r['at_least_bpn_far'])} | {room} |"
        )
    return "\n".join(lines) + "\n"


def compare_backbones(
    base: BenchmarkConfig, labels: Sequence[str], executor: LocalExecutor | RayExecutor | None = None
) -> Path:
    """Run ``base`` once per backbone label into ``base.out/<label>`` and write the comparison."""
    unknown = sorted(set(labels) - set(BACKBONE_VARIANTS))
    if unknown:
        raise ValueError(f"unknown backbone labels {unknown}; choose from {sorted(BACKBONE_VARIANTS)}")
    if len(labels) < 1 or len(set(labels)) != len(labels):
        raise ValueError(f"give distinct backbone labels, got {list(labels)}")
    out = check_output_dir(base.out, "benchmark output folder")
    summaries: dict[str, dict] = {}
    for label in labels:
        cfg = base.replace(out=str(out / label), **BACKBONE_VARIANTS[label])
        path = run_benchmark(cfg, executor)
        summaries[label] = json.loads((path / "results.json").read_text(encoding="utf-8"))["summary"]
    text = (
        f"# Backbones side by side ({', '.join(labels)})\n\nSame data, methods, seeds and training; only the frozen "
        f"backbone differs. Mean ± std over seeds {list(base.seeds)}; per-backbone tables in "
        f"{', '.join(f'{label}/tables.md' for label in labels)}.\n\n" + comparison_table(summaries)
    )
    rows = target_rows(summaries)
    text += (
        "\n## Targets (mean over seeds; the BPN columns give MC dropout's value, and whether the method's reaches it)\n\n"
        + targets_table(rows)
    )
    atomic_write_text(out / "comparison.md", text)
    atomic_write_json(
        out / "comparison.json",
        {
            "labels": list(labels),
            "variants": {k: BACKBONE_VARIANTS[k] for k in labels},
            "targets": TARGETS,
            "target_rows": rows,
            "summaries": summaries,
        },
    )
    return out
