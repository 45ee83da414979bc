"""Training cost per iteration of the model presets, measured side by side (prints a table, writes JSON).

    python examples/bench_train_presets.py [--presets cpu paper-cpu-mc8 paper-cpu] [--iterations 10]
        [--rounds 3] [--out docs/results/perf/train_presets.json]

Each preset trains its own model for ``--iterations`` iterations on cached frozen-backbone features of
synthetic poses (the path of every ``cache_features`` preset: the backbone's cost is paid once per
training image, not per iteration), one intra-op thread. The presets run in interleaved rounds (round r
runs every preset once), so a change of machine load hits them alike; the table gives the median
ms/iteration over rounds, its range, the ratio to the first preset, and the wall time of the preset's
full schedule at that median. The first call of each preset is a warm-up and not counted.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from reloc import CVAE, get_preset
from reloc.geometry import se3_exp
from reloc.io import atomic_write_json
from reloc.runtime import set_threads
from reloc.training import train_model

logger = logging.getLogger("bench_train_presets")


def time_preset(name: str, iterations: int, poses: torch.Tensor, seed: int) -> float:
    """ms per iteration of ``iterations`` training iterations of preset ``name`` (fresh model)."""
    p = get_preset(name)
    torch.manual_seed(seed)
    model = CVAE(p.model.replace(pretrained=False))  # the weights do not change the cost; no file is read
    raw = torch.randn(len(poses), model.feature_dim, generator=torch.Generator().manual_seed(1))
    cfg = p.train.replace(iterations=iterations, log_every=iterations, kl_warmup_iters=0, kl_ramp_iters=1)
    t0 = time.perf_counter()
    train_model(model, poses, raw_features=raw, cfg=cfg, progress=False)
    return 1000 * (time.perf_counter() - t0) / iterations


def main(presets: Sequence[str], iterations: int, rounds: int, out: Path, command: str) -> dict:
    set_threads(1)
    poses = se3_exp(torch.randn(1000, 6, generator=torch.Generator().manual_seed(0)) * 0.5)
    for name in presets:
        get_preset(name)  # unknown names fail before any work
        time_preset(name, 2, poses, 0)  # warm-up
    ms: dict[str, list[float]] = {name: [] for name in presets}
    for r in range(rounds):
        for name in presets:
            ms[name].append(time_preset(name, iterations, poses, r))
            logger.info("round %d %s: %.1f ms/iteration", r, name, ms[name][-1])
    base = float(np.median(ms[presets[0]]))
    rows = []
    for name in presets:
        p = get_preset(name).train
        med = float(np.median(ms[name]))
        rows.append(
            {
                "preset": name,
                "batch_size": p.batch_size,
                "mc_samples": p.mc_samples,
                "decoder_rows_per_iteration": p.batch_size * p.mc_samples,
                "iterations": p.iterations,
                "ms_per_iteration_median": med,
                "ms_per_iteration_min": float(np.min(ms[name])),
                "ms_per_iteration_max": float(np.max(ms[name])),
                "ratio_to_first": med / base,
                "schedule_minutes": med * p.iterations / 60_000,
            }
        )
    result = {
        "command": command,
        "threads": torch.get_num_threads(),
        "iterations_per_round": iterations,
        "rounds": rounds,
        "ms_per_iteration": ms,
        "rows": rows,
    }
    atomic_write_json(out, result)
    print("| preset | batch x K | ms/iteration (median [min, max]) | vs first | full schedule |")
    print("|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['preset']} | {row['batch_size']} x {row['mc_samples']} | {row['ms_per_iteration_median']:.0f} "
            f"[{row['ms_per_iteration_min']:.0f}, {row['ms_per_iteration_max']:.0f}] | {row['ratio_to_first']:.1f}x | "
            f"{row['iterations']} it = {row['schedule_minutes']:.0f} min |"
        )
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper-cpu-mc8", "paper-cpu"])
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("docs/results/perf/train_presets.json"))
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if a.iterations < 1 or a.rounds < 1:
        ap.error("--iterations and --rounds must be >= 1")
    main(a.presets, a.iterations, a.rounds, a.out, "python " + shlex.join(sys.argv))
