"""reloc/benchmark/tables.py and numbing.py: aggregation, controls vs signals, saturation."""

import numpy as np
import pytest

from reloc.benchmark import BenchmarkConfig
from reloc.benchmark.numbing import numbing_table, saturation_level
from reloc.benchmark.tables import axis_kinds, distinguishable_auroc, mean_std


def test_mean_std():
    assert mean_std([0.5, 0.7]) == "0.60 ± 0.10" and mean_std([0.5]) == "0.50"
    assert mean_std([None, float("nan")]) == "n/a"


def _cell(seed, novelty_unseen):
    fam = ["test"] * 4 + ["yaw"] * 2 + ["unseen"] * 2
    return {
        "family": "corridor",
        "seed": seed,
        "novelty_auroc": {"yaw": 1.0, "unseen": novelty_unseen},
        "frames": {
            "family": fam,
            "in_distribution": [True] * 4 + [False] * 4,
            "uncertainty": {"m": [0, 1, 2, 3, 10, 11, 0.5, 1.5]},
        },
    }


def test_axis_kinds_and_the_pooled_auroc_over_signal_axes_only():
    cells = [_cell(0, 0.5), _cell(1, 0.55)]
    kinds = axis_kinds(cells, 0.75)
    assert kinds == {"corridor": {"yaw": "signal", "unseen": "control"}}
    assert distinguishable_auroc(cells[0], "m", ["yaw"]) == pytest.approx(1.0)  # yaw frames above every test frame
    assert distinguishable_auroc(cells[0], "m", ["yaw", "unseen"]) < 1.0
    assert distinguishable_auroc(cells[0], "missing", ["yaw"]) is None


def test_saturation_level_and_the_numbing_table():
    levels = np.arange(6.0)
    assert saturation_level(levels, np.array([0, 1, 2, 3, 3, 3.0])) == 3.0
    assert saturation_level(levels, np.arange(6.0)) is None
    table = numbing_table(
        {
            "light": {
                "distance_unit": "|ln s|",
                "methods": {
                    "cvae": {
                        "saturates_at": 1.2,
                        "spearman_translation": 0.5,
                        "spearman_translation_filtered": 0.4,
                        "numbing_n_kept": 3,
                        "n": 9,
                    }
                },
            }
        }
    )
    assert "1.20 \\|ln s\\|" in table  # a pipe would split the Markdown cell
    undefined = {"saturates_at": None, "spearman_translation": None, "numbing_n_kept": 1, "n": 9}
    undefined["spearman_translation_filtered"] = float("nan")  # one frame kept: no correlation
    table = numbing_table({"yaw": {"distance_unit": "deg", "methods": {"cvae": undefined}}})
    assert "| yaw | cvae | keeps growing | n/a | n/a (1/9) |" in table
    assert BenchmarkConfig().novelty_threshold == 0.75
