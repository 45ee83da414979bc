"""Write an evaluation report: ``metrics.json``, ``table.md``, ``table.csv``, per-image CSVs, figures.

``results`` is ``{method: {scene: metrics}}`` (metrics from
:func:`reloc.evaluation.protocol.evaluate_predictions`). ``metrics.json`` has one of three shapes:

* one method, one scene: the flat metrics dict (with ``method`` and ``scene``);
* one method, several scenes: ``{"method", "scenes": {scene: metrics}, "average": metrics}``;
* several methods: ``{"methods": {method: {"scenes": ..., "average": ...}}}``.

NaN (an undefined correlation) is written as ``null``. The per-image arrays are not in the JSON;
they go to ``per_image/<method>/<scene>.csv``. Figures (``figures/<method>/<scene>_*.png``):
``scatter_translation``, ``scatter_rotation``, with a numbing threshold also
``scatter_translation_below_threshold`` and ``scatter_rotation_below_threshold``,
``sparsification_translation``, ``sparsification_rotation`` and ``trajectory``; per scene with both
in-distribution and OOD frames, ``figures/roc/<scene>.png``: every method's ROC curve of OOD detection
by its uncertainty, with its AUROC (also a table of ``report.html``).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reloc.evaluation import plots
from reloc.evaluation.html import report_html
from reloc.evaluation.protocol import average_over_scenes
from reloc.evaluation.tables import scene_order, write_tables
from reloc.io import atomic_write_text, check_output_dir

__all__ = ["write_report", "metrics_json", "slug"]

logger = logging.getLogger(__name__)

Results = dict[str, dict[str, dict[str, Any]]]


def slug(name: str) -> str:
    """A file-name-safe version of a method or scene name."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_")
    return s or "unnamed"


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items() if k != "per_image"}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if math.isnan(float(x)) else float(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def metrics_json(results: Results, scenes: Sequence[str] | None = None) -> dict[str, Any]:
    """The ``metrics.json`` content (see the module docstring), without per-image arrays."""
    scenes = list(scenes) if scenes is not None else scene_order(results)
    blocks = {}
    for method, per_scene in results.items():
        cols = {s: per_scene[s] for s in scenes if s in per_scene}
        blocks[method] = {"scenes": cols, "average": average_over_scenes(cols)} if cols else {"scenes": {}}
    if len(results) == 1:
        ((method, block),) = blocks.items()
        if len(block["scenes"]) == 1:
            ((scene, m),) = block["scenes"].items()
            return _jsonable({"method": method, **m, "scene": scene})
        return _jsonable({"method": method, **block})
    return _jsonable({"methods": blocks})


def _per_image_csv(per_image: dict[str, Any]) -> str:
    cols = [c for c in ("t_err_m", "r_err_deg", "uncertainty", "is_ood") if c in per_image]
    n = len(per_image["t_err_m"])
    names = per_image.get("names") or [str(i) for i in range(n)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["image", *cols])
    for i in range(n):
        w.writerow([names[i], *(f"{float(per_image[c][i]):.9g}" for c in cols)])
    return buf.getvalue()


def _figures(method: str, scene: str, m: dict[str, Any], fig_dir: Path) -> list[Path]:
    pi = m["per_image"]
    u, t, r = pi["uncertainty"], pi["t_err_m"], pi["r_err_deg"]
    base = fig_dir / slug(scene)
    title = f"{method} – {scene}"
    t_label, r_label = "translation error [m]", "rotation error [°]"
    out = [
        plots.plot_uncertainty_vs_error(u, t, f"{base}_scatter_translation.png", error_label=t_label, title=title),
        plots.plot_uncertainty_vs_error(u, r, f"{base}_scatter_rotation.png", error_label=r_label, title=title),
        plots.plot_sparsification(u, t, f"{base}_sparsification_translation.png", error_label=t_label, title=title),
        plots.plot_sparsification(u, r, f"{base}_sparsification_rotation.png", error_label=r_label, title=title),
    ]
    threshold = m.get("numbing_threshold_m")
    if threshold is not None:
        keep = t < threshold  # both views filtered by the translation error, as the correlations
        sub = f"{title}, t err < {threshold:g} m"
        out += [
            plots.plot_uncertainty_vs_error(
                u, t, f"{base}_scatter_translation_below_threshold.png", error_label=t_label, title=sub, keep=keep
            ),
            plots.plot_uncertainty_vs_error(
                u, r, f"{base}_scatter_rotation_below_threshold.png", error_label=r_label, title=sub, keep=keep
            ),
        ]
    if "gt_centre_world" in pi and "est_centre_world" in pi:
        out.append(
            plots.plot_trajectory(
                pi["gt_centre_world"], pi["est_centre_world"], u, f"{base}_trajectory.png", title=title
            )
        )
    return out


def _roc_figure(results: Results, scene: str, fig_dir: Path) -> Path | None:
    """Every method's ROC curve on ``scene`` (those with both OOD and in-distribution frames), or None."""
    curves = {}
    for method, per_scene in results.items():
        pi = per_scene.get(scene, {}).get("per_image", {})
        if "is_ood" in pi and 0 < int(np.sum(pi["is_ood"])) < len(pi["is_ood"]):
            curves[method] = (pi["uncertainty"], pi["is_ood"])
    if not curves:
        return None
    return plots.plot_roc(curves, fig_dir / f"{slug(scene)}.png", title=f"OOD detection – {scene}")


def write_report(
    results: Results,
    out_dir: str | os.PathLike,
    *,
    scenes: Sequence[str] | None = None,
    figures: bool = True,
) -> Path:
    """Write the report of ``{method: {scene: metrics}}`` into ``out_dir``; returns ``out_dir``.

    Everything (JSON, tables, per-image CSVs, figures, ``report.html``) is first written into a staging
    folder inside ``out_dir``; only when all of it exists are the files moved into place, so a failure
    (a figure that cannot be drawn, a full disk) leaves no partial report. ``figures=False`` skips the
    PNGs (the slow part).
    """
    if not results or not any(results.values()):
        raise ValueError("write_report: no results to write")
    out_dir = check_output_dir(out_dir, "report folder")
    scenes = list(scenes) if scenes is not None else scene_order(results)
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    try:
        atomic_write_text(stage / "metrics.json", json.dumps(metrics_json(results, scenes), indent=2) + "\n")
        write_tables(results, stage, scenes)
        pictures: dict[str, list[Path]] = {}
        for method, per_scene in results.items():
            for scene in scenes:
                m = per_scene.get(scene)
                if m is None or "per_image" not in m:
                    continue
                atomic_write_text(
                    stage / "per_image" / slug(method) / f"{slug(scene)}.csv", _per_image_csv(m["per_image"])
                )
                if figures:
                    pictures[f"{method} – {scene}"] = _figures(method, scene, m, stage / "figures" / slug(method))
        for scene in scenes if figures else ():
            roc = _roc_figure(results, scene, stage / "figures" / "roc")
            if roc is not None:
                pictures[f"OOD detection – {scene}"] = [roc]
        atomic_write_text(stage / "report.html", report_html(results, scenes, stage, pictures))
        for src in sorted(p for p in stage.rglob("*") if p.is_file()):
            dst = out_dir / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    logger.info("wrote report to %s", out_dir)
    return out_dir
