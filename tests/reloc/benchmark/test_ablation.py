"""reloc/benchmark/ablation.py: variants as data, through the benchmark's own cells."""

import json

import pytest

from reloc.benchmark.ablation import GROUPS, VARIANTS, AblationConfig, main, select_variants, variant_config
from reloc.benchmark.config import BenchmarkConfig

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]


def test_variants_and_groups():
    assert all(name in VARIANTS for group in GROUPS.values() for name in group)
    assert [v.name for v in select_variants(["free bits 4"])] == ["free bits 4"]
    with pytest.raises(ValueError, match="matches"):
        select_variants(["free bits"])  # ambiguous: several variants
    with pytest.raises(ValueError, match="unknown ablation group"):
        select_variants([], group="third")


def test_variant_config_changes_only_what_the_variant_says(tmp_path, tiny_benchmark):
    base = tiny_benchmark()
    v = VARIANTS["image-conditioned encoder"]
    cfg = variant_config(base, v, tmp_path)
    assert cfg.methods == ("cvae",) and cfg.families == ("corridor",)
    assert cfg.model_overrides == {"cvae": {"encoder_uses_image": True}} and not cfg.numbing
    assert cfg.image_size == base.image_size
    pre = variant_config(base, VARIANTS["pretrained, 128 px"], tmp_path)
    assert pre.backbone == "efficientnet_lite0" and pre.pretrained and pre.image_size == 128


def test_main_runs_variants_and_resumes(tmp_path, tiny_benchmark, monkeypatch):
    cfg = AblationConfig(
        out=str(tmp_path / "abl"), seeds=(0,), variants=("free bits 4", "K = 32"), base=tiny_benchmark(iterations=10)
    )
    out = main(cfg)
    blob = json.loads((out / "ablation.json").read_text())
    assert list(blob["results"]) == ["free bits 4", "K = 32"]
    assert "| free bits 4 |" in (out / "ablation.md").read_text()
    from reloc.benchmark import executors

    monkeypatch.setattr(executors, "run_cell", lambda *a, **k: pytest.fail("a finished cell was run again"))
    main(cfg)


def test_every_variant_is_a_different_configuration(tmp_path):
    """Two variants with the same cell digest would be the same experiment under two names (the 64 px
    variant once inherited the benchmark's image size and silently became the 128 px one)."""
    digests = {}
    for v in VARIANTS.values():
        d = (v.family, variant_config(BenchmarkConfig(), v, tmp_path).cell_digest())
        assert d not in digests, f"{v.name!r} and {digests.get(d)!r} are the same configuration"
        digests[d] = v.name
    sizes = {n: variant_config(BenchmarkConfig(), VARIANTS[n], tmp_path).image_size for n in GROUPS["pretrained-size"]}
    assert sizes == {"pretrained, 64 px": 64, "pretrained, 128 px": 128, "pretrained, 224 px": 224}
