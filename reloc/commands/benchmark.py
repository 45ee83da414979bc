"""``reloc benchmark``: the uncertainty benchmark (see :mod:`reloc.benchmark`)."""

from __future__ import annotations

import argparse

from reloc.benchmark import BENCHMARK_PRESETS, BenchmarkConfig, main
from reloc.commands.evaluate import method_options

HELP = "the uncertainty benchmark (CVAE vs baselines on synthetic scenes, across seeds)"


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="the 'quick' preset: one seed, one family, minutes (CI)")
    p.add_argument("--preset", choices=sorted(BENCHMARK_PRESETS), help="a named configuration (default full)")
    p.add_argument("--out", help="output folder (default outputs/benchmark[_quick])")
    p.add_argument("--families", nargs="+")
    p.add_argument("--seeds", nargs="+", type=int)
    p.add_argument("--methods", nargs="+", help="registered method names")
    p.add_argument("--iterations", type=int)
    p.add_argument("--free-bits", type=float)
    p.add_argument("--option", nargs="*", metavar="METHOD.KEY=VALUE", help="method options, e.g. cvae.n=100")
    p.add_argument("--no-numbing", action="store_true", help="skip the numbing sweeps")
    p.add_argument("--no-resume", action="store_true", help="rerun cells that are already written")
    p.add_argument("--progress", action="store_true", help="progress bars")


def config_from_args(args: argparse.Namespace) -> BenchmarkConfig:
    name = "quick" if args.quick else (args.preset or "full")
    base = BenchmarkConfig.named(name)
    over: dict = {}
    if args.out:
        over["out"] = args.out
    for key in ("families", "seeds", "methods"):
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
    over["progress"] = bool(args.progress)
    return base.replace(**over)


def run(args: argparse.Namespace) -> int:
    out = main(config_from_args(args))
    print((out / "tables.md").read_text(encoding="utf-8"))
    print(out / "results.json")
    return 0
