"""The benchmark stage: every (family, seed) cell, written one by one, then merged into tables.

    out = main(BenchmarkConfig.named("quick"))      # -> out/results.json, out/tables.md, out/cells/*.json

Cells run in this process or as Ray tasks (:mod:`reloc.benchmark.executors`). Each cell's result is
written atomically by the driver to ``out/cells/<family>_s<seed>.json`` as soon as it is done;
a rerun with the same configuration skips finished cells (``resume``), so an interrupted run resumes
where it stopped: SIGTERM is handled like Ctrl-C (:class:`~synth_scenes.generate.Terminated`, so no
temporary file stays behind), and a full disk stops the run with an :class:`~reloc.io.OutputWriteError`
naming the file, the finished cells kept. The merge (:func:`merge`) reads the cells in the
configuration's order, whatever order they finished in, so the results do not depend on how they were
executed; it replaces ``results.json`` and ``tables.md`` together.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from reloc.benchmark.config import BenchmarkConfig
from reloc.benchmark.executors import Job, LocalExecutor, RayExecutor
from reloc.benchmark.numbing import numbing_table, plot_numbing
from reloc.benchmark.tables import format_tables, summarize
from reloc.io import atomic_paths, atomic_write_json, atomic_write_text, check_output_dir
from synth_scenes.generate import sigterm_as_interrupt

__all__ = ["main", "cell_path", "load_cell", "merge", "pending_cells"]

logger = logging.getLogger(__name__)


def cell_path(out: Path, family: str, seed: int) -> Path:
    """``out/cells/<family or scene>_s<seed>.json``."""
    return out / "cells" / f"{family}_s{seed}.json"


def load_cell(path: Path, cfg: BenchmarkConfig | Any) -> dict | None:
    """A finished cell of the same configuration (``cfg.cell_digest()``), or None (missing, unreadable or
    from another configuration). Also for the real-data benchmark's configurations."""
    try:
        cell = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return cell if isinstance(cell, dict) and cell.get("config_digest") == cfg.cell_digest() else None


def pending_cells(cfg: BenchmarkConfig) -> list[tuple[str, int]]:
    """The (family, seed) cells still to run (all of them without ``resume``)."""
    out = Path(cfg.out)
    todo = [(f, s) for f in cfg.families for s in cfg.seeds]
    if not cfg.resume:
        return todo
    return [(f, s) for f, s in todo if load_cell(cell_path(out, f, s), cfg) is None]


def _strip(cell: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cell.items() if not k.startswith("_")}


def merge(cfg: BenchmarkConfig, wall_seconds: float | None = None) -> Path:
    """Read every cell of ``cfg`` from ``cfg.out/cells`` and write ``results.json`` and ``tables.md``."""
    out = Path(cfg.out)
    cells = []
    for family in cfg.families:
        for seed in cfg.seeds:
            cell = load_cell(cell_path(out, family, seed), cfg)
            if cell is None:
                raise FileNotFoundError(f"benchmark cell {family} seed {seed} is missing in {out / 'cells'}")
            cells.append(cell)
    numbing = None
    if cfg.numbing and (out / "numbing.json").is_file():
        numbing = json.loads((out / "numbing.json").read_text(encoding="utf-8"))
    summary = summarize(cells, cfg)
    threads = cfg.threads
    cell_seconds = sum(float(c.get("seconds") or 0.0) for c in cells)
    wall = (
        f", wall time of this call {wall_seconds / 60:.1f} min on {threads} thread(s)"
        if wall_seconds is not None
        else ""
    )
    wall += f"; the cells took {cell_seconds / 60:.1f} min in all (a resumed run reuses finished cells)"
    header = (
        f"# Uncertainty benchmark\n\nseeds {list(cfg.seeds)}, families {list(cfg.families)}, {cfg.image_size} px, "
        f"{cfg.train_frames} training frames, {cfg.iterations} iterations, preset {cfg.preset}, backbone "
        f"{cfg.backbone or 'preset'}{' (pretrained)' if cfg.pretrained else ''}{wall}.\n"
    )
    text = header + format_tables(summary, cells, cfg) + "\n" + (numbing_table(numbing) if numbing else "") + "\n"
    results = {
        "config": cfg.to_dict(),
        "summary": summary,
        "cells": cells,
        "numbing": numbing,
        "wall_seconds": wall_seconds,
        "cell_seconds": cell_seconds,
    }
    with atomic_paths(out / "results.json", out / "tables.md", parents=True) as (results_tmp, tables_tmp):
        atomic_write_json(results_tmp, results)
        atomic_write_text(tables_tmp, text)
    logger.info("wrote %s and %s", out / "results.json", out / "tables.md")
    return out


def main(cfg: BenchmarkConfig, executor: LocalExecutor | RayExecutor | None = None) -> Path:
    """Run the pending cells (in this process, or on ``executor``), the numbing experiment with the first
    family and seed, and merge. -> the output folder."""
    out = check_output_dir(cfg.out, "benchmark output folder")
    executor = executor or LocalExecutor()
    t0 = time.perf_counter()
    todo = pending_cells(cfg)
    first = (cfg.families[0], cfg.seeds[0])
    need_numbing = cfg.numbing and not (out / "numbing.json").is_file()
    if need_numbing and first not in todo:
        todo.insert(0, first)
    logger.info("benchmark: %d of %d cells to run (%s)", len(todo), len(cfg.families) * len(cfg.seeds), executor.name)
    jobs = [Job(f"{f}_s{s}", cfg, f, s, numbing=need_numbing and (f, s) == first) for f, s in todo]

    def write(job: Job, cell: dict) -> None:
        if "_numbing" in cell:
            numbing = cell.pop("_numbing")
            plot_numbing(numbing, out / "numbing.png")
            atomic_write_json(out / "numbing.json", numbing)
        atomic_write_json(cell_path(out, job.family, job.seed), _strip(cell))

    with sigterm_as_interrupt():
        executor.run(jobs, write, progress=cfg.progress)
    return merge(cfg, time.perf_counter() - t0)
