"""Result tables laid out like the paper's Tables 1 and 2: methods x scenes, plus an Average column.

* Table 1, uncertainty quality: cells ``ρ_t / ρ_r`` (Spearman correlation of the uncertainty with
  the translation / rotation error; +1 is ideal).
* Table 2, accuracy: cells ``t m / r °`` (median translation / rotation error).
* When a numbing threshold was used: the same correlations on the images below the threshold.

``results`` is ``{method: {scene: metrics}}`` with metrics from
:func:`reloc.evaluation.protocol.evaluate_predictions`; the Average column is
:func:`~reloc.evaluation.protocol.average_over_scenes`. The CSV holds the same numbers unformatted,
one row per (method, quantity), one column per scene.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from reloc.evaluation.protocol import average_over_scenes
from reloc.io import atomic_write_text

__all__ = ["format_markdown", "format_csv", "write_tables", "scene_order"]

Results = dict[str, dict[str, dict[str, Any]]]

#: CSV quantities, in row order (rows whose quantity no scene has are left out)
CSV_QUANTITIES = (
    "spearman_translation",
    "spearman_rotation",
    "median_translation_m",
    "median_rotation_deg",
    "spearman_translation_filtered",
    "spearman_rotation_filtered",
    "numbing_threshold_m",
    "numbing_n_kept",
    "ause_translation",
    "ause_rotation",
    "auroc_ood",
    "n",
    "n_tied_uncertainty",
)


def scene_order(results: Results) -> list[str]:
    """Scenes in first-seen order over all methods."""
    seen: dict[str, None] = {}
    for per_scene in results.values():
        for scene in per_scene:
            seen.setdefault(scene, None)
    return list(seen)


def _num(x: Any, digits: int) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}f}"


def _pair(m: dict[str, Any] | None, a: str, b: str, fmt: str, digits: int) -> str:
    if m is None or a not in m:
        return ""
    return fmt.format(_num(m.get(a), digits), _num(m.get(b), digits))


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + [":---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _with_average(results: Results, scenes: Sequence[str]) -> dict[str, dict[str, dict[str, Any]]]:
    out = {}
    for method, per_scene in results.items():
        cols = {s: per_scene[s] for s in scenes if s in per_scene}
        out[method] = {**cols, "Average": average_over_scenes(cols)} if cols else {}
    return out


def format_markdown(results: Results, scenes: Sequence[str] | None = None, *, digits: int = 2) -> str:
    """Markdown tables (uncertainty quality, accuracy, numbing if present) of ``{method: {scene: metrics}}``."""
    scenes = list(scenes) if scenes is not None else scene_order(results)
    table = _with_average(results, scenes)
    cols = [*scenes, "Average"]
    header = ["Method", *cols]

    def rows(a: str, b: str, fmt: str, kept: bool = False) -> list[list[str]]:
        out = []
        for method, per in table.items():
            cells = []
            for c in cols:
                cell = _pair(per.get(c), a, b, fmt, digits)
                if kept and c in per and "numbing_n_kept" in per[c]:
                    cell += f" ({per[c]['numbing_n_kept']}/{per[c]['n']})"
                cells.append(cell)
            out.append([method, *cells])
        return out

    parts = [
        "**Spearman ρ between uncertainty and error, translation / rotation (higher is better)**",
        "",
        _table(header, rows("spearman_translation", "spearman_rotation", "{} / {}")),
        "",
        "**Median error, translation m / rotation °**",
        "",
        _table(header, rows("median_translation_m", "median_rotation_deg", "{} m / {}°")),
    ]
    if any("spearman_translation_filtered" in m for per in results.values() for m in per.values()):
        numbing_header = ["Method"]
        for c in scenes:
            ths = {per[c]["numbing_threshold_m"] for per in results.values() if "numbing_threshold_m" in per.get(c, {})}
            numbing_header.append(f"{c} (< {'/'.join(f'{x:g}' for x in sorted(ths))} m)" if ths else c)
        parts += [
            "",
            "**Spearman ρ on images with translation error below the numbing threshold, "
            "translation / rotation (kept images)**",
            "",
            _table(
                [*numbing_header, "Average"],
                rows("spearman_translation_filtered", "spearman_rotation_filtered", "{} / {}", kept=True),
            ),
        ]
    return "\n".join(parts) + "\n"


def format_csv(results: Results, scenes: Sequence[str] | None = None) -> str:
    """CSV: columns ``method, quantity, <scenes...>, Average``; one row per (method, quantity)."""
    scenes = list(scenes) if scenes is not None else scene_order(results)
    table = _with_average(results, scenes)
    cols = [*scenes, "Average"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "quantity", *cols])
    for method, per in table.items():
        for q in CSV_QUANTITIES:
            if not any(q in per.get(c, {}) for c in scenes):
                continue
            row = []
            for c in cols:
                v = per.get(c, {}).get(q)
                row.append("" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.6g}")
            writer.writerow([method, q, *row])
    return buf.getvalue()


def write_tables(
    results: Results, out_dir: str | os.PathLike, scenes: Sequence[str] | None = None
) -> tuple[Path, Path]:
    """Write ``table.md`` and ``table.csv`` into ``out_dir`` (atomically). Returns both paths."""
    out_dir = Path(out_dir)
    md = atomic_write_text(out_dir / "table.md", format_markdown(results, scenes))
    cs = atomic_write_text(out_dir / "table.csv", format_csv(results, scenes))
    return md, cs
