"""reloc/benchmark/config.py: validation, method options from the registry, the cell digest."""

import pytest

from reloc.benchmark import BENCHMARK_PRESETS, BenchmarkConfig
from reloc.benchmark.config import DEFAULT_METHOD_OPTIONS


def test_validation_names_the_problem():
    with pytest.raises(ValueError, match=r"unknown benchmark families \['moon'\]"):
        BenchmarkConfig(families=("moon",))
    with pytest.raises(ValueError, match="unknown uncertainty method 'magic'; known methods: cvae"):
        BenchmarkConfig(methods=("magic",))
    with pytest.raises(ValueError, match=r"unknown OOD families \['roll'\]"):
        BenchmarkConfig(ood_families=("roll",))
    with pytest.raises(ValueError, match=r"method_options\['cvae'\]: unknown options \['bogus'\]"):
        BenchmarkConfig(method_options={"cvae": {"bogus": 1}})
    with pytest.raises(ValueError, match="seeds must be non-negative integers"):
        BenchmarkConfig(seeds=(-1,))
    with pytest.raises(ValueError, match="must not repeat"):
        BenchmarkConfig(seeds=(0, 0))
    with pytest.raises(ValueError, match="image_size must be >= 16"):
        BenchmarkConfig(image_size=8)
    with pytest.raises(ValueError, match="families must be a list"):
        BenchmarkConfig(families="corridor")


def test_presets_and_options():
    q = BenchmarkConfig.named("quick")
    assert q.seeds == (0,) and q.families == ("corridor",) and set(BENCHMARK_PRESETS) == {"full", "quick"}
    with pytest.raises(ValueError, match="unknown benchmark preset"):
        BenchmarkConfig.named("huge")
    full = BenchmarkConfig()
    assert full.options_for("cvae")["n"] == DEFAULT_METHOD_OPTIONS["cvae"]["n"] == 32
    assert full.options_for("cvae")["aggregate"] == "mean"  # the registered default, not restated here
    # combinations train their components; the list keeps the configuration's order
    assert BenchmarkConfig(methods=("cvae+hrapr",)).fitted_methods() == ["cvae", "hrapr"]
    assert full.fitted_methods() == ["cvae", "bpn", "rvl", "hrapr", "cvae-ensemble"]


def test_cell_digest_tracks_what_defines_the_numbers():
    a = BenchmarkConfig()
    assert a.cell_digest() == a.replace(out="elsewhere", seeds=(7,), progress=True).cell_digest()
    assert a.cell_digest() != a.replace(iterations=801).cell_digest()
    assert a.cell_digest() != a.replace(method_options={**a.method_options, "cvae": {"n": 8, "m": 8}}).cell_digest()
