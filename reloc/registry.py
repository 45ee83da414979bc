"""The one registry of uncertainty methods: ``name -> method class``.

A method class (a subclass of :class:`reloc.methods.base.UncertaintyMethod`) declares its ``name``,
its constructor options with their defaults (``default_options()``) and the ``model_class`` it trains
(an ``nn.Module`` whose ``kind`` equals the method name; None for combinations of other methods).
Checkpoints store that kind and are rebuilt through :func:`model_class` (``reloc.checkpoint``), the
evaluation stages and the benchmark build any method through :func:`get_method`, and read what
they do with it from its class (``in_default_runs``, ``costly``, ``needs_ood_labels``,
``benchmark_options``, ``sample_count_options``: :class:`reloc.methods.base.UncertaintyMethod`), so
adding a method is one file with a ``@register_method`` class (plus its import in
:mod:`reloc.methods` for a built-in one)::

    from reloc.methods.base import UncertaintyMethod
    from reloc.registry import register_method

    @register_method
    class MyMethod(UncertaintyMethod):
        name = "mine"
        model_class = MyModel
        ...

The built-in methods register when :mod:`reloc.methods` is imported; the lookups below import it at
their first call, so a checkpoint loaded by a process that never imported the methods still finds
them. At import time this module imports nothing of the package, so that every other module may use it.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "METHODS",
    "register_method",
    "unregister_method",
    "get_method",
    "model_class",
    "method_names",
    "model_methods",
    "default_methods",
]

METHODS: dict[str, type] = {}
"""Registered method classes by name, in registration order (the built-in ones once a lookup ran)."""

_BUILTINS_LOADED = False


def _load_builtins() -> None:
    """Import :mod:`reloc.methods` once (its modules register the built-in methods)."""
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True  # first: reloc.methods' own imports may look methods up
        importlib.import_module("reloc.methods")


def register_method(cls: type | None = None, *, replace: bool = False) -> Any:
    """Class decorator (``@register_method`` or ``@register_method(replace=True)``): add ``cls`` under
    ``cls.name``. A second class under the same name is refused unless ``replace``."""

    def add(c: type) -> type:
        name = getattr(c, "name", None)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{c.__name__} needs a non-empty class attribute `name` to be registered")
        if name in METHODS and METHODS[name] is not c and not replace:
            raise ValueError(f"a method named {name!r} is already registered ({METHODS[name].__qualname__})")
        model = getattr(c, "model_class", None)
        if model is not None and getattr(model, "kind", None) != name:
            raise ValueError(f"{c.__name__}.model_class.kind must be {name!r}, got {getattr(model, 'kind', None)!r}")
        METHODS[name] = c
        return c

    return add if cls is None else add(cls)


def unregister_method(name: str) -> None:
    """Remove a method (tests and plugins that register temporary methods)."""
    METHODS.pop(name, None)


def method_names() -> list[str]:
    """Registered names, in registration order."""
    _load_builtins()
    return list(METHODS)


def get_method(name: str) -> type:
    """The method class registered under ``name``; ``ValueError`` listing the known names."""
    _load_builtins()
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown uncertainty method {name!r}; known methods: {', '.join(METHODS)}") from None


def model_class(kind: str) -> type:
    """The ``nn.Module`` class stored under checkpoint kind ``kind``; ``KeyError`` if none is registered."""
    _load_builtins()
    cls = METHODS.get(kind)
    model = getattr(cls, "model_class", None)
    if model is None:
        raise KeyError(kind)
    return model


def model_methods(names: list[str] | tuple[str, ...]) -> list[str]:
    """The methods to train for ``names``: each listed model method and every combination's components,
    in order, each once (combinations themselves train nothing)."""
    _load_builtins()
    out: list[str] = []
    for name in names:
        for part in (*getattr(get_method(name), "components", ()), name):
            if part not in out and not getattr(get_method(part), "components", ()):
                out.append(part)
    return out


def default_methods(*, costly: bool = True, ood_labels: bool = True, combinations: bool = True) -> tuple[str, ...]:
    """The methods a run lists by default, in registration order: every one ``in_default_runs``, without
    the ``costly`` ones unless ``costly``, without those that ``needs_ood_labels`` unless the data has OOD
    labels (``ood_labels``), without combinations unless ``combinations``."""
    _load_builtins()
    return tuple(
        name
        for name, cls in METHODS.items()
        if getattr(cls, "in_default_runs", False)
        and (costly or not getattr(cls, "costly", False))
        and (ood_labels or not getattr(cls, "needs_ood_labels", False))
        and (combinations or not getattr(cls, "components", ()))
    )
