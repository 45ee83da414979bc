"""examples/bench_env.py: the targets' ratios are paired round by round, and the summary reports them.

The benchmark itself is run by hand (its figures are in docs/performance.md); here only its arithmetic."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))

import bench_env  # noqa: E402


def _row(mode, k, rounds, **kw):
    rate = sorted(rounds)[1]
    return {
        "size": 128,
        "mode": mode,
        "K": k,
        "rounds": rounds,
        "env_steps_per_s": rate,
        "min": min(rounds),
        "max": max(rounds),
        **kw,
    }


ROWS = [
    _row("single", 1, [50.0, 40.0, 60.0]),
    _row("async", 2, [100.0, 80.0, 90.0]),
    _row("batched", 32, [150.0, 150.0, 150.0]),  # one batch: not the target row
    _row("batched", 32, [200.0, 170.0, 171.0], inference_processes=2),
]


def test_ratios_pair_the_rows_of_each_round():
    paired = bench_env.paired_ratios(ROWS)["128"]
    assert paired["chunks"] == "2 processes"
    assert paired["single"]["rounds"] == pytest.approx([4.0, 4.25, 2.85])
    assert paired["single"]["median"] == pytest.approx(4.0) and paired["single"]["rounds_meeting_target"] == 2
    assert paired["async"]["rounds"] == pytest.approx([2.0, 2.125, 1.9])
    assert paired["async"]["median"] == pytest.approx(2.0) and paired["async"]["rounds_meeting_target"] == 2
    # the ratio of the medians would be 171 / 90 = 1.90: a slow round of one row no longer meets a fast one of the other
    assert bench_env.paired_ratios(ROWS[:2]) == {}


def test_the_summary_names_the_paired_ratios_and_the_compute_rounds():
    eff = {
        "batch": 32,
        "matmul_peak_gflops": 160.0,
        "backbone_gflops": 64.0,
        "backbone_fraction_of_peak": 0.4,
        "backbone_gflop_per_image": 0.25,
        "scoring_gflops": 96.0,
        "scoring_fraction_of_peak": 0.6,
        "scoring_gflop_per_image": 0.58,
        "scoring_time_share_gemm": 0.78,
        "scoring_fraction_of_peak_rounds": [0.6, 0.45, 0.62],
    }
    text = bench_env.markdown(ROWS, eff, 1, bench_env.paired_ratios(ROWS))
    assert "paired round by round (median): / single = 4.00x (rounds 2.85-4.25; 2 of 3 rounds >= 3)" in text
    assert "/ async = 2.00x (rounds 1.90-2.12; 2 of 3 rounds >= 2)" in text
    assert "(60 %, target >= 50 %; rounds 45-62 %, 2 of 3 >= 50 %;" in text
