"""Cost of the CVAE's uncertainty sources per image, side by side in one run (prints a table, writes JSON).

    python examples/bench_uncertainty_sources.py [--images 16] [--n 32] [--m 32] [--rounds 5]
        [--out docs/results/score/source_cost.json]

On the bundled model's features of ``--images`` mapped views (cached: the backbone's cost is the same for
every source and reported once), each source of ``envs.observation.UNCERTAINTY_SOURCES`` from the same
``--n`` pose samples per image: ``score`` (the paper's importance-sampled log-likelihood, N x M decoder
rows, sampling included), ``cycle`` (the decoded posterior mean of each sample: N encoder and N decoder
rows, sampling included), ``exact`` (quadrature over the 2-d latent) and ``gap`` (exact - score, both).
One intra-op thread; the sources run in interleaved rounds and the table gives the median ms per image
over rounds, its range and the ratio to ``score``.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from envs.setup import bundled_checkpoint_path
from reloc import load_checkpoint
from reloc.io import atomic_write_json
from reloc.runtime import set_threads
from synth_scenes import get_renderer, make_scene

logger = logging.getLogger("bench_uncertainty_sources")

SOURCES = ("score", "cycle", "exact", "gap")


@torch.no_grad()
def main(images: int, n: int, m: int, rounds: int, out: Path, command: str) -> dict:
    set_threads(1)
    model = load_checkpoint(bundled_checkpoint_path()).eval()
    scene = make_scene("corridor", seed=0, landmarks=0)  # the bundled model's scene
    size = model.config.image_size
    views = get_renderer(size, size).render_many(scene, scene.test_poses(images, np.random.default_rng(0)))
    t0 = time.perf_counter()
    feats = model.features(views)
    backbone_ms = 1000 * (time.perf_counter() - t0) / images

    def run(source: str) -> None:
        g = torch.Generator().manual_seed(0)
        if source == "cycle":
            model.cycle_distance(model.sample_poses(features=feats, n=n, generator=g), features=feats)
            return
        score, samples, _ = model.epistemic_score(features=feats, n=n, m=m, generator=g, return_samples=True)
        if source in ("exact", "gap"):
            exact = model.exact_log_likelihood(samples, features=feats)
            if source == "gap":
                _ = exact.mean(-1) - score.double()

    for source in SOURCES:  # warm-up
        run(source)
    ms: dict[str, list[float]] = {s: [] for s in SOURCES}
    for r in range(rounds):
        for source in SOURCES:
            t = time.perf_counter()
            run(source)
            ms[source].append(1000 * (time.perf_counter() - t) / images)
            logger.info("round %d %s: %.1f ms/image", r, source, ms[source][-1])
    base = float(np.median(ms["score"]))
    rows = [
        {
            "source": s,
            "ms_per_image_median": float(np.median(ms[s])),
            "ms_per_image_min": float(np.min(ms[s])),
            "ms_per_image_max": float(np.max(ms[s])),
            "ratio_to_score": float(np.median(ms[s])) / base,
        }
        for s in SOURCES
    ]
    result = {
        "command": command,
        "threads": torch.get_num_threads(),
        "images": images,
        "n": n,
        "m": m,
        "rounds": rounds,
        "backbone_ms_per_image": backbone_ms,
        "ms_per_image": ms,
        "rows": rows,
    }
    atomic_write_json(out, result)
    print(f"backbone (once for every source): {backbone_ms:.1f} ms/image")
    print("| source | ms/image (median [min, max]) | vs score |")
    print("|---|---|---|")
    for row in rows:
        print(
            f"| {row['source']} | {row['ms_per_image_median']:.1f} [{row['ms_per_image_min']:.1f}, "
            f"{row['ms_per_image_max']:.1f}] | {row['ratio_to_score']:.2f}x |"
        )
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--images", type=int, default=16)
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--m", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("docs/results/score/source_cost.json"))
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if min(a.images, a.n, a.m, a.rounds) < 1:
        ap.error("--images, --n, --m and --rounds must be >= 1")
    main(a.images, a.n, a.m, a.rounds, a.out, "python " + shlex.join(sys.argv))
