"""The uncertainty benchmark: CVAE vs BPN, RVL, HR-APR and their combinations on synthetic scenes.

For each scene family (ambiguous corridor, corridor with landmarks, symmetric room, ceiling hall) and
seed — a *cell* — render the mapped trajectory (training), in-distribution test views and every OOD
axis at its graded levels; train every method on the same frozen backbone features and the same data;
evaluate with the one evaluation stack (:mod:`reloc.evaluation.axes`), per OOD axis and pooled, and
measure whether each axis's views can be told from the mapped ones at all (controls vs signals); then
aggregate mean ± std over seeds. The numbing experiment sweeps yaw, lateral offset and light finely
on the first cell.

    python -m reloc.cli benchmark --quick          # one seed, one family, minutes (CI runs it)
    python -m reloc.cli benchmark                  # the full run (5 seeds, 4 families)

Public stage API (used by the ablation and the distributed executors): :func:`prepare_cell`,
:func:`fit_methods`, :func:`predict_methods`, :func:`evaluate_method`, :func:`run_cell`, :func:`main`.
"""

from reloc.benchmark.cell import Cell, evaluate_method, fit_methods, predict_methods, prepare_cell, run_cell
from reloc.benchmark.config import BENCHMARK_PRESETS, FAMILY_SPECS, BenchmarkConfig, FamilySpec
from reloc.benchmark.run import main, merge, pending_cells
from reloc.benchmark.sets import EvalFrames, EvalSets, pixel_novelty, render_sets
from reloc.benchmark.tables import mean_std

__all__ = [
    "BenchmarkConfig",
    "BENCHMARK_PRESETS",
    "FAMILY_SPECS",
    "FamilySpec",
    "Cell",
    "EvalFrames",
    "EvalSets",
    "prepare_cell",
    "fit_methods",
    "predict_methods",
    "evaluate_method",
    "run_cell",
    "render_sets",
    "pixel_novelty",
    "main",
    "merge",
    "pending_cells",
    "mean_std",
]
