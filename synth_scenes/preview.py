"""Dataset previews: a labelled contact sheet (PNG) and one static, self-contained HTML page.

The HTML page (no server, no external files: figures are embedded as PNG data) shows the contact
sheet, a top-down map of the scene with every frame's camera (coloured by OOD level, or by split),
and tables of the frames per split / OOD family / level with their distance ranges. Every string
taken from the dataset is HTML-escaped, and images are read only through :func:`load_dataset`,
which refuses names outside the dataset directory.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
import os
from pathlib import Path

import cv2
import numpy as np

from .dataset import SynthDataset, load_dataset, read_png_rgb
from .frames import encode_png
from .ood import NOT_OOD, get_ood_family
from .partial import check_output_file
from .registry import make_scene
from .safe_io import atomic_write_bytes, atomic_write_text

__all__ = [
    "contact_sheet",
    "write_contact_sheet",
    "top_down_map",
    "frame_table",
    "render_preview_html",
    "write_preview",
]

logger = logging.getLogger(__name__)

_MIN_TILE = 128
_LABEL_H = 16


def contact_sheet(images: np.ndarray, labels: list[str], cols: int | None = None) -> np.ndarray:
    """Tile ``images`` uint8 (N, H, W, 3) into an RGB grid with a text label under each."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or len(images) == 0:
        raise ValueError(f"images must have shape (N, H, W, 3) with N >= 1, got {images.shape}")
    if len(labels) != len(images):
        raise ValueError(f"got {len(labels)} labels for {len(images)} images")
    n, h, w = images.shape[:3]
    scale = max(1, math.ceil(_MIN_TILE / max(h, w)))
    th, tw = h * scale, w * scale
    cols = cols or int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    sheet = np.full((rows * (th + _LABEL_H), cols * tw, 3), 255, np.uint8)
    for i, (img, label) in enumerate(zip(images, labels)):
        r, c = divmod(i, cols)
        y, x = r * (th + _LABEL_H), c * tw
        sheet[y : y + th, x : x + tw] = cv2.resize(img, (tw, th), interpolation=cv2.INTER_NEAREST)
        cv2.putText(
            sheet,
            label[: max(4, tw // 6)],
            (x + 2, y + th + _LABEL_H - 4),
            cv2.FONT_HERSHEY_PLAIN,
            0.8,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    return sheet


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 1024:
        raise ValueError(f"n must be an integer in [1, 1024], got {n!r}")
    return int(n)


def _check_dataset_dir(root: Path) -> None:
    """The input first (a clear message for a wrong DIR), before the output paths derived from it."""
    if not root.exists():
        raise FileNotFoundError(f"dataset directory not found: {root}")
    if not root.is_dir():
        raise ValueError(f"not a dataset directory: {root}")


def _sheet_of(ds: SynthDataset, n: int, cols: int | None = None) -> tuple[np.ndarray, int]:
    idx = np.unique(np.linspace(0, len(ds) - 1, min(n, len(ds))).round().astype(int))
    images = np.stack([read_png_rgb(ds.image_paths[i]) for i in idx])
    fam = ds.scene_config.family
    labels = []
    for i in idx:
        ood = ds.meta["ood_family"][i]
        if ood in NOT_OOD:
            labels.append(f"{fam}/{ds.meta['split'][i]} #{i}")
        else:
            labels.append(f"{fam}/{ood}={ds.meta['level'][i]:g}")
    return contact_sheet(images, labels, cols), len(idx)


def write_contact_sheet(
    dataset_dir: str | os.PathLike, out: str | os.PathLike | None = None, n: int = 16, cols: int | None = None
) -> Path:
    """Write a contact sheet of ``n`` frames (evenly spread) of a dataset; returns the PNG path.

    Labels read ``family/split`` for train/test frames and ``family/ood=level`` for OOD ones.
    ``out`` defaults to ``<dataset_dir>/preview.png``; it is checked before anything is read.
    """
    n = _check_n(n)
    _check_dataset_dir(Path(dataset_dir))
    out = check_output_file(Path(out) if out is not None else Path(dataset_dir) / "preview.png")
    ds = load_dataset(dataset_dir, load_images=False)
    sheet, k = _sheet_of(ds, n, cols)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, encode_png(sheet))
    logger.info("wrote a %d-frame contact sheet to %s", k, out)
    return out


def top_down_map(ds: SynthDataset, size_px: int = 640) -> np.ndarray:
    """RGB uint8 image of the scene seen from above (world x right, z down): walls and obstacles,
    the mapped path, and each frame's camera centre with its heading, coloured by OOD level."""
    # matplotlib is heavy and only previews need it (keeps `import synth_scenes` and the CLI fast)
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    scene = make_scene(ds.scene_config)
    fig = Figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for k, line in enumerate(scene.top_down_outline()):
        ax.plot(line[:, 0], line[:, 1], color="black" if k == 0 else "0.6", lw=1.2 if k == 0 else 0.6)
    ref = scene.reference_trajectory()
    ax.plot(ref[:, 0, 3], ref[:, 2, 3], color="tab:green", lw=1.5, label="mapped path")
    pos = ds.world_from_cam[:, :3, 3]
    fwd = -ds.world_from_cam[:, :3, 2]  # cameras look along their -z axis
    level = ds.meta["level"]
    ood = np.array([f not in NOT_OOD for f in ds.meta["ood_family"]])
    if ood.any() and len(np.unique(level)) > 1:
        family = get_ood_family(str(ds.meta["ood_family"][ood][0]))
        colour = family.level_distance(level)
        pts = ax.scatter(pos[:, 0], pos[:, 2], c=colour, cmap="viridis", s=10, zorder=3)
        fig.colorbar(pts, ax=ax, label=f"{family.name} level, as a distance ({family.distance_unit})")
    else:
        ax.scatter(pos[:, 0], pos[:, 2], s=10, color="tab:blue", zorder=3, label=f"{ds.meta['split'][0]} frames")
    # zoom on the frames and the mapped path (a corridor is far longer than what is sampled)
    xz = np.concatenate([pos[:, [0, 2]], ref[:, [0, 2], 3]])
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    span = float(max(hi - lo).max() if np.ndim(hi - lo) else hi - lo)
    margin = max(1.0, 0.15 * span)
    (bx0, bx1), (bz0, bz1) = scene.bounds
    ax.set_xlim(max(bx0 - 0.3, lo[0] - margin), min(bx1 + 0.3, hi[0] + margin))
    ax.set_ylim(min(bz1 + 0.3, hi[1] + margin), max(bz0 - 0.3, lo[1] - margin))  # z grows downwards
    ax.quiver(
        pos[:, 0],
        pos[:, 2],
        fwd[:, 0],
        fwd[:, 2],
        angles="xy",
        scale_units="xy",
        scale=25 / max(span, 1.0),
        width=0.002,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world z (m)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{scene.family}: {len(ds)} frames (top-down)", fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def frame_table(ds: SynthDataset) -> list[dict[str, object]]:
    """One row per (split, OOD family, level): frame count, in-distribution flag and the min/max
    of ``distance_m``, ``distance_deg`` and ``ood_distance``, in order of first appearance."""
    rows: dict[tuple[str, str, float], list[int]] = {}
    for i, key in enumerate(zip(ds.meta["split"], ds.meta["ood_family"], ds.meta["level"])):
        rows.setdefault((str(key[0]), str(key[1]), float(key[2])), []).append(i)
    out = []
    for (split, fam, level), idx in rows.items():
        sel = np.array(idx)
        in_dist = True if fam in NOT_OOD else bool(get_ood_family(fam).is_in_distribution(level))
        row: dict[str, object] = {"split": split, "ood_family": fam, "level": level, "frames": len(sel)}
        row["in_distribution"] = in_dist
        for key in ("distance_m", "distance_deg", "ood_distance"):
            v = ds.meta[key][sel]
            row[key] = (float(v.min()), float(v.max()))
        out.append(row)
    return out


def _png_data_uri(rgb: np.ndarray) -> str:
    return "data:image/png;base64," + base64.b64encode(encode_png(rgb)).decode("ascii")


def _table(header: list[str], rows: list[list[str]]) -> str:
    e = html.escape
    head = "".join(f"<th>{e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


_CSS = (
    "body{font-family:sans-serif;margin:1.5em;max-width:1100px}table{border-collapse:collapse;margin:0.5em 0 1.5em}"
    "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
    "img{max-width:100%;border:1px solid #ccc}code{background:#f4f4f4}"
)


def render_preview_html(ds: SynthDataset, sheet: np.ndarray, top_down: np.ndarray) -> str:
    """The preview page (a complete HTML document) of a loaded dataset and its two figures."""
    e = html.escape
    m = ds.manifest
    fam = m.get("ood_family")
    info = [
        ["directory", str(ds.root)],
        ["scene", json.dumps(ds.scene_config.to_dict(), sort_keys=True)],
        ["split", str(m.get("split"))],
        ["OOD family", str(fam) if fam else "-"],
        ["frames", str(len(ds))],
        ["image size", f"{ds.width} x {ds.height} px, yfov {m.get('yfov_deg')} deg"],
        ["depth", "yes" if m.get("depth") else "no"],
        ["config hash", str(m.get("config_hash"))],
        ["generator version", str(m.get("generator_version", "?"))],
        ["mapped extent", str((m.get("mapped_extent") or {}).get("description", ""))],
        ["symmetry", str(m.get("symmetry", ""))],
        ["landmarks", str(len(m.get("landmarks") or []))],
    ]
    unit = get_ood_family(fam).distance_unit if isinstance(fam, str) and fam not in NOT_OOD else "m"
    rows = [
        [
            r["split"],
            r["ood_family"],
            f"{r['level']:g}",
            str(r["frames"]),
            "yes" if r["in_distribution"] else "no",
            "{:.3f} – {:.3f}".format(*r["distance_m"]),
            "{:.2f} – {:.2f}".format(*r["distance_deg"]),
            "{:.3f} – {:.3f}".format(*r["ood_distance"]),
        ]
        for r in frame_table(ds)
    ]
    header = ["split", "OOD family", "level", "frames", "in distribution", "distance (m)", "rotation (deg)"]
    header.append(f"OOD distance ({unit})")
    title = f"synth_scenes preview: {ds.root.name}"
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{e(title)}</title><style>{_CSS}</style></head><body>\n"
        f"<h1>{e(title)}</h1>\n"
        + _table(["field", "value"], info)
        + "\n<h2>Frames per split, OOD family and level</h2>\n"
        + _table(header, rows)
        + f"\n<h2>Top-down map</h2>\n<img alt='top-down map' src='{_png_data_uri(top_down)}'>\n"
        + f"<h2>Contact sheet</h2>\n<img alt='contact sheet' src='{_png_data_uri(sheet)}'>\n"
        + "</body></html>\n"
    )


def write_preview(
    dataset_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    png: str | os.PathLike | None = None,
    n: int = 16,
) -> tuple[Path, Path]:
    """Write the HTML preview (default ``<dataset_dir>/preview.html``) and the contact sheet PNG
    (default ``<dataset_dir>/preview.png``); returns both paths. Output paths are checked first."""
    n = _check_n(n)
    root = Path(dataset_dir)
    _check_dataset_dir(root)
    out = check_output_file(Path(out) if out is not None else root / "preview.html")
    png = check_output_file(Path(png) if png is not None else root / "preview.png")
    ds = load_dataset(root, load_images=False)
    sheet, k = _sheet_of(ds, n)
    page = render_preview_html(ds, sheet, top_down_map(ds))
    for p in (out, png):
        p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(png, encode_png(sheet))
    atomic_write_text(out, page)
    logger.info("wrote the preview of %s (%d frames shown) to %s and %s", root, k, out, png)
    return out, png
