"""The dataset registry: ``kind -> loader(root, scene, split, **options)`` returning a :class:`PoseDataset`.

A loader's options are its keyword-only arguments with their defaults (:func:`dataset_options`), e.g.
``cambridge``: ``quaternion``; ``7scenes``: ``layout``; ``posefile``: ``camera_axes``. ``ceiling`` is an
alias of ``vapor_ceiling`` (the kind's former name).
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable
from typing import Any

from reloc.datasets.ambiguous_reloc import load_ambiguous_reloc
from reloc.datasets.cambridge import load_cambridge
from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.posefile import load_posefile
from reloc.datasets.seven_scenes import load_seven_scenes
from reloc.datasets.synthetic import load_synthetic
from reloc.datasets.vapor_ceiling import load_vapor_ceiling

__all__ = [
    "DATASETS",
    "DATASET_ALIASES",
    "Loader",
    "canonical_kind",
    "check_options",
    "dataset_kinds",
    "dataset_options",
    "load_pose_dataset",
]

Loader = Callable[..., PoseDataset]

DATASETS: dict[str, Loader] = {
    "synthetic": load_synthetic,
    "7scenes": load_seven_scenes,
    "cambridge": load_cambridge,
    "ambiguous": load_ambiguous_reloc,
    "vapor_ceiling": load_vapor_ceiling,
    "posefile": load_posefile,
}
"""dataset kind -> loader(root, scene, split, **options)."""

DATASET_ALIASES: dict[str, str] = {"ceiling": "vapor_ceiling"}
"""Other names still accepted for a kind."""


def dataset_kinds() -> list[str]:
    """Every accepted kind name: the registered kinds, then the aliases."""
    return [*DATASETS, *DATASET_ALIASES]


def canonical_kind(kind: str) -> str:
    """The registered kind of ``kind`` (aliases resolved); ``ValueError`` listing the accepted names."""
    if isinstance(kind, str) and kind in DATASETS:
        return kind
    if isinstance(kind, str) and kind in DATASET_ALIASES:
        return DATASET_ALIASES[kind]
    raise ValueError(f"unknown dataset kind {kind!r}; available: {', '.join(dataset_kinds())}")


def dataset_options(kind: str) -> dict[str, Any]:
    """The loader's options (keyword-only arguments) with their defaults."""
    sig = inspect.signature(DATASETS[canonical_kind(kind)])
    return {
        p.name: p.default
        for p in sig.parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is not inspect.Parameter.empty
    }


def check_options(kind: str, options: dict[str, Any]) -> None:
    """``ValueError`` listing the valid options when ``options`` has a key the loader does not take."""
    valid = dataset_options(kind)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} for dataset kind "
            f"{canonical_kind(kind)!r}; valid options: {', '.join(valid) or 'none'}"
        )


def load_pose_dataset(
    kind: str, root: str | os.PathLike, scene: str | None = None, split: str = "test", **options: Any
) -> PoseDataset:
    """Load ``split`` of ``scene`` under ``root`` with the loader registered as ``kind``."""
    kind = canonical_kind(kind)
    check_options(kind, options)
    return DATASETS[kind](root, scene, split, **options)
