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

from reloc.benchmark.config import BenchmarkConfig
from reloc.benchmark.executors import LocalExecutor, RayExecutor
from reloc.benchmark.run import main as run_benchmark
from reloc.benchmark.tables import mean_std
from reloc.io import atomic_write_json, atomic_write_text, check_output_dir

__all__ = ["BACKBONE_VARIANTS", "compare_backbones", "comparison_table"]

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
    atomic_write_text(out / "comparison.md", text)
    atomic_write_json(
        out / "comparison.json",
        {"labels": list(labels), "variants": {k: BACKBONE_VARIANTS[k] for k in labels}, "summaries": summaries},
    )
    return out
