"""reloc/benchmark/compare.py: backbones side by side."""

import pytest

from reloc.benchmark.compare import BACKBONE_VARIANTS, compare_backbones, comparison_table, target_rows, targets_table

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


def test_two_backbones_in_one_command(tiny_benchmark, tmp_path):
    base = tiny_benchmark(methods=("hrapr",), preset="cpu", out=str(tmp_path / "cmp"), iterations=10)
    out = compare_backbones(base, ["random", "pretrained"])
    assert (out / "random" / "results.json").is_file() and (out / "pretrained" / "results.json").is_file()
    text = (out / "comparison.md").read_text()
    assert "AUROC signal axes (random)" in text and "AUROC signal axes (pretrained)" in text
    assert "| corridor | hrapr |" in text
    with pytest.raises(ValueError, match="unknown backbone labels"):
        compare_backbones(base, ["imagenet-vit"])
    assert set(BACKBONE_VARIANTS) == {"random", "pretrained", "random-efficientnet"}
    assert comparison_table({"a": {"families": {}}}).count("\n") == 2


def _stats(*values):
    return {"mean": sum(values) / len(values), "values": list(values)}


def _method(rho, pooled, far):
    return {
        "spearman_translation_signal_axes": _stats(rho),
        "auroc_distinguishable": _stats(pooled),
        "axes": {a: {"auroc_ood_far": _stats(v)} for a, v in far.items()},
    }


def test_targets_are_judged_on_signal_axes_against_mc_dropout():
    summary = {
        "axis_kinds": {
            "corridor": {"lateral": "signal", "yaw": "signal", "unseen": "control"},
            "room": {"lateral": "signal"},
        },
        "families": {
            "corridor": {
                "cvae": _method(0.7, 0.8, {"lateral": 1.0, "yaw": 0.9, "unseen": 0.1}),  # the control is ignored
                "bpn": _method(0.5, 0.85, {"lateral": 0.9, "yaw": 0.9, "unseen": 0.9}),
            },
            "room": {"cvae": _method(-0.2, 0.4, {"lateral": 0.45}), "bpn": _method(0.1, 0.6, {"lateral": 0.6})},
        },
    }
    rows = {(r["family"], r["method"]): r for r in target_rows({"pretrained": summary})}
    corridor, room = rows["corridor", "cvae"], rows["room", "cvae"]
    assert corridor["rho_met"] and not corridor["auroc_met"] and not corridor["at_least_bpn"]
    assert corridor["auroc_far_signal"] == pytest.approx(0.95) and corridor["auroc_far_met"]
    assert corridor["at_least_bpn_far"] and "room_not_inverted" not in corridor
    assert room["room_not_inverted"] is False and not room["rho_met"]
    assert ("corridor", "bpn") not in rows  # MC dropout is the reference, not a row
    text = targets_table(list(rows.values()))
    assert "| pretrained | corridor | cvae | 0.70 (met) | 0.80 (missed) | 0.85 (missed) | 0.95 (met) |" in text
    assert "no (inverted)" in text
