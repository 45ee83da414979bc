"""``reloc train``: train a CVAE on a synth_scenes dataset directory and write a checkpoint."""

from __future__ import annotations

import argparse
import json

HELP = "train a CVAE on a synth_scenes dataset"


def _kv(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="synth_scenes dataset directory (the mapped trajectory)")
    p.add_argument("--out", default="outputs/model.pt", help="checkpoint path")
    p.add_argument("--preset", default="cpu", help="named preset: paper, cpu, tiny")
    p.add_argument("--iterations", type=int, help="override the preset's iteration count")
    p.add_argument("--seed", type=int, help="training seed")
    p.add_argument("--free-bits", type=float, help="free-bits floor on the KL (nats)")
    p.add_argument("--pretrained", action="store_true", help="ImageNet ResNet-18 weights (needs network once)")
    p.add_argument("--model", nargs="*", metavar="KEY=VALUE", help="ModelConfig overrides, e.g. latent_dim=4")
    p.add_argument("--train", nargs="*", metavar="KEY=VALUE", help="TrainConfig overrides, e.g. mc_samples=32")
    p.add_argument("--device", default="auto", help="auto (cuda if available), cpu, cuda:0, ...")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from reloc.train import TrainRunConfig, main

    model_over = _kv(args.model)
    train_over = _kv(args.train)
    if args.pretrained:
        model_over["pretrained"] = True
    for key, val in (("iterations", args.iterations), ("seed", args.seed), ("free_bits", args.free_bits)):
        if val is not None:
            train_over[key] = val
    path = main(
        TrainRunConfig(
            data=args.data,
            out=args.out,
            preset=args.preset,
            model_overrides=model_over,
            train_overrides=train_over,
            device=args.device,
            progress=not args.no_progress,
        )
    )
    print(path)
    return 0
