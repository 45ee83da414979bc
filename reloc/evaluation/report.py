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
``sparsification_translation``, ``sparsification_rotation``, ``trajectory`` (the scene box; its
caption counts the predictions off-scene) and, where ``per_image`` carries ``ood_family`` (N,) str and
``ood_level`` (N,) float with at least one OOD family (``"test"`` = in-distribution test frame),
``ood_levels``: the uncertainty and the translation error against the OOD level, per axis
(:func:`reloc.evaluation.plots.plot_uncertainty_by_level`). Per scene with both in-distribution and
OOD frames, ``figures/roc/<scene>.png``: every method's ROC curve of OOD detection by its uncertainty,
with its AUROC (also a table of ``report.html``).

Names: the keys of ``results`` name the files and ``metrics.json``/``table.csv``; ``method_labels`` /
``scene_labels`` (key -> label) rename them where a person reads them: ``table.md``, ``report.html``
and the figures' titles and legends. Without them the keys are shown.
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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reloc.evaluation import plots
from reloc.evaluation.axes import IN_DISTRIBUTION
from reloc.evaluation.html import report_html
from reloc.evaluation.protocol import average_over_scenes
from reloc.evaluation.tables import format_csv, format_markdown, scene_order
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
    cols = [c for c in ("t_err_m", "r_err_deg", "uncertainty", "is_ood", "ood_level") if c in per_image]
    n = len(per_image["t_err_m"])
    names = per_image.get("names") or [str(i) for i in range(n)]
    family = per_image.get("ood_family")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["image", *cols, *(["ood_family"] if family is not None else [])])
    for i in range(n):
        row = [names[i], *(f"{float(per_image[c][i]):.9g}" for c in cols)]
        w.writerow(row + ([str(family[i])] if family is not None else []))
    return buf.getvalue()


Picture = tuple[Path, str]
"""A figure of the page and its caption."""


def _has_ood_levels(pi: dict[str, Any]) -> bool:
    if "ood_family" not in pi or "ood_level" not in pi:
        return False
    return bool(np.any(np.asarray(pi["ood_family"]).astype(str) != IN_DISTRIBUTION))


def _figures(method: str, scene: str, m: dict[str, Any], fig_dir: Path, stem: str) -> list[Picture]:
    """The figures ``fig_dir/<stem>_*.png`` of one (method, scene), titled ``method – scene`` (their
    labels), with captions."""
    pi = m["per_image"]
    u, t, r = pi["uncertainty"], pi["t_err_m"], pi["r_err_deg"]
    base = fig_dir / stem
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
    pictures = [(p, p.stem) for p in out]
    if "gt_centre_world" in pi and "est_centre_world" in pi:
        view = plots.trajectory_view(pi["gt_centre_world"], pi["est_centre_world"])
        path = plots.plot_trajectory(
            pi["gt_centre_world"], pi["est_centre_world"], u, f"{base}_trajectory.png", plane=view.plane, title=title
        )
        pictures.append((path, f"{path.stem}: {view.n_off} of {len(view.off)} predictions off-scene"))
    if _has_ood_levels(pi):
        path = plots.plot_uncertainty_by_level(
            u,
            t,
            pi["ood_family"],
            pi["ood_level"],
            f"{base}_ood_levels.png",
            title=title,
            numbing_threshold_m=threshold,
        )
        pictures.append((path, f"{path.stem}: uncertainty and error by OOD level (median, IQR)"))
    return pictures


def _roc_figure(
    results: Results, scene: str, fig_dir: Path, method_label: dict[str, str], scene_label: str
) -> Path | None:
    """Every method's ROC curve on ``scene`` (those with both OOD and in-distribution frames), or None."""
    curves = {}
    for method, per_scene in results.items():
        pi = per_scene.get(scene, {}).get("per_image", {})
        if "is_ood" in pi and 0 < int(np.sum(pi["is_ood"])) < len(pi["is_ood"]):
            curves[method_label[method]] = (pi["uncertainty"], pi["is_ood"])
    if not curves:
        return None
    return plots.plot_roc(curves, fig_dir / f"{slug(scene)}.png", title=f"OOD detection – {scene_label}")


def _labels(keys: Sequence[str], given: Mapping[str, str] | None, what: str) -> dict[str, str]:
    """``{key: label}`` of every key: the given label or the key; ValueError for a label of an unknown
    key, an empty label or two keys with one label."""
    given = dict(given or {})
    unknown = sorted(set(given) - set(keys))
    if unknown:
        raise ValueError(f"{what}_labels for unknown {what}s {unknown}; known: {list(keys)}")
    out = {k: str(given.get(k, k)) for k in keys}
    if any(not v.strip() for v in out.values()):
        raise ValueError(f"{what}_labels must not be empty, got {given}")
    if len(set(out.values())) < len(out):
        raise ValueError(f"{what}_labels must be distinct, got {out}")
    return out


def _relabel(results: Results, methods: dict[str, str], scenes: dict[str, str]) -> Results:
    return {methods[m]: {scenes[s]: v for s, v in per.items()} for m, per in results.items()}


def write_report(
    results: Results,
    out_dir: str | os.PathLike,
    *,
    scenes: Sequence[str] | None = None,
    figures: bool = True,
    method_labels: Mapping[str, str] | None = None,
    scene_labels: Mapping[str, str] | None = None,
) -> Path:
    """Write the report of ``{method: {scene: metrics}}`` into ``out_dir``; returns ``out_dir``.

    Everything (JSON, tables, per-image CSVs, figures, ``report.html``) is first written into a staging
    folder inside ``out_dir``; only when all of it exists are the files moved into place, so a failure
    (a figure that cannot be drawn, a full disk) leaves no partial report. ``figures=False`` skips the
    PNGs (the slow part). ``method_labels`` / ``scene_labels``: ``{key: label}`` shown instead of the
    keys in ``table.md``, ``report.html`` and the figures (e.g. a method's registered name where the
    key is a file name); the files and ``metrics.json`` keep the keys.
    """
    if not results or not any(results.values()):
        raise ValueError("write_report: no results to write")
    out_dir = check_output_dir(out_dir, "report folder")
    scenes = list(scenes) if scenes is not None else scene_order(results)
    m_label = _labels(list(results), method_labels, "method")
    s_label = _labels(list(dict.fromkeys([*scenes, *scene_order(results)])), scene_labels, "scene")
    shown, shown_scenes = _relabel(results, m_label, s_label), [s_label[s] for s in scenes]
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    try:
        atomic_write_text(stage / "metrics.json", json.dumps(metrics_json(results, scenes), indent=2) + "\n")
        atomic_write_text(stage / "table.md", format_markdown(shown, shown_scenes))
        atomic_write_text(stage / "table.csv", format_csv(results, scenes))
        pictures: dict[str, list[Picture]] = {}
        for method, per_scene in results.items():
            for scene in scenes:
                m = per_scene.get(scene)
                if m is None or "per_image" not in m:
                    continue
                atomic_write_text(
                    stage / "per_image" / slug(method) / f"{slug(scene)}.csv", _per_image_csv(m["per_image"])
                )
                if figures:
                    label = f"{m_label[method]} – {s_label[scene]}"
                    pictures[label] = _figures(
                        m_label[method], s_label[scene], m, stage / "figures" / slug(method), slug(scene)
                    )
        for scene in scenes if figures else ():
            roc = _roc_figure(results, scene, stage / "figures" / "roc", m_label, s_label[scene])
            if roc is not None:
                pictures[f"OOD detection – {s_label[scene]}"] = [(roc, roc.stem)]
        atomic_write_text(stage / "report.html", report_html(shown, shown_scenes, stage, pictures))
        for src in sorted(p for p in stage.rglob("*") if p.is_file()):
            dst = out_dir / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    logger.info("wrote report to %s", out_dir)
    return out_dir
