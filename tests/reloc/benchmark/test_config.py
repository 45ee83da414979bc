"""reloc/benchmark/config.py: validation, method options from the registry, the cell digest."""

import dataclasses
import json

import pytest

from reloc import config as reloc_config
from reloc.benchmark import BENCHMARK_PRESETS, BenchmarkConfig
from reloc.benchmark import config as bench_config
from reloc.benchmark.run import cell_path, pending_cells
from reloc.registry import get_method
from synth_scenes.config import SCENE_PRESETS, SceneConfig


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
    assert full.options_for("cvae")["n"] == get_method("cvae").benchmark_options["n"] == 32
    assert full.options_for("cvae")["aggregate"] == "mean"  # the registered default, not restated here
    # combinations train their components; the list keeps the configuration's order
    assert BenchmarkConfig(methods=("cvae+hrapr",)).fitted_methods() == ["cvae", "hrapr"]
    assert full.fitted_methods() == ["cvae", "bpn", "rvl", "hrapr", "cvae-ensemble"]


def test_a_new_method_joins_the_default_runs_from_its_class_alone(new_method):
    builtin = BenchmarkConfig().methods
    new_method()
    full, quick = BenchmarkConfig(), BenchmarkConfig.named("quick")
    assert full.methods == (*builtin, "new-baseline") and quick.methods[-1] == "new-baseline"
    assert full.options_for("new-baseline") == {"k": 3, "n": 10, "batch_size": 64}  # benchmark_options over defaults
    assert quick.method_options["new-baseline"] == {"k": 3} and quick.method_options["bpn"] == {"passes": 30}
    new_method(costly=True)  # the full benchmark only
    assert "new-baseline" in BenchmarkConfig().methods and "new-baseline" not in BenchmarkConfig.named("quick").methods
    new_method(in_default_runs=False)  # runs only when listed
    assert BenchmarkConfig().methods == builtin and BenchmarkConfig(methods=("new-baseline",)).methods


def test_cell_digest_tracks_what_defines_the_numbers():
    a = BenchmarkConfig()
    assert a.cell_digest() == a.replace(out="elsewhere", seeds=(7,), progress=True).cell_digest()
    assert a.cell_digest() != a.replace(iterations=801).cell_digest()
    assert a.cell_digest() != a.replace(method_options={**a.method_options, "cvae": {"n": 8, "m": 8}}).cell_digest()
    assert a.cell_digest() != a.replace(threads=2).cell_digest()


def test_editing_a_preset_a_family_or_a_method_reruns_the_cells(tmp_path, monkeypatch):
    """The digest covers what names resolve to: a finished cell of the old definitions is pending again."""
    cfg = BenchmarkConfig(out=str(tmp_path), families=("corridor",), seeds=(0,), preset="tiny")
    path = cell_path(tmp_path, "corridor", 0)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"config_digest": cfg.cell_digest()}))
    assert pending_cells(cfg) == []  # finished: resumed
    tiny = reloc_config.PRESETS["tiny"]
    edits = [
        (reloc_config.PRESETS, "tiny", dataclasses.replace(tiny, train=tiny.train.replace(lr=tiny.train.lr * 2))),
        (bench_config.FAMILY_SPECS, "corridor", bench_config.FamilySpec("corridor", "corridor", {"landmarks": 2})),
    ]
    for table, key, value in edits:
        with monkeypatch.context() as m:
            m.setitem(table, key, value)
            assert pending_cells(cfg) == [("corridor", 0)], key
    assert pending_cells(cfg) == []
    with monkeypatch.context() as m:
        m.setattr(get_method("cvae"), "version", get_method("cvae").version + 1)
        assert pending_cells(cfg) == [("corridor", 0)]
    with monkeypatch.context() as m:
        m.setattr(bench_config, "GENERATOR_VERSION", 99)
        assert pending_cells(cfg) == [("corridor", 0)]


def test_benchmark_families_are_the_scene_presets_of_synth_scenes():
    """One namespace of scene variants: each benchmark family is the synth_scenes preset of its name."""
    for name, spec in bench_config.FAMILY_SPECS.items():
        preset = SceneConfig.preset(name)
        assert (spec.scene_family, dict(spec.params)) == (preset.family, dict(SCENE_PRESETS[name]["params"]))
    with pytest.raises(ValueError, match="'corridor-landmarks' is now 'corridor_landmarks'"):
        SceneConfig.preset("corridor-landmarks")
