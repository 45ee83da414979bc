"""Ray executor vs the local one, on this machine, in one run (prints JSON).

    python examples/bench_ray.py [--seeds 0 1] [--out outputs/bench_ray]

Runs the benchmark's quick configuration (64 px, 400 training frames, 400 iterations, the six quick
methods) for the given seeds twice from scratch: cells one after another in this process (1 intra-op
thread), then one Ray task per cell on a local Ray instance with one CPU per task. Reports both wall
times, the speed-up, the per-cell cost a cluster would parallelise (the mean cell time) and Ray's
start-up time, and checks that both executors wrote identical cells (bit-exact rendering, seeded training).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

from reloc.benchmark import BenchmarkConfig, main
from reloc.benchmark.executors import LocalExecutor, make_executor
from reloc.io import atomic_write_json
from reloc.runtime import THREADS_ENV, set_threads


def _cells(out: Path) -> dict:
    skip = ("seconds", "timings", "training", "attempts")
    return {
        p.name: json.dumps({k: v for k, v in json.loads(p.read_text()).items() if k not in skip}, sort_keys=True)
        for p in sorted((out / "cells").iterdir())
    }


def run(seeds: tuple[int, ...], out: Path) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    # one intra-op thread on both sides: the local stage reads CVAE_RELOC_THREADS (all cores when unset), and
    # torch's CPU reductions round differently on 1 and 2 threads, so the cells would differ in the last digits
    os.environ[THREADS_ENV] = "1"
    set_threads(1)
    base = BenchmarkConfig.named("quick", seeds=seeds, numbing=False, store_frames=False)
    t0 = time.perf_counter()
    main(base.replace(out=str(out / "local")), LocalExecutor())
    local = time.perf_counter() - t0
    import ray  # noqa: PLC0415 - optional dependency (the 'distributed' extra)

    t0 = time.perf_counter()
    ray.init(
        num_cpus=len(seeds),
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"CVAE_RELOC_THREADS": "1", "OMP_NUM_THREADS": "1"}},
    )
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    main(base.replace(out=str(out / "ray")), make_executor("ray"))
    remote = time.perf_counter() - t0
    ray.shutdown()
    cells = [json.loads(p.read_text()) for p in sorted((out / "local" / "cells").iterdir())]
    result = {
        "seeds": list(seeds),
        "cells": len(cells),
        "local_seconds": local,
        "ray_seconds": remote,
        "ray_startup_seconds": startup,
        "speedup": local / remote,
        "mean_cell_seconds": sum(c["seconds"] for c in cells) / len(cells),
        "identical_cells": _cells(out / "local") == _cells(out / "ray"),
    }
    atomic_write_json(out / "bench_ray.json", result)
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_ray"))
    a = ap.parse_args()
    print(json.dumps(run(tuple(a.seeds), a.out), indent=1))
