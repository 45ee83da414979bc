"""The ``reloc evaluate-predictions`` stage: evaluate any method's saved poses and uncertainties (docs/method.md §8).

Examples::

    # one scene
    reloc evaluate-predictions --predictions pred.txt --ground-truth gt.txt --uncertainty unc.txt \\
        --method CVAE --scene chess --numbing-threshold 0.5 --out outputs/eval_chess

    # several scenes at once: patterns with {scene}, folders or globs
    reloc evaluate-predictions --predictions 'rel/7Scenes/{scene}_predict.txt' \\
        --ground-truth 'rel/7Scenes/{scene}_test_gt.txt' \\
        --uncertainty 'rel/simi_ranking/{scene}_simi_20.txt' --higher-is-certain --out outputs/eval

    # the whole HR-APR PoseNet release (11 scenes + average)
    reloc evaluate-predictions --hrapr-release /path/to/hrapr_posenet --out outputs/hrapr

File formats: :mod:`reloc.datasets.pose_files`; argument forms: :mod:`reloc.evaluation.files`.
Writes ``metrics.json``, ``table.md``, ``table.csv``, ``per_image/`` and ``figures/`` into ``--out``
(:mod:`reloc.evaluation.report`) and prints the Markdown table.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

from reloc.evaluation.files import evaluate_prediction_files, pair_scene_files
from reloc.evaluation.hrapr_release import DEFAULT_METHOD as HRAPR_METHOD
from reloc.evaluation.hrapr_release import evaluate_hrapr_release
from reloc.evaluation.report import write_report
from reloc.io import check_output_dir

__all__ = ["EvaluatePredictionsConfig", "main"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluatePredictionsConfig:
    """Inputs of :func:`main`. Either ``hrapr_release`` or all of predictions / ground_truth /
    uncertainty (each a file, a ``{scene}`` pattern, a folder or a glob)."""

    out: Path
    predictions: str | None = None
    ground_truth: str | None = None
    uncertainty: str | None = None
    higher_is_certain: bool = False
    method: str | None = None
    scene: str | None = None
    numbing_threshold_m: float | None = None
    ood: str | None = None
    hrapr_release: Path | None = None
    closest_fraction: float = 0.1
    figures: bool = True

    def __post_init__(self) -> None:
        files = (self.predictions, self.ground_truth, self.uncertainty)
        if self.hrapr_release is not None:
            if any(f is not None for f in files) or self.ood is not None:
                raise ValueError(
                    "--hrapr-release cannot be combined with --predictions/--ground-truth/--uncertainty/--ood"
                )
        elif any(f is None for f in files):
            raise ValueError("need --predictions, --ground-truth and --uncertainty (or --hrapr-release)")
        th = self.numbing_threshold_m
        if th is not None and not (math.isfinite(th) and th > 0):
            raise ValueError(f"--numbing-threshold must be a positive number of metres, got {self.numbing_threshold_m}")
        if not 0.0 < self.closest_fraction <= 1.0:
            raise ValueError(f"--closest-fraction must be in (0, 1], got {self.closest_fraction}")
        check_output_dir(self.out, "report folder")


def main(cfg: EvaluatePredictionsConfig) -> Path:
    """Evaluate and write the report; returns the output folder."""
    check_output_dir(cfg.out, "report folder")
    if cfg.hrapr_release is not None:
        results = evaluate_hrapr_release(
            cfg.hrapr_release, method=cfg.method or HRAPR_METHOD, numbing_threshold_m=cfg.numbing_threshold_m
        )
    else:
        method = cfg.method or Path(cfg.predictions).stem  # the report's label: the file's name, not "method"
        per_scene = {}
        for files in pair_scene_files(cfg.predictions, cfg.ground_truth, cfg.uncertainty, ood=cfg.ood, scene=cfg.scene):
            per_scene[files.scene] = evaluate_prediction_files(
                files,
                higher_is_certain=cfg.higher_is_certain,
                numbing_threshold_m=cfg.numbing_threshold_m,
                closest_fraction=cfg.closest_fraction,
            )
        results = {method: per_scene}
    return write_report(results, cfg.out, figures=cfg.figures)
