"""``reloc ablation``: the CVAE ablation (see :mod:`reloc.benchmark.ablation`)."""

from __future__ import annotations

import argparse

from reloc.benchmark.ablation import GROUPS, VARIANTS, AblationConfig, main
from reloc.commands.benchmark import add_executor_arguments, executor_from_args

HELP = "the CVAE ablation: one option changed at a time, across seeds"


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = "variants:\n" + "\n".join(f"  {name}" for name in VARIANTS)
    p.add_argument("--variants", nargs="*", help="names or unique substrings (default: the --group's)")
    p.add_argument("--group", choices=sorted(GROUPS), default="all")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--out", default="outputs/ablation")
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--progress", action="store_true")
    add_executor_arguments(p)


def run(args: argparse.Namespace) -> int:
    cfg = AblationConfig(
        out=args.out,
        seeds=tuple(args.seeds),
        variants=tuple(args.variants or ()),
        group=args.group,
        resume=not args.no_resume,
        progress=args.progress,
    )
    out = main(cfg, executor_from_args(args))
    print((out / "ablation.md").read_text(encoding="utf-8"))
    print(out / "ablation.json")
    return 0
