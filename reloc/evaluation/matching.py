"""Matching prediction, ground-truth and uncertainty lines by image name.

Files written by different tools list the same images in different orders (HR-APR's
``simi_ranking`` files are sorted by similarity) and occasionally with cosmetic differences in the
name. Names are compared after :func:`normalize_image_name`, which only

* strips surrounding whitespace,
* turns backslashes into slashes,
* removes leading ``./`` and ``/``.

Nothing else is guessed (no case folding, no extension or prefix stripping): a name that differs in
any other way is reported as missing/extra, with examples from both sides, so a mismatch is fixed
at its source rather than silently paired.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["normalize_image_name", "align_by_name", "group_samples"]


def normalize_image_name(name: str) -> str:
    """Canonical form of an image name (see the module docstring)."""
    name = name.strip().replace("\\", "/")
    while name.startswith("./") or name.startswith("/"):
        name = name[2:] if name.startswith("./") else name[1:]
    return name


def _index(names: Sequence[str], what: str) -> dict[str, int]:
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        key = normalize_image_name(name)
        if key in index:
            raise ValueError(f"{what}: image {name!r} appears more than once")
        index[key] = i
    return index


def align_by_name(
    reference_names: Sequence[str],
    names: Sequence[str],
    values: np.ndarray,
    *,
    what: str = "predictions",
    reference_what: str = "ground truth",
) -> np.ndarray:
    """Reorder ``values`` (len(names), ...) to follow ``reference_names``.

    Both name lists must hold the same set of images (after normalization) with no duplicates;
    otherwise ``ValueError`` lists the missing and the extra images.
    """
    values = np.asarray(values)
    if values.shape[0] != len(names):
        raise ValueError(f"{what}: {len(names)} names but {values.shape[0]} values")
    ref = _index(reference_names, reference_what)
    idx = _index(names, what)
    missing = [n for n in ref if n not in idx]
    extra = [n for n in idx if n not in ref]
    if missing or extra:
        parts = []
        if missing:
            parts.append(
                f"{len(missing)} image(s) of the {reference_what} missing from the {what} (e.g. {missing[:3]})"
            )
        if extra:
            parts.append(f"{len(extra)} image(s) in the {what} not in the {reference_what} (e.g. {extra[:3]})")
        raise ValueError("; ".join(parts))
    order = np.fromiter((idx[n] for n in ref), dtype=np.int64, count=len(ref))
    return values[order]


def group_samples(names: Sequence[str], world_from_cam: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Group a sampling method's lines (one per sample) by image.

    names: (M,), world_from_cam: (M, 4, 4) -> (unique names in first-seen order, (N, S, 4, 4)).
    Every image must have the same number S of samples.
    """
    world_from_cam = np.asarray(world_from_cam)
    if world_from_cam.shape[0] != len(names):
        raise ValueError(f"{len(names)} names but {world_from_cam.shape[0]} poses")
    groups: dict[str, list[int]] = {}
    display: dict[str, str] = {}
    for i, name in enumerate(names):
        key = normalize_image_name(name)
        groups.setdefault(key, []).append(i)
        display.setdefault(key, name)
    counts = {k: len(v) for k, v in groups.items()}
    if len(set(counts.values())) > 1:
        lo = min(counts, key=counts.get)
        hi = max(counts, key=counts.get)
        raise ValueError(
            f"images have different sample counts ({display[lo]!r}: {counts[lo]}, {display[hi]!r}: {counts[hi]}); "
            "write the same number of samples per image"
        )
    unique = list(groups)
    stacked = np.stack([world_from_cam[groups[k]] for k in unique]) if unique else np.zeros((0, 0, 4, 4))
    return [display[k] for k in unique], stacked
