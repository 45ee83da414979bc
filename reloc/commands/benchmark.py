"""``reloc benchmark``: the uncertainty benchmark (see :mod:`reloc.benchmark`), on synthetic scenes or, with
``--dataset KIND --root R --scenes S ...``, on a real dataset (:mod:`reloc.benchmark.real`).

Examples::

    reloc benchmark --quick
    reloc benchmark --backbones random pretrained --out outputs/benchmark     # side by side (docs/benchmark.md)
    reloc benchmark --dataset 7scenes --root /data/7scenes --scenes chess fire --seeds 0 1 2 \\
        --methods cvae bpn rvl hrapr cvae+hrapr --model-preset cpu --max-train-frames 1000
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from reloc.commands._lazy import (
    dataset_kinds,
    field_default,
    given,
    lazy,
    load,
    model_presets,
    numbing_thresholds,
    show,
)
from reloc.commands.evaluate import method_options

HELP = "the uncertainty benchmark (CVAE vs baselines on synthetic scenes or a real dataset, across seeds)"

DEFAULT_PRESET = "full"  # without --quick / --preset
REAL = "reloc.benchmark.real:RealBenchmarkConfig"
RENAMED_PRESET = (
    "reloc benchmark --preset is now --benchmark-preset NAME (a benchmark configuration); the model preset of "
    "real-data runs is --model-preset, as --preset is in reloc train and evaluate"
)  # the real-data defaults (options passed on only when given)

SYNTHETIC_ONLY = (
    "quick",
    "benchmark_preset",
    "families",
    "ood_families",
    "free_bits",
    "no_numbing",
    "backbones",
    "backbone",
    "pretrained",
    "address",
    "connect_timeout",
    "gpus_per_cell",
)
REAL_ONLY = ("root", "scenes", "dataset_option", "model_preset", "samples", "max_train_frames")
REAL_ONLY += ("max_test_frames", "numbing_threshold")


def _preset_names() -> list[str]:
    return sorted(load("reloc.benchmark.config").BENCHMARK_PRESETS)


def _benchmark_default(field: str, real: str | None = None, real_none: str = "none") -> Callable[[], str]:
    """Help text of a default that comes from the benchmark presets: ``DEFAULT_PRESET``'s value, each other
    preset's where it differs, and (``real``: the RealBenchmarkConfig field) the real-data default."""

    def text() -> str:
        config = load("reloc.benchmark.config")
        values = {name: getattr(config.BenchmarkConfig.named(name), field) for name in config.BENCHMARK_PRESETS}
        base = values.pop(DEFAULT_PRESET)
        parts = [show(base)] + [f"--preset {n}: {show(v)}" for n, v in values.items() if v != base]
        if real is not None:
            value = field_default(REAL, real)
            if value != base or len(parts) > 1:
                parts.append(f"with --dataset: {real_none if value is None else show(value)}")
        return "; ".join(parts)

    return text


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="the 'quick' preset: one seed, one family, minutes (CI)")
    lazy(
        p.add_argument("--benchmark-preset", metavar="NAME", help="a named benchmark configuration: %(choices)s"),
        choices=_preset_names,
        default=lambda: DEFAULT_PRESET,
    )
    p.add_argument("--preset", help=argparse.SUPPRESS)  # renamed: refused in one line (RENAMED_PRESET)
    lazy(p.add_argument("--out", help="output folder"), default=_benchmark_default("out", "out"))
    lazy(
        p.add_argument("--families", nargs="+", help="synthetic scene families"), default=_benchmark_default("families")
    )
    lazy(
        p.add_argument(
            "--ood-families",
            nargs="+",
            help="OOD families of every cell (synth_scenes.OOD_FAMILIES: pose, light and image kinds)",
        ),
        default=_benchmark_default("ood_families"),
    )
    lazy(
        p.add_argument("--seeds", nargs="+", type=int, help="training seeds, one cell each"),
        default=_benchmark_default("seeds", "seeds"),
    )
    lazy(
        p.add_argument("--methods", nargs="+", help="registered method names"),
        default=_benchmark_default("methods", "methods"),
    )
    lazy(
        p.add_argument("--iterations", type=int, help="training iterations of every method"),
        default=_benchmark_default("iterations", "iterations"),
    )
    p.add_argument("--free-bits", type=float, help="free-bits floor on the KL (default: the model preset's)")
    p.add_argument("--option", nargs="*", metavar="METHOD.KEY=VALUE", help="method options, e.g. cvae.n=100")
    p.add_argument("--no-numbing", action="store_true", help="skip the numbing sweeps")
    p.add_argument("--no-resume", action="store_true", help="rerun cells that are already written")
    p.add_argument("--progress", action="store_true", help="progress bars")
    lazy(
        p.add_argument(
            "--threads",
            type=int,
            help="intra-op threads of each cell, wherever it runs (a cell's numbers depend on it)",
        ),
        default=_benchmark_default("threads", "threads"),
    )
    add_executor_arguments(p)
    lazy(
        p.add_argument("--image-size", type=int, help="render / model input size in px"),
        default=_benchmark_default("image_size", "image_size", real_none="the --model-preset's"),
    )
    p.add_argument("--backbone", help="frozen backbone of every method (default: the preset's)")
    p.add_argument("--pretrained", action="store_true", help="ImageNet weights for --backbone")
    lazy(
        p.add_argument(
            "--backbones",
            nargs="+",
            metavar="LABEL",
            help="run once per backbone and compare side by side: %(choices)s",
        ),
        choices=lambda: list(load("reloc.benchmark.compare").BACKBONE_VARIANTS),
    )
    g = p.add_argument_group("real-data mode (instead of the synthetic families; docs/datasets.md)")
    lazy(g.add_argument("--dataset", metavar="KIND", help="%(choices)s"), choices=dataset_kinds)
    g.add_argument("--root", metavar="R", help="dataset root folder")
    g.add_argument("--scenes", nargs="+", metavar="S", help="scene folders under --root, one cell per scene and seed")
    g.add_argument("--dataset-option", nargs="*", metavar="KEY=VALUE", help="loader options (see reloc train -h)")
    lazy(g.add_argument("--train-split", help="split to train on"), default=REAL)
    lazy(g.add_argument("--test-split", help="split to evaluate on"), default=REAL)
    lazy(
        g.add_argument("--model-preset", help="model/training preset"),
        default=REAL,
        field="preset",
        known=model_presets,
    )
    lazy(g.add_argument("--samples", type=int, help="pose samples per image"), default=REAL)
    g.add_argument("--max-train-frames", type=int, help="evenly spaced subset of the train split")
    g.add_argument("--max-test-frames", type=int, help="evenly spaced subset of the test split")
    lazy(
        g.add_argument(
            "--numbing-threshold", type=float, metavar="M", help="numbing analysis: translation error < M metres"
        ),
        default=lambda: f"the dataset's: {numbing_thresholds()}",
    )


def _executor_default(parameter: str) -> Any:
    """The default of ``make_executor``'s ``parameter`` (what an option not given leaves it at)."""
    import inspect  # noqa: PLC0415 - stdlib, only when help is shown

    return inspect.signature(load("reloc.benchmark.executors").make_executor).parameters[parameter].default


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("where the cells run (docs/scaling.md)")
    lazy(
        g.add_argument("--executor", metavar="NAME", help="%(choices)s; ray: one task per cell"),
        choices=lambda: load("reloc.benchmark.executors").EXECUTORS,
        default=lambda: show(_executor_default("name")),
    )
    g.add_argument("--address", help="Ray cluster: auto or HOST:PORT (default: start a local Ray instance)")
    lazy(
        g.add_argument(
            "--connect-timeout",
            type=float,
            metavar="SECONDS",
            help="Ray: seconds to wait for the --address cluster to answer",
        ),
        default=lambda: show(load("synth_scenes.shards").DEFAULT_CONNECT_TIMEOUT),
    )
    lazy(
        g.add_argument("--retries", type=int, help="Ray: retries of a cell whose worker died"),
        default=lambda: show(_executor_default("retries")),
    )
    g.add_argument("--gpus-per-cell", type=float, help="Ray: GPUs each cell asks for (default 0)")


def executor_from_args(args: argparse.Namespace):
    return load("reloc.benchmark.executors").make_executor(
        **({"name": args.executor} if args.executor is not None else {}),
        address=args.address,
        gpus_per_cell=args.gpus_per_cell,
        connect_timeout=args.connect_timeout,
        **given(args, "retries"),
    )


def config_from_args(args: argparse.Namespace):
    """The synthetic benchmark's :class:`~reloc.benchmark.config.BenchmarkConfig` of the arguments."""
    name = "quick" if args.quick else (args.benchmark_preset or DEFAULT_PRESET)
    base = load("reloc.benchmark.config").BenchmarkConfig.named(name)
    over: dict = {}
    if args.out:
        over["out"] = args.out
    for key in ("families", "ood_families", "seeds", "methods"):
        if getattr(args, key):
            over[key] = tuple(getattr(args, key))
    if args.iterations is not None:
        over["iterations"] = args.iterations
    if args.free_bits is not None:
        over["free_bits"] = args.free_bits
    if args.option:
        opts = {k: dict(v) for k, v in base.method_options.items()}
        for method, values in method_options(args.option).items():
            opts.setdefault(method, {}).update(values)
        over["method_options"] = opts
    if args.no_numbing:
        over["numbing"] = False
    if args.no_resume:
        over["resume"] = False
    if args.image_size is not None:
        over["image_size"] = args.image_size
    if args.backbone is not None:
        over["backbone"] = args.backbone
    if args.pretrained:
        over["pretrained"] = True
    over["progress"] = bool(args.progress)
    if args.threads is not None:
        over["threads"] = args.threads
    return base.replace(**over)


def real_config_from_args(args: argparse.Namespace):
    """The real-data benchmark's configuration from ``--dataset ...``; synthetic-only flags are refused."""
    given_flags = [f"--{k.replace('_', '-')}" for k in SYNTHETIC_ONLY if getattr(args, k)]
    if given_flags:
        raise ValueError(f"{', '.join(given_flags)}: only for the synthetic benchmark, not with --dataset")
    if not args.root or not args.scenes:
        raise ValueError(f"--dataset {args.dataset} needs --root R and --scenes S [S ...]")
    real = load("reloc.benchmark.real")
    over: dict = {
        "kind": args.dataset,
        "root": args.root,
        "scenes": tuple(args.scenes),
        "dataset_options": load("reloc.config").parse_key_values(args.dataset_option, "--dataset-option"),
        "resume": not args.no_resume,
        "progress": bool(args.progress),
        **given(args, "train_split", "test_split"),
    }
    if args.out:
        over["out"] = args.out
    for key in ("seeds", "methods"):
        if getattr(args, key):
            over[key] = tuple(getattr(args, key))
    if args.model_preset:
        over["preset"] = args.model_preset
    if args.numbing_threshold is not None:
        over["numbing_threshold_m"] = args.numbing_threshold
    for key in ("iterations", "image_size", "samples", "max_train_frames", "max_test_frames", "threads"):
        if getattr(args, key) is not None:
            over[key] = getattr(args, key)
    if args.option:
        opts = {k: dict(v) for k, v in real.real_method_options().items()}
        for method, values in method_options(args.option).items():
            opts.setdefault(method, {}).update(values)
        over["method_options"] = opts
    return real.RealBenchmarkConfig(**over)


def run(args: argparse.Namespace) -> int:
    if args.preset is not None:
        raise ValueError(RENAMED_PRESET)
    if args.dataset:
        out = load("reloc.benchmark.real").main(real_config_from_args(args))
        print((out / "tables.md").read_text(encoding="utf-8"))
        print(out / "results.json")
        return 0
    given_flags = [f"--{k.replace('_', '-')}" for k in REAL_ONLY if getattr(args, k) not in (None, [], False)]
    if given_flags:
        raise ValueError(f"{', '.join(given_flags)}: only with --dataset KIND (the real-data benchmark)")
    cfg = config_from_args(args)
    if args.backbones:
        if args.backbone or args.pretrained:
            raise ValueError("--backbones runs its own backbones: leave out --backbone/--pretrained")
        compare_backbones = load("reloc.benchmark.compare").compare_backbones
        out = compare_backbones(cfg, args.backbones, executor=executor_from_args(args))
        print((out / "comparison.md").read_text(encoding="utf-8"))
        print(out / "comparison.json")
        return 0
    out = load("reloc.benchmark").main(cfg, executor_from_args(args))
    print((out / "tables.md").read_text(encoding="utf-8"))
    print(out / "results.json")
    return 0
