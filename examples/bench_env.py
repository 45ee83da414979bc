"""Environment speed benchmark (prints JSON): CVAEReloc-v0 steps/s and where the time goes.

    python examples/bench_env.py [--steps 200]

For N = M = 32 at 64 and 128 px, with and without the image in the observation: steps/s of
``env.step`` with random actions, and the per-step time of its parts (render, backbone, CVAE
scoring, the rest) measured by timing the same calls in isolation on the same poses.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch


def bench(size: int, include_image: bool, steps: int, n: int = 32, m: int = 32, window: int = 0) -> dict:
    from envs.cvae_reloc import CVAERelocEnv

    env = CVAERelocEnv(
        image_size=size, include_image=include_image, n_samples=n, m_samples=m, uncertainty_window=window
    )
    env.reset(seed=0, options={"start": "mapped"})
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 8, steps)
    for a in actions[:10]:  # warm-up
        env.step(int(a))
    poses = []
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, _, info = env.step(int(a))
        poses.append(info["world_from_cam"])
        if term:
            env.reset(seed=int(a))
    total = time.perf_counter() - t0
    # component timings on the same poses
    r = env._renderer
    t = time.perf_counter()
    imgs = [r.render(env.scene, T) for T in poses]
    t_render = time.perf_counter() - t
    t = time.perf_counter()
    with torch.no_grad():
        feats = [env.model.features(im[None]) for im in imgs]
    t_backbone = time.perf_counter() - t
    g = torch.Generator().manual_seed(0)
    t = time.perf_counter()
    for f in feats:
        env.model.epistemic_score(features=f, n=n, m=m, generator=g, return_samples=True)
    t_score = time.perf_counter() - t
    env.close()
    k = len(poses)
    ms = lambda x: 1000 * x / k  # noqa: E731
    return {
        "size": size,
        "include_image": include_image,
        "n": n,
        "m": m,
        "uncertainty_window": window,
        "steps_per_s": k / total,
        "ms_per_step": ms(total),
        "render_ms": ms(t_render),
        "backbone_ms": ms(t_backbone),
        "scoring_ms": ms(t_score),
        "other_ms": ms(total - t_render - t_backbone - t_score),
    }


def main(steps: int = 200) -> list[dict]:
    from reloc.train import set_threads

    set_threads()
    rows = [bench(size, img, steps) for size in (64, 128) for img in (False, True)]
    rows.append(bench(128, False, steps, window=4))  # sequence uncertainty: 3 more likelihood evaluations per step
    base = next(r for r in rows if r["size"] == 128 and not r["include_image"] and r["uncertainty_window"] == 0)
    rows[-1]["slowdown_vs_window_0"] = base["steps_per_s"] / rows[-1]["steps_per_s"]
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200)
    a = ap.parse_args()
    print(json.dumps({"threads": torch.get_num_threads(), "results": main(a.steps)}, indent=1))
