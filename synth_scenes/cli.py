"""``synth-scenes``: generate datasets, preview them, list families.

    synth-scenes generate --family corridor --split train --frames 200 --size 128 --seed 0 --out DIR
    synth-scenes generate --family corridor --split ood --ood yaw --levels 0 0.2 0.5 1.0 --out DIR
    synth-scenes preview DIR [--out PNG] [--n 16]
    synth-scenes list

Exit codes: 0 success, 2 bad arguments, 3 rendering unavailable, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

from .generate import SPLITS, GenerateConfig, generate_dataset
from .gl import RenderingUnavailable
from .lighting import LIGHTING_PRESETS
from .scene import OOD_FAMILIES

__all__ = ["main", "build_parser", "parse_param"]

logger = logging.getLogger(__name__)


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
    from .registry import FAMILIES  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog="synth-scenes", description="Procedural ambiguous scenes for relocalisation.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="render a dataset directory")
    g.add_argument("--family", required=True, choices=sorted(FAMILIES))
    g.add_argument("--split", default="train", choices=SPLITS)
    g.add_argument("--ood", choices=OOD_FAMILIES, help="OOD family (with --split ood)")
    g.add_argument("--levels", type=float, nargs="+", help="OOD levels (default: the family's)")
    g.add_argument("--frames", type=int, default=200, help="frames (per level for --split ood)")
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
    g.add_argument("--workers", type=int, default=1, help="render processes")
    g.add_argument("--out", required=True, help="output dataset directory")
    g.add_argument("--overwrite", action="store_true", help="replace an existing, different dataset")
    g.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("preview", help="write a contact sheet PNG of a dataset")
    p.add_argument("dir")
    p.add_argument("--out", default=None, help="PNG path (default: DIR/preview.png)")
    p.add_argument("--n", type=int, default=16, help="number of frames")

    sub.add_parser("list", help="list families, parameters, lighting presets and OOD levels")
    return parser


def _generate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.split == "ood" and args.ood is None:
        parser.error("--split ood needs --ood {" + ",".join(OOD_FAMILIES) + "}")
    if args.split != "ood" and (args.ood is not None or args.levels is not None):
        parser.error("--ood/--levels need --split ood")
    if len(args.size) not in (1, 2):
        parser.error("--size takes SIZE or WIDTH HEIGHT")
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
        out=args.out,
        overwrite=args.overwrite,
        progress=not args.quiet,
    )
    out = generate_dataset(cfg)
    print(out)
    return 0


def _preview(args: argparse.Namespace) -> int:
    from .preview import write_contact_sheet  # noqa: PLC0415

    print(write_contact_sheet(args.dir, args.out, args.n))
    return 0


def _list() -> int:
    from .registry import FAMILIES, make_scene  # noqa: PLC0415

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
    print("lighting presets: " + ", ".join(LIGHTING_PRESETS))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (argparse errors: 2)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed usage and the message
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("synth_scenes").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    try:
        if args.command == "generate":
            return _generate(args, parser)
        if args.command == "preview":
            return _preview(args)
        return _list()
    except SystemExit as exc:  # parser.error inside a command
        return int(exc.code or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"synth-scenes: error: {exc}", file=sys.stderr)
        return 2
    except RenderingUnavailable as exc:
        print(f"synth-scenes: rendering unavailable: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("synth-scenes: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
