"""Copy the small results of the committed commands into docs/results/ (the data behind every table).

    python examples/export_results.py --benchmark outputs/benchmark --ablation outputs/ablation

From a benchmark folder (``reloc benchmark --backbones ...``): ``comparison.md`` and ``comparison.json`` (the
targets; the summaries are in the backbones' files) and, per backbone,
``tables.md`` and ``summary.json`` (configuration, per-seed values of every aggregated number, the pixel
novelty of every axis, the numbing sweeps; the per-frame data stay in ``outputs``). From an ablation
folder: ``ablation.md`` and ``ablation.json`` without per-frame data.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from reloc.io import atomic_write_json


def _strip_frames(cell: dict) -> dict:
    return {k: v for k, v in cell.items() if k != "frames"}


def export_benchmark(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    if (src / "comparison.md").is_file():
        shutil.copyfile(src / "comparison.md", dst / "comparison.md")
    if (src / "comparison.json").is_file():  # without the summaries: each backbone's summary.json has them
        blob = json.loads((src / "comparison.json").read_text(encoding="utf-8"))
        blob.pop("summaries", None)
        atomic_write_json(dst / "comparison.json", blob)
    folders = [p for p in sorted(src.iterdir()) if (p / "results.json").is_file()] or [src]
    for folder in folders:
        results = json.loads((folder / "results.json").read_text(encoding="utf-8"))
        out = dst / folder.name if folder != src else dst
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(folder / "tables.md", out / "tables.md")
        atomic_write_json(
            out / "summary.json",
            {
                "config": results["config"],
                "summary": results["summary"],
                "numbing": results.get("numbing"),
                "wall_seconds": results.get("wall_seconds"),
                "cells": [
                    {k: c.get(k) for k in ("family", "seed", "novelty_auroc", "seconds", "training")}
                    for c in results["cells"]
                ],
            },
        )
        if (folder / "numbing.png").is_file():
            shutil.copyfile(folder / "numbing.png", out / "numbing.png")


def export_ablation(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "ablation.md", dst / "ablation.md")
    blob = json.loads((src / "ablation.json").read_text(encoding="utf-8"))
    blob["results"] = {name: [_strip_frames(c) for c in cells] for name, cells in blob["results"].items()}
    atomic_write_json(dst / "ablation.json", blob)
    if (src / "estimator.json").is_file():
        shutil.copyfile(src / "estimator.json", dst / "estimator.json")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--benchmark", type=Path)
    ap.add_argument("--ablation", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/results"))
    a = ap.parse_args()
    if a.benchmark:
        export_benchmark(a.benchmark, a.out / "benchmark")
    if a.ablation:
        export_ablation(a.ablation, a.out / "ablation")
