"""``synth-scenes``: generate datasets, preview them, list families.

    synth-scenes generate --family corridor --split train --frames 200 --size 128 --seed 0 --out DIR
    synth-scenes generate --family corridor --split ood --ood yaw --levels 0 0.2 0.5 1.0 --out DIR
    synth-scenes generate ... --workers 2                       # local processes
    synth-scenes generate ... --executor ray --shards 8 [--address auto|HOST:PORT]
    synth-scenes preview DIR [--out HTML] [--png PNG] [--n 16]
    synth-scenes list
    synth-scenes --version

Every bad input is one line on stderr (``synth-scenes: error: ...``), never a traceback. Exit
codes: 0 success, 1 generation failed (a shard kept failing, an I/O error), 2 bad arguments or
input, 3 rendering unavailable, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from .dataset import FORMAT_VERSION
from .families import FAMILIES
from .generate import GENERATOR_VERSION, MAX_FRAMES, SPLITS, GenerateConfig, Terminated, generate_dataset
from .gl import RenderingUnavailable
from .lighting import LIGHTING_PRESETS
from .ood import OOD_FAMILIES
from .preview import write_contact_sheet, write_preview
from .registry import make_scene
from .shards import EXECUTORS, ShardFailed

__all__ = ["main", "build_parser", "parse_param", "version_string"]

logger = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_GL, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 3, 130, 143


class _UsageError(Exception):
    """An argparse error, reported as one line by :func:`main`."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block), handled by :func:`main`."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def version_string() -> str:
    """``synth-scenes <package version> (generator <n>, dataset format <m>)``."""
    try:
        pkg = importlib.metadata.version("cvae-reloc")
    except importlib.metadata.PackageNotFoundError:
        pkg = "unknown"
    return f"synth-scenes {pkg} (generator {GENERATOR_VERSION}, dataset format {FORMAT_VERSION})"


def parse_param(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``1.5``, ``true``, ``[0.5,0.5,0.5]``) or a bare string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key.strip(), value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="synth-scenes", description="Procedural ambiguous scenes for relocalisation.")
    parser.add_argument("--version", action="version", version=version_string())
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{generate,preview,list}")

    g = sub.add_parser("generate", help="render a dataset directory (resumes an interrupted run)")
    g.add_argument("--family", required=True, choices=sorted(FAMILIES))
    g.add_argument("--split", default="train", choices=SPLITS)
    g.add_argument("--ood", choices=list(OOD_FAMILIES), help="OOD family (with --split ood)")
    g.add_argument("--levels", type=float, nargs="+", help="OOD levels (default: the family's)")
    g.add_argument("--frames", type=int, default=200, help=f"frames (per level for --split ood; at most {MAX_FRAMES})")
    g.add_argument("--size", type=int, nargs="+", default=[128], metavar="PX", help="SIZE or WIDTH HEIGHT")
    g.add_argument("--yfov", type=float, default=70.0, help="vertical field of view (degrees)")
    g.add_argument("--seed", type=int, default=0, help="pose sampling seed (and scene seed unless --scene-seed)")
    g.add_argument("--scene-seed", type=int, default=None)
    g.add_argument(
        "--param",
        type=parse_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scene parameter (repeatable; see `synth-scenes list`)",
    )
    g.add_argument("--landmarks", type=int, default=None, help="number of symmetry-breaking landmarks")
    g.add_argument("--lighting", default="default", choices=sorted(LIGHTING_PRESETS))
    g.add_argument("--depth", action="store_true", help="also write 16-bit depth PNGs (mm)")
    g.add_argument("--workers", type=int, default=1, help="render processes (ray: CPUs of a local Ray)")
    g.add_argument("--executor", default="local", choices=EXECUTORS, help="who renders the shards")
    g.add_argument("--shards", type=int, default=None, help="frame ranges for parallel workers (default: 16 frames)")
    g.add_argument("--address", default=None, help="Ray cluster to join: auto or HOST:PORT (--executor ray)")
    g.add_argument("--retries", type=int, default=2, help="retries of a failed shard")
    g.add_argument("--out", required=True, help="output dataset directory")
    g.add_argument("--overwrite", action="store_true", help="replace an existing, different dataset")
    g.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("preview", help="write an HTML page (figures, tables) and a contact sheet PNG")
    p.add_argument("dir")
    p.add_argument("--out", default=None, help="HTML path (default: DIR/preview.html); a .png path writes only the PNG")
    p.add_argument("--png", default=None, help="contact sheet path (default: DIR/preview.png)")
    p.add_argument("--n", type=int, default=16, help="number of frames on the contact sheet")

    sub.add_parser("list", help="list families, parameters, lighting presets and OOD families")
    return parser


def _generate(args: argparse.Namespace) -> int:
    if args.split == "ood" and args.ood is None:
        raise _UsageError("synth-scenes generate: error: --split ood needs --ood {" + ",".join(OOD_FAMILIES) + "}")
    if args.split != "ood" and (args.ood is not None or args.levels is not None):
        raise _UsageError("synth-scenes generate: error: --ood/--levels need --split ood")
    if len(args.size) not in (1, 2):
        raise _UsageError("synth-scenes generate: error: --size takes SIZE or WIDTH HEIGHT")
    params = dict(args.param)
    if args.landmarks is not None:
        params["landmarks"] = args.landmarks
    cfg = GenerateConfig(
        family=args.family,
        params=params,
        split=args.split,
        ood=args.ood,
        levels=tuple(args.levels) if args.levels else None,
        frames=args.frames,
        size=args.size[0] if len(args.size) == 1 else tuple(args.size),
        yfov=args.yfov,
        seed=args.seed,
        scene_seed=args.scene_seed,
        lighting=args.lighting,
        depth=args.depth,
        workers=args.workers,
        executor=args.executor,
        shards=args.shards,
        address=args.address,
        retries=args.retries,
        out=args.out,
        overwrite=args.overwrite,
        progress=not args.quiet,
    )
    print(generate_dataset(cfg))
    return EXIT_OK


def _preview(args: argparse.Namespace) -> int:
    if args.out is not None and Path(args.out).suffix.lower() == ".png":
        if args.png is not None:
            raise _UsageError("synth-scenes preview: error: give --png or a .png --out, not both")
        print(write_contact_sheet(args.dir, args.out, args.n))
        return EXIT_OK
    page, png = write_preview(args.dir, args.out, args.png, args.n)
    print(page)
    print(png)
    return EXIT_OK


def _list() -> int:
    for name, cls in FAMILIES.items():
        doc = (sys.modules[cls.__module__].__doc__ or "").strip().splitlines()[0]
        print(f"{name}: {doc.replace(f'``{name}``: ', '')}")
        print(f"  symmetry: {cls.symmetry_description}")
        for pname, ptype, default, pdoc in cls.Params.describe():
            print(f"  --param {pname}={json.dumps(default)}  ({ptype}) {pdoc}")
        if cls.Params.PRESETS:
            print(f"  param presets: {', '.join(sorted(cls.Params.PRESETS))}")
        scene = make_scene(name)
        for ood in OOD_FAMILIES:
            print(f"  ood {ood}: default levels {list(scene.default_levels(ood))}")
    print("OOD families:")
    for fam in OOD_FAMILIES.values():
        print(
            f"  {fam.name} ({fam.kind}; level in {fam.unit}, in distribution at {fam.in_distribution_level:g}; "
            f"distance in {fam.distance_unit}): {fam.description}"
        )
    print("lighting presets: " + ", ".join(LIGHTING_PRESETS))
    return EXIT_OK


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).splitlines()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (see the module docstring)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"{exc}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("synth_scenes").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    try:
        if args.command == "generate":
            return _generate(args)
        if args.command == "preview":
            return _preview(args)
        return _list()
    except _UsageError as exc:
        print(f"{exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"synth-scenes: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except RenderingUnavailable as exc:
        print(f"synth-scenes: rendering unavailable: {_one_line(exc)}", file=sys.stderr)
        return EXIT_NO_GL
    except (ShardFailed, OSError) as exc:
        print(f"synth-scenes: failed: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        print("synth-scenes: terminated (rerun the same command to resume)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("synth-scenes: interrupted (rerun the same command to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
