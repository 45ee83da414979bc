"""reloc/benchmark/compare.py: backbones side by side."""

import pytest

from reloc.benchmark.compare import BACKBONE_VARIANTS, compare_backbones, comparison_table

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
