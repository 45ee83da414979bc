"""``reloc score``: pose samples, point estimates and uncertainties of a dataset with a checkpoint.

Examples::

    reloc score --checkpoint outputs/corridor.pt --data data/corridor/test --out outputs/score
    reloc score --checkpoint outputs/chess.pt --dataset 7scenes --root /data/7scenes --scene chess \\
        --split test --out outputs/score_chess
"""

from __future__ import annotations

import argparse

from reloc.datasets.spec import add_dataset_arguments, spec_from_args
from reloc.stages.score import ScoreConfig, main

HELP = "sample poses and uncertainties for a dataset with a trained checkpoint"


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", help="synth_scenes dataset directory")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--n", type=int, default=100, help="CVAE: pose samples per image (N)")
    p.add_argument("--m", type=int, default=100, help="CVAE: importance samples per pose (M)")
    p.add_argument("--samples", type=int, help="pose samples per image (default: N)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--device", default="auto")
    p.add_argument("--no-progress", action="store_true")
    add_dataset_arguments(p)
    p.add_argument("--split", default="test", help="--dataset split to score (default test)")


def run(args: argparse.Namespace) -> int:
    cfg = ScoreConfig(
        checkpoint=args.checkpoint,
        data=args.data,
        dataset=spec_from_args(args, args.split),
        out=args.out,
        n=args.n,
        m=args.m,
        samples=args.samples,
        seed=args.seed,
        batch_size=args.batch_size,
        device=args.device,
        progress=not args.no_progress,
    )
    print(main(cfg))
    return 0
