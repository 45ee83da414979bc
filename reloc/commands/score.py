"""``reloc score``: pose samples, point estimates and epistemic scores of a dataset's images.

Writes into ``--out``: ``predictions.txt`` (medoid of the samples, lines ``image x y z qw qx qy qz``),
``uncertainty.txt`` (lines ``image value``, value = -epistemic score, higher = less certain),
``ground_truth.txt`` (the dataset's poses) and ``samples.npz`` (all samples and scores), so that
``reloc evaluate-predictions --predictions OUT/predictions.txt --ground-truth OUT/ground_truth.txt
--uncertainty OUT/uncertainty.txt`` evaluates them.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

HELP = "sample poses and epistemic scores for a dataset with a trained checkpoint"

logger = logging.getLogger(__name__)


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True, help="synth_scenes dataset directory")
    p.add_argument("--out", required=True)
    p.add_argument("--n", type=int, default=100, help="pose samples per image (N)")
    p.add_argument("--m", type=int, default=100, help="importance samples per pose (M)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--device", default="auto")


def main(
    checkpoint: str,
    data: str,
    out: str,
    n: int = 100,
    m: int = 100,
    seed: int = 0,
    batch_size: int = 16,
    device: str = "auto",
) -> Path:
    import numpy as np
    import torch
    from tqdm.auto import tqdm

    from reloc.checkpoint import load_checkpoint
    from reloc.datasets.pose_files import write_pose_file, write_uncertainty_file
    from reloc.train import pick_device, set_threads
    from synth_scenes import load_dataset

    set_threads()
    dev = pick_device(device)
    model = load_checkpoint(checkpoint, map_location=dev)
    if getattr(model, "kind", None) != "cvae":
        raise ValueError(f"{checkpoint} holds a {model.kind!r} model; `reloc score` scores CVAEs")
    ds = load_dataset(data)
    names = [str(x) for x in ds.meta["name"]]
    g = torch.Generator(device=dev).manual_seed(seed)
    scores, samples, points = [], [], []
    for i in tqdm(range(0, len(ds.images), batch_size), desc="score"):
        feats = model.features(ds.images[i : i + batch_size])
        s, smp, _ = model.epistemic_score(features=feats, n=n, m=m, generator=g, return_samples=True)
        scores.append(s.cpu())
        samples.append(smp.cpu())
        points.append(model.point_estimate(samples=smp).cpu())
    score = torch.cat(scores).numpy()
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_pose_file(out_dir / "predictions.txt", names, torch.cat(points).double().numpy())
    write_pose_file(out_dir / "ground_truth.txt", names, np.asarray(ds.world_from_cam, dtype=np.float64))
    write_uncertainty_file(out_dir / "uncertainty.txt", names, -score)
    tmp = out_dir / "samples.tmp.npz"
    np.savez_compressed(tmp, names=np.array(names), samples=torch.cat(samples).numpy(), epistemic_score=score)
    os.replace(tmp, out_dir / "samples.npz")
    logger.info("scored %d images -> %s", len(names), out_dir)
    return out_dir


def run(args: argparse.Namespace) -> int:
    print(main(args.checkpoint, args.data, args.out, args.n, args.m, args.seed, args.batch_size, args.device))
    return 0
