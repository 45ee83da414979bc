"""synth_scenes/preview.py: contact sheets and the static HTML page."""

import base64
import json
import re
import shutil

import cv2
import numpy as np
import pytest

from synth_scenes import GenerateConfig, generate_dataset, load_dataset
from synth_scenes.preview import contact_sheet, frame_table, top_down_map, write_contact_sheet, write_preview


def test_contact_sheet_layout():
    imgs = np.zeros((5, 32, 32, 3), np.uint8)
    sheet = contact_sheet(imgs, [f"f{i}" for i in range(5)])
    assert sheet.shape == (2 * (128 + 16), 3 * 128, 3)
    with pytest.raises(ValueError):
        contact_sheet(imgs, ["a"])


def test_write_contact_sheet(tiny_dataset, tmp_path):
    _, root = tiny_dataset
    out = write_contact_sheet(root, tmp_path / "sheet.png", n=4)
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (2 * (128 + 16), 2 * 128, 3)
    with pytest.raises(ValueError):
        write_contact_sheet(root, tmp_path / "x.png", n=0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.png"]


def _images(page):
    return [
        cv2.imdecode(np.frombuffer(base64.b64decode(b), np.uint8), cv2.IMREAD_COLOR)
        for b in re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    ]


def test_html_page_is_static_with_figures_and_tables(tiny_dataset, tmp_path):
    _, root = tiny_dataset
    html_path, png = write_preview(root, tmp_path / "p" / "index.html", tmp_path / "p" / "sheet.png", n=4)
    page = html_path.read_text()
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "http" not in page and "<script" not in page  # self-contained, no server, no code
    imgs = _images(page)
    assert len(imgs) == 2 and all(im is not None and im.shape[0] > 100 for im in imgs)  # map, contact sheet
    assert np.array_equal(imgs[1], cv2.imread(str(png)))
    assert "Frames per split, OOD family and level" in page and "<td>train</td>" in page
    rows = frame_table(load_dataset(root, load_images=False))
    assert len(rows) == 1 and rows[0]["frames"] == 6 and rows[0]["in_distribution"]


def test_ood_table_and_map(gl_ok, tmp_path):
    root = generate_dataset(
        GenerateConfig(
            family="room",
            split="ood",
            ood="light",
            levels=(1.0, 0.5),
            frames=3,
            size=16,
            out=tmp_path / "l",
            progress=False,
        )
    )
    ds = load_dataset(root, load_images=False)
    rows = frame_table(ds)
    assert [(r["level"], r["frames"], r["in_distribution"]) for r in rows] == [(1.0, 3, True), (0.5, 3, False)]
    assert rows[1]["ood_distance"] == pytest.approx((np.log(2), np.log(2)))
    img = top_down_map(ds)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.std() > 5


def test_strings_from_the_dataset_are_escaped(tiny_dataset, tmp_path):
    _, root = tiny_dataset
    d = tmp_path / "x<script>"
    shutil.copytree(root, d)
    m = json.loads((d / "manifest.json").read_text())
    m["symmetry"] = "<img src=x onerror=alert(1)>"
    (d / "manifest.json").write_text(json.dumps(m))
    page = write_preview(d, n=2)[0].read_text()
    assert "<img src=x" not in page and "&lt;img src=x onerror=alert(1)&gt;" in page
    assert "<script>" not in page
