"""Register ``CVAEReloc-v0`` without the top-level name ``envs`` (robust to a foreign ``envs``).

The Gymnasium environment lives in this distribution's top-level ``envs/`` directory. Another
package of that name can take it over: PyPI's ``envs`` installs a top-level ``envs/`` and, installed
after cvae-reloc, overwrites ``envs/__init__.py``; thousands of projects have their own root
``envs/``, which shadows ours when Python runs from their directory. Either way ``import envs`` then
registers nothing and ``gym.make("CVAEReloc-v0")`` fails with ``NameNotFound``.

:func:`register_envs` does not use the name ``envs``: it locates this distribution's ``envs/``
directory (next to ``reloc/``, else from the distribution's installed files), loads it under the
private module name ``_cvae_reloc_envs`` (without running its ``__init__.py``) and registers
``CVAEReloc-v0`` with entry points in this module. It also diagnoses what ``import envs`` resolves
to, and warns (:class:`EnvsNameClash`) with the cause and the fix when that is not ours::

    from reloc.envs_registration import register_envs
    register_envs()
    env = gym.make("CVAEReloc-v0")
    # or, from a fresh interpreter (importing this module registers):
    env = gym.make("reloc.envs_registration:CVAEReloc-v0")

``reloc`` never imports ``envs``: until an env is made this module imports the standard library and,
through the private package's ``registration`` module, Gymnasium's registry.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.metadata
import importlib.util
import sys
import types
import warnings
from pathlib import Path
from typing import Any

__all__ = [
    "register_envs",
    "locate_envs_dir",
    "load_envs_package",
    "diagnose_envs_name",
    "EnvsNameClash",
    "EnvsNotFound",
    "PRIVATE_PACKAGE",
    "DISTRIBUTION",
]

PRIVATE_PACKAGE = "_cvae_reloc_envs"
DISTRIBUTION = "cvae-reloc"
_MARKER = f'DISTRIBUTION = "{DISTRIBUTION}"'  # a line of envs/registration.py
_OUR_INIT_MARKER = "register_cvae_reloc("  # what our envs/__init__.py calls
_FIX_OVERWRITTEN = (
    f"pip uninstall envs && pip install --force-reinstall --no-deps {DISTRIBUTION} "
    "(the PyPI package 'envs' and cvae-reloc both install a top-level envs/)"
)
_FIX_SHADOWED = (
    "rename or move that envs/ (or run from another directory); or keep calling "
    "reloc.envs_registration.register_envs() / gym.make('reloc.envs_registration:CVAEReloc-v0'), "
    "which do not need the name envs"
)


class EnvsNameClash(UserWarning):
    """``import envs`` does not give cvae-reloc's environments (another package owns the name)."""


class EnvsNotFound(RuntimeError):
    """This distribution's ``envs/`` directory cannot be found (a broken install)."""


def _is_ours(directory: Path) -> bool:
    reg = directory / "registration.py"
    try:
        return (directory / "cvae_reloc.py").is_file() and _MARKER in reg.read_text(encoding="utf-8")
    except OSError:
        return False


def locate_envs_dir() -> Path:
    """This distribution's ``envs/`` directory: beside ``reloc/`` (source tree, wheel or editable
    install), else from the installed files of the ``cvae-reloc`` distribution. ``EnvsNotFound`` if neither."""
    beside = Path(__file__).resolve().parent.parent / "envs"
    if _is_ours(beside):
        return beside
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
        for f in dist.files or ():
            if f.as_posix() == "envs/registration.py":
                candidate = Path(str(dist.locate_file(f))).resolve().parent
                if _is_ours(candidate):
                    return candidate
    except importlib.metadata.PackageNotFoundError:
        pass
    raise EnvsNotFound(
        f"cannot find cvae-reloc's envs/ directory (looked beside {beside.parent} and in the installed files of "
        f"{DISTRIBUTION}); reinstall: pip install --force-reinstall --no-deps {DISTRIBUTION}"
    )


def load_envs_package(directory: Path | None = None) -> types.ModuleType:
    """``envs/`` loaded as the package ``_cvae_reloc_envs`` (its ``__init__.py`` is not run). -> the package."""
    pkg = sys.modules.get(PRIVATE_PACKAGE)
    if pkg is not None:
        return pkg
    directory = Path(directory) if directory is not None else locate_envs_dir()
    spec = importlib.machinery.ModuleSpec(PRIVATE_PACKAGE, None, is_package=True)
    spec.submodule_search_locations = [str(directory)]
    pkg = importlib.util.module_from_spec(spec)
    pkg.__path__ = [str(directory)]
    sys.modules[PRIVATE_PACKAGE] = pkg
    try:
        importlib.import_module(f"{PRIVATE_PACKAGE}.registration")
    except BaseException:
        sys.modules.pop(PRIVATE_PACKAGE, None)
        raise
    return pkg


def diagnose_envs_name(ours: Path | None = None) -> str | None:
    """What is wrong with ``import envs`` (one paragraph: what was found, the cause, the fix), or None.

    Looks at the module ``envs`` already imported, else where ``import envs`` would find it (without
    running it). None when it is ours, or when no ``envs`` is importable (then nothing clashes).
    """
    ours = (Path(ours) if ours is not None else locate_envs_dir()).resolve()
    module = sys.modules.get("envs")
    if module is not None:
        spec = getattr(module, "__spec__", None)
    else:
        try:
            spec = importlib.util.find_spec("envs")
        except (ImportError, ValueError):
            return None
    if spec is None:
        return None
    origin = getattr(spec, "origin", None)
    locations = list(getattr(spec, "submodule_search_locations", None) or [])
    where = Path(origin).resolve().parent if origin not in (None, "namespace") else None
    if where is None and locations:
        where = Path(locations[0]).resolve()
    if where == ours:
        init = ours / "__init__.py"
        try:
            text = init.read_text(encoding="utf-8")
        except OSError:
            text = ""
        if _OUR_INIT_MARKER in text:
            return None
        others = _other_owners()
        by = f" by {', '.join(others)}" if others else " by another distribution"
        return (
            f"{init} is not cvae-reloc's: it was overwritten{by}, so `import envs` registers no CVAEReloc-v0 and "
            f"gym.make('CVAEReloc-v0') fails with NameNotFound. Fix: {_FIX_OVERWRITTEN}."
        )
    found = str(where) if where is not None else repr(spec)
    others = _other_owners()
    source = f" (installed by {', '.join(others)})" if others else " (first on sys.path: e.g. the current directory)"
    return (
        f"`import envs` resolves to {found}{source}, not to cvae-reloc's envs at {ours}, so it registers no "
        f"CVAEReloc-v0 and gym.make('CVAEReloc-v0') fails with NameNotFound. Fix: {_FIX_SHADOWED}."
    )


def _other_owners() -> list[str]:
    """Installed distributions other than cvae-reloc that install a top-level ``envs``."""
    owners = importlib.metadata.packages_distributions().get("envs", [])
    return sorted({d for d in owners if d.lower().replace("_", "-") != DISTRIBUTION})


def register_envs(*, replace: bool = False, warn: bool = True) -> Any:
    """Register ``CVAEReloc-v0`` (single and vector entry points in this module) without ``import envs``.

    An existing registration (e.g. by ``import envs``) is kept unless ``replace``. With ``warn``, a
    foreign ``envs`` is reported as an :class:`EnvsNameClash` warning. -> the EnvSpec.
    """
    directory = locate_envs_dir()
    registration = load_envs_package(directory).registration
    if warn:
        problem = diagnose_envs_name(directory)
        if problem is not None:
            warnings.warn(problem, EnvsNameClash, stacklevel=2)
    return registration.register_cvae_reloc(__name__, replace=replace)


_CLASSES = {"CVAERelocEnv": "cvae_reloc", "CVAERelocVectorEnv": "vector"}


def __getattr__(name: str) -> Any:
    """The env classes, resolved lazily from the private package (the registered entry points)."""
    if name in _CLASSES:
        load_envs_package()
        return getattr(importlib.import_module(f"{PRIVATE_PACKAGE}.{_CLASSES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_envs(warn=False)  # importing this module registers (gym.make("reloc.envs_registration:CVAEReloc-v0"))
