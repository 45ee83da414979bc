"""Generate a train + test + a few OOD sets for one scene family into ``outputs/``, with previews.

    PYOPENGL_PLATFORM=egl python examples/generate_dataset.py --family corridor [--frames 200] [--size 128]
        [--workers 2] [--executor ray --shards 8]

Each set is one dataset directory (``outputs/synth/<family>/<name>``) readable with
``synth_scenes.load_dataset``, with ``preview.html`` / ``preview.png`` inside; the same seed means the
same scene in every set. Interrupted? Run the same command again: finished sets are skipped and an
unfinished one resumes from the frames already written.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from synth_scenes import FAMILIES, GenerateConfig, generate_dataset
from synth_scenes.preview import write_preview
from synth_scenes.shards import EXECUTORS


def main() -> None:
    parser = argparse.ArgumentParser(description="train/test/OOD datasets for one synth_scenes family")
    parser.add_argument("--family", default="corridor", choices=sorted(FAMILIES))
    parser.add_argument("--frames", type=int, default=200, help="train frames (test: half, OOD: per level)")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--landmarks", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--executor", default="local", choices=EXECUTORS)
    parser.add_argument("--shards", type=int, default=None)
    parser.add_argument("--out", default="outputs/synth")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    root = Path(args.out) / args.family
    common = dict(
        family=args.family,
        params={"landmarks": args.landmarks},
        size=args.size,
        seed=args.seed,
        workers=args.workers,
        executor=args.executor,
        shards=args.shards,
    )
    sets = {
        "train": GenerateConfig(**common, split="train", frames=args.frames, out=root / "train"),
        "test": GenerateConfig(**common, split="test", frames=max(1, args.frames // 2), out=root / "test"),
    }
    per_level = max(1, args.frames // 10)
    for ood in ("lateral", "yaw", "light", "unseen"):
        sets[f"ood_{ood}"] = GenerateConfig(**common, split="ood", ood=ood, frames=per_level, out=root / f"ood_{ood}")
    for name, cfg in sets.items():
        path = generate_dataset(cfg)
        page, _ = write_preview(path, n=16)
        print(f"{name}: {path}  preview: {page}")


if __name__ == "__main__":
    main()
