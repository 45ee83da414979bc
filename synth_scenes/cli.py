"""``synth-scenes``: generate datasets, preview them, list families.

    synth-scenes generate --family corridor --split train --frames 200 --size 128 --seed 0 --out DIR
    synth-scenes generate --family corridor --split test --frames 100 --seed 1 --out DIR   # the train set's scene
    synth-scenes generate --family corridor --split ood --ood yaw --levels 0 0.2 0.5 1.0 --out DIR
    synth-scenes generate ... --workers 2                       # local processes
    synth-scenes generate ... --executor ray --shards 8 [--address auto|HOST:PORT] [--connect-timeout 30]
    synth-scenes preview DIR [--out HTML] [--png PNG] [--n 16]
    synth-scenes verify DIR                                     # every file against checksums.sha256
    synth-scenes list
    synth-scenes --version

Building the parser imports nothing of the package but this module, so ``synth-scenes --help`` and
a usage error cost about what ``python -c "import argparse"`` does: the commands import the library
when they run (:func:`_lib`), choices (families, OOD families, lighting presets, executors) are read
from the library when a value is checked or shown, and ``generate``'s defaults -- the options not given
keep :class:`~synth_scenes.generate.GenerateConfig`'s -- when its help is shown.

Every bad input is one line on stderr (``synth-scenes: error: ...``), never a traceback. Exit
codes: 0 success, 1 generation failed (a shard kept failing, an I/O error), 2 bad arguments or
input, 3 rendering unavailable, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM). ``verify``
exits 0 with a one-line summary when every listed file matches, 2 with one line naming the first
missing or damaged file otherwise.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from types import ModuleType

TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any, NoReturn

__all__ = ["main", "build_parser", "parse_param", "version_string"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_GL, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 3, 130, 143


def _lib(module: str) -> ModuleType:
    """``synth_scenes.<module>``, imported now: the one way this module reaches the library (never at its
    top, so that the parser is built without numpy, OpenCV or trimesh). Nothing imports this module but
    ``synth_scenes/__main__.py``, so the deferred import cannot hide an import cycle."""
    return importlib.import_module(f"{__package__ or 'synth_scenes'}.{module}")


class _Choices:
    """argparse ``choices`` computed by ``names()`` when first checked or shown (then kept)."""

    def __init__(self, names: Callable[[], Iterable[str]]) -> None:
        self._names, self._cache = names, None

    def _get(self) -> tuple[str, ...]:
        if self._cache is None:
            self._cache = tuple(self._names())
        return self._cache

    def __contains__(self, value: object) -> bool:
        return value in self._get()

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __getitem__(self, i: int) -> str:
        return self._get()[i]


def _later(
    action: argparse.Action,
    *,
    choices: Callable[[], Iterable[str]] | None = None,
    config: str | None = None,
    text: Callable[[], str] | None = None,
) -> argparse.Action:
    """Give ``action`` (after ``add_argument``, which would list its choices) lazy ``choices``, the
    GenerateConfig field ``config`` whose default its help shows, or help ``text`` made when shown."""
    if choices is not None:
        action.choices = _Choices(choices)
    action.config_field, action.help_text = config, text
    return action


def _config_default(field: str) -> Any:
    import dataclasses  # noqa: PLC0415 - stdlib, only when the help is shown (it pulls in inspect)

    return next(f.default for f in dataclasses.fields(_lib("generate").GenerateConfig) if f.name == field)


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return " ".join(map(_show, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


class _HelpFormatter(argparse.HelpFormatter):
    """Each option's help with its default: GenerateConfig's for ``config_field``, else argparse's."""

    def _get_help_string(self, action: argparse.Action) -> str:
        make = getattr(action, "help_text", None)
        text = make().replace("%", "%%") if make is not None else (action.help or "")
        field = getattr(action, "config_field", None)
        if "default" in text or not action.option_strings or isinstance(action, _NO_DEFAULT):
            return text
        if field is not None:
            shown = _show(_config_default(field))
        elif action.default is None or action.default is argparse.SUPPRESS or action.default == []:
            return text
        else:
            shown = _show(action.default)
        return f"{text} (default: {shown.replace('%', '%%')})"


_NO_DEFAULT = (argparse._StoreTrueAction, argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)


class _UsageError(Exception):
    """An argparse error, reported as one line by :func:`main`."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block), handled by :func:`main`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def version_string() -> str:
    """``synth-scenes <package version> (generator <n>, dataset format <m>)``."""
    import importlib.metadata  # noqa: PLC0415 - stdlib, only for --version (its email parser is slow to load)

    try:
        pkg = importlib.metadata.version("cvae-reloc")
    except importlib.metadata.PackageNotFoundError:
        pkg = "unknown"
    generator, dataset = _lib("generate").GENERATOR_VERSION, _lib("dataset").FORMAT_VERSION
    return f"synth-scenes {pkg} (generator {generator}, dataset format {dataset})"


class _Version(argparse.Action):
    """``--version``: :func:`version_string`, made when asked for (it imports the library)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kwargs: Any) -> None:
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        parser._print_message(version_string() + "\n", sys.stdout)
        parser.exit()


def parse_param(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``1.5``, ``true``, ``[0.5,0.5,0.5]``) or a bare string."""
    import json  # noqa: PLC0415 - stdlib, only once a --param is given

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
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{generate,preview,verify,list}")

    # generate: an option not given keeps GenerateConfig's default (config=...), shown by the help
    g = sub.add_parser(
        "generate",
        help="render a dataset directory (resumes an interrupted run)",
        description=(
            "Render a dataset directory (resumes an interrupted run). --seed seeds only the pose sampling; "
            "the scene comes from --scene-seed, so the train, test and OOD sets of one --scene-seed show one "
            "scene whatever their --seed. Sets made by earlier versions without --scene-seed used --seed as "
            "the scene seed: their manifest.json records it (scene.seed); pass it as --scene-seed to pair a "
            "new set with them."
        ),
    )
    _later(
        g.add_argument("--family", required=True, help="scene family"),
        choices=lambda: sorted(_lib("families").FAMILIES),
    )
    _later(g.add_argument("--split", help="dataset split"), choices=lambda: _lib("generate").SPLITS, config="split")
    _later(
        g.add_argument("--ood", help="OOD family (with --split ood)"), choices=lambda: list(_lib("ood").OOD_FAMILIES)
    )
    g.add_argument("--levels", type=float, nargs="+", help="OOD levels (default: the family's)")
    _later(
        g.add_argument("--frames", type=int, help="frames (per level for --split ood)"),
        config="frames",
        text=lambda: f"frames (per level for --split ood; at most {_lib('generate').MAX_FRAMES})",
    )
    _later(g.add_argument("--size", type=int, nargs="+", metavar="PX", help="SIZE or WIDTH HEIGHT"), config="size")
    _later(g.add_argument("--yfov", type=float, help="vertical field of view (degrees)"), config="yfov")
    _later(g.add_argument("--seed", type=int, help="pose sampling seed (not the scene's: see above)"), config="seed")
    _later(
        g.add_argument(
            "--scene-seed",
            type=int,
            help="scene seed (colours, landmarks): keep the training set's for its test and OOD sets",
        ),
        config="scene_seed",
    )
    g.add_argument(
        "--param",
        type=parse_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scene parameter (repeatable; see `synth-scenes list`)",
    )
    g.add_argument(
        "--landmarks", type=int, default=None, help="number of symmetry-breaking landmarks (default: the family's)"
    )
    _later(
        g.add_argument("--lighting", help="lighting preset"),
        choices=lambda: sorted(_lib("lighting").LIGHTING_PRESETS),
        config="lighting",
    )
    g.add_argument("--depth", action="store_true", help="also write 16-bit depth PNGs (mm)")
    _later(g.add_argument("--workers", type=int, help="render processes (ray: CPUs of a local Ray)"), config="workers")
    _later(
        g.add_argument("--executor", help="who renders the shards"),
        choices=lambda: _lib("shards").EXECUTORS,
        config="executor",
    )
    g.add_argument("--shards", type=int, default=None, help="frame ranges for parallel workers (default: 16 frames)")
    g.add_argument("--address", default=None, help="Ray cluster to join: auto or HOST:PORT (--executor ray)")
    _later(
        g.add_argument(
            "--connect-timeout",
            type=float,
            metavar="SECONDS",
            help="seconds to wait for the --address cluster to answer",
        ),
        config="connect_timeout",
    )
    _later(g.add_argument("--retries", type=int, help="retries of a failed shard"), config="retries")
    g.add_argument("--out", required=True, help="output dataset directory")
    g.add_argument("--overwrite", action="store_true", help="replace an existing, different dataset")
    g.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("preview", help="write an HTML page (figures, tables) and a contact sheet PNG")
    p.add_argument("dir")
    p.add_argument("--out", default=None, help="HTML path (default: DIR/preview.html); a .png path writes only the PNG")
    p.add_argument("--png", default=None, help="contact sheet path (default: DIR/preview.png)")
    p.add_argument("--n", type=int, default=16, help="number of frames on the contact sheet")

    v = sub.add_parser("verify", help="check every file of a dataset against its checksums file")
    v.add_argument("dir")

    sub.add_parser("list", help="list families, parameters, lighting presets and OOD families")
    return parser


def _generate(args: argparse.Namespace) -> int:
    generate = _lib("generate")
    if args.split == "ood" and args.ood is None:
        ood = ",".join(_lib("ood").OOD_FAMILIES)
        raise _UsageError("synth-scenes generate: error: --split ood needs --ood {" + ood + "}")
    if args.split != "ood" and (args.ood is not None or args.levels is not None):
        raise _UsageError("synth-scenes generate: error: --ood/--levels need --split ood")
    if args.size is not None and len(args.size) not in (1, 2):
        raise _UsageError("synth-scenes generate: error: --size takes SIZE or WIDTH HEIGHT")
    params = dict(args.param)
    if args.landmarks is not None:
        params["landmarks"] = args.landmarks
    given = {  # the options not given keep GenerateConfig's defaults
        k: getattr(args, k)
        for k in (
            "split",
            "frames",
            "yfov",
            "seed",
            "scene_seed",
            "lighting",
            "workers",
            "executor",
            "connect_timeout",
            "retries",
        )
        if getattr(args, k) is not None
    }
    if args.size is not None:
        given["size"] = args.size[0] if len(args.size) == 1 else tuple(args.size)
    cfg = generate.GenerateConfig(
        family=args.family,
        params=params,
        ood=args.ood,
        levels=tuple(args.levels) if args.levels else None,
        depth=args.depth,
        shards=args.shards,
        address=args.address,
        out=args.out,
        overwrite=args.overwrite,
        progress=not args.quiet,
        **given,
    )
    print(generate.generate_dataset(cfg))
    return EXIT_OK


def _preview(args: argparse.Namespace) -> int:
    from pathlib import Path  # noqa: PLC0415 - stdlib, not needed to build the parser

    preview = _lib("preview")
    if args.out is not None and Path(args.out).suffix.lower() == ".png":
        if args.png is not None:
            raise _UsageError("synth-scenes preview: error: give --png or a .png --out, not both")
        print(preview.write_contact_sheet(args.dir, args.out, args.n))
        return EXIT_OK
    page, png = preview.write_preview(args.dir, args.out, args.png, args.n)
    print(page)
    print(png)
    return EXIT_OK


def _verify(args: argparse.Namespace) -> int:
    dataset = _lib("dataset")
    check = dataset.verify_dataset(args.dir)
    extra = f"; {len(check.unlisted)} other file(s) not covered, e.g. {check.unlisted[0]}" if check.unlisted else ""
    print(f"{check.root}: {check.files} files intact ({check.size} bytes, {dataset.CHECKSUMS}){extra}")
    return EXIT_OK


def _list() -> int:
    import json  # noqa: PLC0415 - stdlib, only for the listing

    FAMILIES, OOD_FAMILIES = _lib("families").FAMILIES, _lib("ood").OOD_FAMILIES
    make_scene, LIGHTING_PRESETS = _lib("registry").make_scene, _lib("lighting").LIGHTING_PRESETS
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
    import logging  # noqa: PLC0415 - stdlib, not needed by --help, --version or a usage error

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("synth_scenes").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    try:
        if args.command == "generate":
            return _generate(args)
        if args.command == "preview":
            return _preview(args)
        if args.command == "verify":
            return _verify(args)
        return _list()
    except _UsageError as exc:
        print(f"{exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"synth-scenes: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        if isinstance(exc, _raised("generate", "Terminated")):
            print("synth-scenes: terminated (rerun the same command to resume)", file=sys.stderr)
            return EXIT_TERMINATED
        print("synth-scenes: interrupted (rerun the same command to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if isinstance(exc, _raised("gl", "RenderingUnavailable")):
            print(f"synth-scenes: rendering unavailable: {_one_line(exc)}", file=sys.stderr)
            return EXIT_NO_GL
        if isinstance(exc, (_raised("shards", "ShardFailed"), OSError)):
            print(f"synth-scenes: failed: {_one_line(exc)}", file=sys.stderr)
            return EXIT_FAILED
        raise


def _raised(module: str, name: str) -> tuple[type, ...]:
    """The library's exception class ``module.name`` if that module was imported (else none: no
    exception of a module never imported can have been raised), for ``isinstance``."""
    cls = getattr(sys.modules.get(f"{__package__ or 'synth_scenes'}.{module}"), name, None)
    return (cls,) if cls is not None else ()


if __name__ == "__main__":
    sys.exit(main())
