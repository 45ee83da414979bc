"""Paper-style tables (reloc/evaluation/tables.py)."""

from __future__ import annotations

import csv
import io

import pytest

from reloc.evaluation.tables import format_csv, format_markdown


def metrics(rt, rr, mt, mr, **extra):
    return {
        "n": 10,
        "spearman_translation": rt,
        "spearman_rotation": rr,
        "median_translation_m": mt,
        "median_rotation_deg": mr,
        **extra,
    }


@pytest.fixture
def results():
    return {
        "CVAE": {"chess": metrics(0.5, 0.25, 0.1, 4.0), "fire": metrics(0.3, 0.35, 0.3, 8.0)},
        "BPN": {"chess": metrics(0.1, float("nan"), 0.2, 5.0)},
    }


def test_markdown_layout(results):
    md = format_markdown(results)
    lines = md.splitlines()
    assert "| Method | chess | fire | Average |" in lines
    assert "| CVAE | 0.50 / 0.25 | 0.30 / 0.35 | 0.40 / 0.30 |" in lines
    assert "| CVAE | 0.10 m / 4.00° | 0.30 m / 8.00° | 0.20 m / 6.00° |" in lines
    assert "| BPN | 0.10 / – |  | 0.10 / – |" in lines  # missing scene blank, NaN as a dash
    assert "numbing" not in md


def test_markdown_numbing_table():
    res = {
        "HR-APR": {
            "chess": metrics(
                0.5,
                0.2,
                0.1,
                4.0,
                numbing_threshold_m=0.5,
                numbing_n_kept=8,
                spearman_translation_filtered=0.4,
                spearman_rotation_filtered=0.1,
            )
        }
    }
    md = format_markdown(res)
    assert "chess (< 0.5 m)" in md and "0.40 / 0.10 (8/10)" in md


def test_csv_numbers(results):
    rows = list(csv.reader(io.StringIO(format_csv(results))))
    assert rows[0] == ["method", "quantity", "chess", "fire", "Average"]
    by_key = {(r[0], r[1]): r[2:] for r in rows[1:]}
    assert by_key[("CVAE", "spearman_translation")] == ["0.5", "0.3", "0.4"]
    assert by_key[("BPN", "spearman_rotation")] == ["", "", ""]
    assert float(by_key[("CVAE", "median_rotation_deg")][2]) == 6.0
