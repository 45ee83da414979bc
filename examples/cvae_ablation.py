"""The CVAE ablation (reloc.benchmark.ablation) and the score estimator study on the bundled model.

    python examples/cvae_ablation.py [--group pretrained] [--variants NAME ...] [--seeds 0 1 2] [--out outputs/ablation]

Runs the ablation's variants (one option of the model or of its training changed at a time, on the
benchmark's own data and cells; see ``reloc ablation --help`` for the list), then the score estimator's
spread and cost against N = M on the environment's bundled model (16 test + 16 yaw-1.2 views of the
default corridor). Writes ``ablation.md`` / ``ablation.json`` and ``estimator.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from envs.setup import bundled_checkpoint_path
from reloc.benchmark.ablation import GROUPS, AblationConfig, main
from reloc.benchmark.estimator import estimator_study
from reloc.checkpoint import checkpoint_meta
from reloc.io import atomic_write_json
from synth_scenes import get_renderer, make_scene


def estimator(out) -> list[dict]:
    path = bundled_checkpoint_path()
    size = int(checkpoint_meta(path).get("image_size", 128))
    scene = make_scene("corridor", seed=0, landmarks=0)
    rng = np.random.default_rng(0)
    poses = np.concatenate([scene.test_poses(16, rng), scene.ood_poses("yaw", 1.2, 16, rng)])
    images = get_renderer(size, size).render_many(scene, poses)
    rows = estimator_study(path, images)
    atomic_write_json(out / "estimator.json", {"checkpoint": str(path), "rows": rows})
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--out", default="outputs/ablation")
    ap.add_argument("--variants", nargs="*", help="names or unique substrings (default: the group's)")
    ap.add_argument("--group", choices=sorted(GROUPS), default="all")
    ap.add_argument("--no-estimator", action="store_true", help="skip the N/M estimator study")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    out = main(AblationConfig(out=a.out, seeds=tuple(a.seeds), variants=tuple(a.variants or ()), group=a.group))
    print((out / "ablation.md").read_text(encoding="utf-8"))
    if not a.no_estimator:
        for row in estimator(out):
            print(row)
