"""Rendering benchmark for synth_scenes (not a test): prints JSON.

    PYOPENGL_PLATFORM=egl python examples/bench_render.py [--frames 200] [--gen-frames 192]

* ``render_fps[family][size]``: frames/s of ``Renderer.render`` (lit, RGB only) for each family
  at 64, 128 and 224 px, one process, after a warm-up; ``cpu_fps`` divides by the process CPU
  time instead (all llvmpipe threads), a load-independent view on a shared machine.
* ``generate``: dataset-generation rate (render + PNG writing, 128 px, corridor train) with 1 and
  2 worker processes, and the speed-up ratio (includes worker start-up).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from synth_scenes import FAMILIES, GenerateConfig, generate_dataset, get_renderer, make_scene


def render_rates(frames: int, sizes=(64, 128, 224)) -> tuple[dict, dict]:
    wall, cpu = {}, {}
    for family in FAMILIES:
        scene = make_scene(family)
        poses = scene.test_poses(frames, np.random.default_rng(0))
        wall[family], cpu[family] = {}, {}
        for size in sizes:
            r = get_renderer(size, size)
            for T in poses[:10]:  # warm-up (GL upload, shader compilation, framebuffer resize)
                r.render(scene, T)
            t0, c0 = time.perf_counter(), time.process_time()
            for T in poses:
                r.render(scene, T)
            wall[family][str(size)] = round(frames / (time.perf_counter() - t0), 1)
            cpu[family][str(size)] = round(frames / max(time.process_time() - c0, 1e-9), 1)
    return wall, cpu


def generation_rates(frames: int) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            cfg = GenerateConfig(
                family="corridor",
                split="train",
                frames=frames,
                size=128,
                workers=workers,
                out=Path(tmp) / f"w{workers}",
                progress=False,
            )
            t0 = time.perf_counter()
            generate_dataset(cfg)
            out[f"workers_{workers}_fps"] = round(frames / (time.perf_counter() - t0), 1)
    out["speedup"] = round(out["workers_2_fps"] / out["workers_1_fps"], 2)
    out["frames"] = frames
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames per family and size")
    parser.add_argument("--gen-frames", type=int, default=192, help="frames per generated dataset")
    args = parser.parse_args()
    load_before = os.getloadavg()
    wall, cpu = render_rates(args.frames)
    gen = generation_rates(args.gen_frames)
    print(
        json.dumps(
            {
                "platform": os.environ.get("PYOPENGL_PLATFORM"),
                "cpu_count": os.cpu_count(),
                "loadavg_1min_before": round(load_before[0], 2),
                "loadavg_1min_after": round(os.getloadavg()[0], 2),
                "render_fps": wall,
                "render_cpu_fps": cpu,
                "generate": gen,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
