"""``reloc evaluate``: train (or load) uncertainty methods and evaluate them on synth_scenes or real datasets.

Examples::

    # train the four methods on the mapped trajectory, evaluate on a test and an OOD set
    reloc evaluate --train data/corridor/train --data data/corridor/test --data data/corridor/yaw \\
        --methods cvae bpn rvl hrapr --preset cpu --out outputs/eval --n 32 --m 32

    # reuse checkpoints (DIR/<method>.pt); with --train, missing ones are trained and written there
    reloc evaluate --checkpoints outputs/ckpt --data data/corridor/test --out outputs/eval

    # a real dataset: train on its train split, evaluate on its test split
    reloc evaluate --dataset 7scenes --root /data/7scenes --scene chess --methods cvae hrapr \\
        --preset cpu --numbing-threshold 0.5 --out outputs/eval_chess
"""

from __future__ import annotations

import argparse
from typing import Any

from reloc.commands._lazy import add_dataset_arguments, given, lazy, load, method_names, model_presets

HELP = "evaluate trained methods on datasets (the paper's protocol, per OOD axis on synthetic data)"

CONFIG = "reloc.stages.evaluate:EvaluateConfig"  # the defaults of the options passed on only when given


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.epilog = (
        "Each --data directory is one scene; a frame is OOD when its OOD family says its level is not in\n"
        "distribution (light at scale 1 and offsets at level 0 are in distribution).\n"
        "Checkpoints are DIR/<method>.pt; with --train, missing ones are trained and written there\n"
        "(default DIR: OUT/checkpoints).\n"
        "With --dataset KIND --root R --scene S, the methods are trained on --train-split (default train)\n"
        "and evaluated on each --split (default test); real datasets have no OOD labels (docs/datasets.md)."
    )
    parser.add_argument(
        "--data",
        action="append",
        metavar="TEST_DIR",
        help="synth_scenes test/OOD dataset (repeat for several scenes)",
    )
    lazy(
        parser.add_argument("--methods", nargs="+", metavar="NAME", help="registered methods"),
        default=CONFIG,
        known=method_names,
    )
    parser.add_argument("--checkpoints", metavar="DIR", help="folder of <method>.pt checkpoints")
    parser.add_argument("--train", metavar="TRAIN_DIR", help="training dataset for methods without a checkpoint")
    lazy(parser.add_argument("--preset", help="model/training preset"), default=CONFIG, known=model_presets)
    parser.add_argument("--iterations", type=int, help="override the preset's training iterations")
    parser.add_argument("--retrain", action="store_true", help="train even where a checkpoint exists")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output folder")
    lazy(
        parser.add_argument("--samples", type=int, help="pose samples per image: CVAE samples, BPN/RVL passes"),
        default=CONFIG,
    )
    for flag, what in (("--n", "generated poses N"), ("--m", "importance samples M")):
        lazy(
            parser.add_argument(flag, type=int, help=f"the score's {what}, in every method that takes it"),
            default=CONFIG,
            known=lambda key=flag[2:]: _methods_taking(key),
        )
    parser.add_argument(
        "--option",
        nargs="*",
        metavar="METHOD.KEY=VALUE",
        help="method options, e.g. rvl.passes=20 bpn.uncertainty=variance hrapr.radius=0.3",
    )
    parser.add_argument(
        "--numbing-threshold",
        type=float,
        metavar="M",
        dest="numbing_threshold_m",
        help="also report correlations on images with translation error < M metres",
    )
    parser.add_argument("--pooled", action="store_true", help="also evaluate all --data together (scene 'pooled')")
    lazy(parser.add_argument("--seed", type=int, help="seed of the prediction generators"), default=CONFIG)
    lazy(parser.add_argument("--device", help="auto (cuda if available), cpu, cuda:0, ..."), default=CONFIG)
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true")
    add_dataset_arguments(parser)
    parser.add_argument(
        "--split", action="append", metavar="SPLIT", help="--dataset split to evaluate (repeatable; default test)"
    )
    parser.add_argument("--train-split", default="train", metavar="SPLIT", help="--dataset split to train on")


def _methods_taking(count: str) -> list[str]:
    """The registered methods whose ``sample_count_options`` list ``count`` (``"n"`` or ``"m"``)."""
    registry = load("reloc.registry")
    return [n for n in registry.method_names() if count in registry.get_method(n).sample_count_options]


def method_options(items: list[str] | None) -> dict[str, dict[str, Any]]:
    """``["rvl.passes=20"]`` -> ``{"rvl": {"passes": 20}}`` (one-line errors for malformed items)."""
    out: dict[str, dict[str, Any]] = {}
    for key, value in load("reloc.config").parse_key_values(items, "--option").items():
        method, dot, option = key.partition(".")
        if not dot or not method or not option:
            raise ValueError(f"--option: expected METHOD.KEY=VALUE, got {key!r}")
        out.setdefault(method, {})[option] = value
    return out


def run(args: argparse.Namespace) -> int:
    stage = load("reloc.stages.evaluate")
    spec = load("reloc.datasets.spec").spec_from_args(args, "test")
    if spec is None and args.split:
        raise ValueError("--split needs --dataset KIND --root R (with --data, each folder is one split)")
    datasets = tuple(spec.with_split(s) for s in (args.split or ["test"])) if spec else ()
    cfg = stage.EvaluateConfig(
        data=tuple(args.data or ()),
        datasets=datasets,
        train_dataset=spec.with_split(args.train_split) if spec else None,
        out=args.out,
        checkpoints=args.checkpoints,
        train=args.train,
        iterations=args.iterations,
        method_options=method_options(args.option),
        numbing_threshold_m=args.numbing_threshold_m,
        pooled=args.pooled,
        retrain=args.retrain,
        figures=not args.no_figures,
        progress=not args.no_progress,
        **({"methods": tuple(args.methods)} if args.methods else {}),
        **given(args, "preset", "samples", "n", "m", "seed", "device"),
    )
    out = stage.main(cfg)
    print((out / "table.md").read_text(encoding="utf-8"), end="")
    print(out / "metrics.json")
    return 0
