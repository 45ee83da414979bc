"""``reloc train``: train a registered method (default: the CVAE) on a synth_scenes folder or a dataset split.

Examples::

    reloc train --data data/corridor/train --preset cpu --out outputs/corridor.pt
    reloc train --data data/corridor/train --preset cpu --out outputs/corridor.pt --overwrite   # replace it
    reloc train --dataset 7scenes --root /data/7scenes --scene chess --preset cpu --out outputs/chess.pt
    reloc train --dataset cambridge --root /data/vapor_export --scene blue_chairs \\
        --dataset-option quaternion=world_from_cam --out outputs/blue_chairs.pt
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from reloc.commands._lazy import add_dataset_arguments, given, lazy, load, model_presets, show

HELP = "train a CVAE (or another registered method) on a synth_scenes folder or a real dataset"

CONFIG = "reloc.stages.train:TrainStageConfig"  # the defaults of the options passed on only when given


def _preset_values(field: str) -> Callable[[], str]:
    """Help text of an option that overrides TrainConfig ``field``: every preset's value, read from the presets."""

    def text() -> str:
        presets = load("reloc.config").PRESETS
        values = ", ".join(f"{name} {show(getattr(p.train, field))}" for name, p in presets.items())
        return f"the --preset's: {values}"

    return text


def _trainable_methods() -> list[str]:
    """Registered methods with a model of their own (combinations train their components instead)."""
    return [n for n, c in load("reloc.methods").METHODS.items() if not c.components]


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.epilog = "Give --data DIR or --dataset KIND --root R --scene S [--split train]; see docs/datasets.md."
    p.add_argument("--data", help="synth_scenes dataset directory (the mapped trajectory)")
    lazy(p.add_argument("--out", help="checkpoint path (.pt); an existing one needs --overwrite"), default=CONFIG)
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint and its history")
    lazy(
        p.add_argument("--method", metavar="NAME", help="registered method to train: %(choices)s"),
        choices=_trainable_methods,
        default=CONFIG,
    )
    lazy(p.add_argument("--preset", help="named model/training preset"), default=CONFIG, known=model_presets)
    lazy(p.add_argument("--iterations", type=int, help="training iterations"), default=_preset_values("iterations"))
    lazy(p.add_argument("--seed", type=int, help="training seed"), default=_preset_values("seed"))
    lazy(
        p.add_argument("--free-bits", type=float, help="free-bits floor on the KL (nats)"),
        default=_preset_values("free_bits"),
    )
    p.add_argument("--pretrained", action="store_true", help="ImageNet weights for the backbone")
    p.add_argument("--model", nargs="*", metavar="KEY=VALUE", help="ModelConfig overrides, e.g. latent_dim=4")
    p.add_argument("--train", nargs="*", metavar="KEY=VALUE", help="TrainConfig overrides, e.g. mc_samples=32")
    p.add_argument("--option", nargs="*", metavar="KEY=VALUE", help="method options, e.g. passes=50 (bpn)")
    lazy(p.add_argument("--device", help="auto (cuda if available), cpu, cuda:0, ..."), default=CONFIG)
    p.add_argument("--no-progress", action="store_true")
    add_dataset_arguments(p)
    p.add_argument("--split", default="train", help="--dataset split to train on")


def run(args: argparse.Namespace) -> int:
    parse_key_values = load("reloc.config").parse_key_values
    spec_from_args = load("reloc.datasets.spec").spec_from_args
    stage = load("reloc.stages.train")
    model_over = parse_key_values(args.model, "--model")
    train_over = parse_key_values(args.train, "--train")
    if args.pretrained:
        model_over["pretrained"] = True
    for key, val in (("iterations", args.iterations), ("seed", args.seed), ("free_bits", args.free_bits)):
        if val is not None:
            train_over[key] = val
    dataset = spec_from_args(args, args.split)
    cfg = stage.TrainStageConfig(
        data=args.data,
        dataset=dataset,
        model_overrides=model_over,
        train_overrides=train_over,
        method_options=parse_key_values(args.option, "--option"),
        progress=not args.no_progress,
        overwrite=args.overwrite,
        **given(args, "out", "method", "preset", "device"),
    )
    print(stage.main(cfg))
    return 0
