"""The ``reloc`` command line: thin argparse front-ends over the stages' ``main(cfg) -> Path``.

Each subcommand lives in ``reloc/commands/<name>.py`` with ``HELP`` (one line), ``configure_parser``
and ``run(args) -> int``. A bad input ends in one line on stderr naming the problem, exit status 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from types import ModuleType

from reloc.checkpoint import CheckpointError
from reloc.commands import ablation, benchmark, evaluate, evaluate_predictions, score, train
from reloc.version import __version__
from synth_scenes import RenderingUnavailable

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS: dict[str, ModuleType] = {
    "train": train,
    "score": score,
    "evaluate": evaluate,
    "evaluate-predictions": evaluate_predictions,
    "benchmark": benchmark,
    "ablation": ablation,
}

_USER_ERRORS = (
    ValueError,
    FileNotFoundError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
    CheckpointError,
    RenderingUnavailable,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="reloc", description="CVAE pose regression and epistemic uncertainty")
    parser.add_argument("--version", action="version", version=f"cvae-reloc {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.configure_parser(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except _USER_ERRORS as e:
        message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"reloc {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"reloc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
