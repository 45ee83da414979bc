"""Evaluate saved predictions: resolve file arguments to per-scene files, read, match, evaluate.

A file argument (predictions, ground truth, uncertainty, OOD labels) is one of

* a **file**: one scene;
* a **pattern with ``{scene}``**, e.g. ``release/7Scenes/{scene}_predict.txt`` (other glob
  characters allowed): one scene per match, the scene name is what ``{scene}`` matched;
* a **directory**: every ``*.txt`` in it; or a **glob** without ``{scene}``: every match. The scene
  name is the file stem without a role suffix (``_predict``, ``_predictions``, ``_pred``,
  ``_test_gt``, ``_gt``, ``_ground_truth``, ``_uncertainty``, ``_unc``, ``_simi_<radius>``,
  ``_score(s)``, ``_ood``).

The three arguments must name the same scenes (the error lists what is missing where). Within a
scene, lines are matched by image name (:mod:`reloc.evaluation.matching`); the ground truth fixes
the image set and order. A predictions file that repeats image names holds samples (the same
number per image) and is evaluated with the closest-fraction rule.
"""

from __future__ import annotations

import glob as globlib
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reloc.datasets.pose_files import read_pose_file, read_uncertainty_file
from reloc.evaluation.matching import align_by_name, group_samples, normalize_image_name
from reloc.evaluation.protocol import evaluate_predictions

__all__ = ["SceneFiles", "resolve_scene_files", "pair_scene_files", "evaluate_prediction_files", "scene_from_stem"]

logger = logging.getLogger(__name__)

_ROLE_SUFFIX = re.compile(
    r"_(predict|predictions|pred|test_gt|gt|ground_truth|uncertainty|unc|simi_\d+|scores?|ood)$", re.IGNORECASE
)
_GLOB_CHARS = set("*?[")


@dataclass(frozen=True)
class SceneFiles:
    """The files of one scene."""

    scene: str
    predictions: Path
    ground_truth: Path
    uncertainty: Path
    ood: Path | None = None


def scene_from_stem(stem: str) -> str:
    """``chess_predict`` -> ``chess``; ``KingsCollege_simi_150`` -> ``KingsCollege``."""
    return _ROLE_SUFFIX.sub("", stem)


def _glob_piece_to_regex(piece: str) -> str:
    out = []
    for ch in piece:
        out.append("[^/]*" if ch == "*" else "[^/]" if ch == "?" else re.escape(ch))
    return "".join(out)


def resolve_scene_files(spec: str | os.PathLike, role: str = "file") -> dict[str | None, Path]:
    """Resolve one file argument (see the module docstring) -> ``{scene: path}``; ``{None: path}``
    for a single file. ``FileNotFoundError`` naming the argument when nothing matches."""
    spec = str(spec)
    if "{scene}" in spec:
        if spec.count("{scene}") != 1:
            raise ValueError(f"{role} pattern must contain '{{scene}}' once: {spec}")
        prefix, suffix = spec.split("{scene}")
        regex = re.compile(_glob_piece_to_regex(prefix) + r"(?P<scene>[^/]+?)" + _glob_piece_to_regex(suffix) + r"\Z")
        found: dict[str | None, Path] = {}
        for match in sorted(globlib.glob(prefix + "*" + suffix)):
            m = regex.match(match)
            if m is not None and Path(match).is_file():
                found[m.group("scene")] = Path(match)
        if not found:
            raise FileNotFoundError(f"no {role} file matches {spec}")
        return found
    path = Path(spec)
    if path.is_file():
        return {None: path}
    if path.is_dir():
        files = sorted(p for p in path.glob("*.txt") if p.is_file())
        where = f"{role} directory {path} has no *.txt files"
    elif _GLOB_CHARS & set(spec):
        files = sorted(Path(p) for p in globlib.glob(spec) if Path(p).is_file())
        where = f"no {role} file matches {spec}"
    else:
        raise FileNotFoundError(f"{role} not found: {path}")
    if not files:
        raise FileNotFoundError(where)
    found = {}
    for f in files:
        scene = scene_from_stem(f.stem)
        if scene in found:
            raise ValueError(f"{role}: files {found[scene]} and {f} both map to scene {scene!r}")
        found[scene] = f
    return found


def pair_scene_files(
    predictions: str | os.PathLike,
    ground_truth: str | os.PathLike,
    uncertainty: str | os.PathLike,
    *,
    ood: str | os.PathLike | None = None,
    scene: str | None = None,
) -> list[SceneFiles]:
    """Resolve the file arguments and pair them by scene. ``scene`` names a single-file scene, or
    selects one scene of a multi-scene set."""
    roles = {"predictions": predictions, "ground truth": ground_truth, "uncertainty": uncertainty}
    if ood is not None:
        roles["OOD labels"] = ood
    resolved = {role: resolve_scene_files(spec, role) for role, spec in roles.items()}
    single = [role for role, r in resolved.items() if None in r]
    if single and len(single) != len(resolved):
        multi = [role for role in resolved if role not in single]
        raise ValueError(f"{', '.join(single)} name a single file but {', '.join(multi)} name several scenes")
    if single:
        name = scene or scene_from_stem(resolved["ground truth"][None].stem)
        r = {role: v[None] for role, v in resolved.items()}
        return [SceneFiles(name, r["predictions"], r["ground truth"], r["uncertainty"], r.get("OOD labels"))]
    scenes = list(resolved["ground truth"])
    problems = []
    for role, r in resolved.items():
        missing = [s for s in scenes if s not in r]
        extra = [s for s in r if s not in resolved["ground truth"]]
        if missing:
            problems.append(f"{role} missing for scene(s) {missing}")
        if extra:
            problems.append(f"{role} for scene(s) {extra} without ground truth")
    if problems:
        raise ValueError("; ".join(problems))
    if scene is not None:
        if scene not in scenes:
            raise ValueError(f"scene {scene!r} not found; available: {scenes}")
        scenes = [scene]
    return [
        SceneFiles(
            s,
            resolved["predictions"][s],
            resolved["ground truth"][s],
            resolved["uncertainty"][s],
            resolved["OOD labels"][s] if "OOD labels" in resolved else None,
        )
        for s in scenes
    ]


def evaluate_prediction_files(
    files: SceneFiles,
    *,
    higher_is_certain: bool = False,
    numbing_threshold_m: float | None = None,
    closest_fraction: float = 0.1,
) -> dict[str, Any]:
    """Read one scene's files, match them by image name and run the protocol.

    ``higher_is_certain``: the file holds a confidence (e.g. HR-APR similarity); it is negated so
    that the uncertainty is higher = less certain.
    """
    gt_names, gt = read_pose_file(files.ground_truth)
    if not gt_names:
        raise ValueError(f"ground-truth file has no poses: {files.ground_truth}")
    pred_names, pred = read_pose_file(files.predictions)
    keys = [normalize_image_name(n) for n in pred_names]
    if len(set(keys)) != len(keys):
        pred_names, pred = group_samples(pred_names, pred)  # (N, S, 4, 4)
        logger.info("%s: %d images x %d samples", files.scene, pred.shape[0], pred.shape[1])
    pred = align_by_name(
        gt_names,
        pred_names,
        pred,
        what=f"predictions {files.predictions.name}",
        reference_what=f"ground truth {files.ground_truth.name}",
    )
    unc_names, values = read_uncertainty_file(files.uncertainty)
    values = align_by_name(
        gt_names,
        unc_names,
        values,
        what=f"uncertainty {files.uncertainty.name}",
        reference_what=f"ground truth {files.ground_truth.name}",
    )
    uncertainty = -values if higher_is_certain else values
    is_ood = None
    if files.ood is not None:
        ood_names, labels = read_uncertainty_file(files.ood)
        if not np.isin(labels, (0.0, 1.0)).all():
            raise ValueError(f"OOD labels must be 0 or 1: {files.ood}")
        is_ood = align_by_name(
            gt_names,
            ood_names,
            labels,
            what=f"OOD labels {files.ood.name}",
            reference_what=f"ground truth {files.ground_truth.name}",
        ).astype(bool)
    return evaluate_predictions(
        pred,
        gt,
        uncertainty,
        is_ood=is_ood,
        numbing_threshold_m=numbing_threshold_m,
        scene_name=files.scene,
        names=list(gt_names),
        closest_fraction=closest_fraction,
    )
