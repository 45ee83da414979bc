"""The benchmark's configuration: scene families, methods and their options, sizes, as data.

``BenchmarkConfig()`` is the full run (4 families x 5 seeds); ``BenchmarkConfig.named("quick")`` one
family and one seed in minutes (CI). Methods are registry names (:mod:`reloc.registry`): any registered
method runs with its registered default options, updated by ``method_options[name]``; the defaults of
``methods`` and ``method_options`` are read from the method classes (``in_default_runs``, ``costly``,
``benchmark_options``), so that a new method needs no edit here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from reloc.config import get_preset
from reloc.io import config_digest, to_jsonable
from reloc.registry import default_methods, get_method, method_names, model_methods
from synth_scenes import OOD_FAMILIES
from synth_scenes.config import SCENE_PRESETS
from synth_scenes.environ import MAX_THREADS
from synth_scenes.generate import GENERATOR_VERSION

__all__ = [
    "FamilySpec",
    "FAMILY_SPECS",
    "BenchmarkConfig",
    "BENCHMARK_PRESETS",
    "default_method_options",
    "resolved_identity",
]


@dataclass(frozen=True)
class FamilySpec:
    """A benchmark family: a synth_scenes family with parameters; ``ambiguous``: report mode recovery."""

    name: str
    scene_family: str
    params: Mapping[str, Any] = field(default_factory=dict)
    ambiguous: bool = True


def _from_scene_preset(name: str, ambiguous: bool = True) -> FamilySpec:
    """The benchmark family ``name``: the scene of ``synth_scenes.SCENE_PRESETS[name]`` (one definition)."""
    preset = SCENE_PRESETS[name]
    return FamilySpec(name, preset["family"], dict(preset.get("params", {})), ambiguous=ambiguous)


FAMILY_SPECS: dict[str, FamilySpec] = {
    s.name: s
    for s in (
        _from_scene_preset("corridor"),
        _from_scene_preset("corridor_landmarks", ambiguous=False),
        _from_scene_preset("room"),
        _from_scene_preset("hall"),
    )
}


def default_method_options() -> dict[str, dict[str, Any]]:
    """The registered methods' options in the benchmark (beside their registered defaults): each one's
    ``benchmark_options``, in registration order (methods without any left out)."""
    options = {name: dict(getattr(get_method(name), "benchmark_options", {})) for name in method_names()}
    return {name: opts for name, opts in options.items() if opts}


def resolved_identity(preset: str, methods: tuple[str, ...]) -> dict[str, Any]:
    """What a preset name and method names stand for in this code: the preset's model and training
    configuration, each method's code version and registered defaults, the data generator's version."""
    p = get_preset(preset)
    return {
        "preset": {"model": p.model.to_dict(), "train": p.train.to_dict()},
        "methods": {
            m: {"version": get_method(m).version, "defaults": to_jsonable(get_method(m).default_options())}
            for m in sorted(set(methods))
        },
        "generator_version": GENERATOR_VERSION,
    }


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs. ``methods``: registered names (combinations fit their components too);
    ``method_options``: per-method constructor options; ``model_overrides`` / ``train_overrides``:
    per-method ModelConfig / TrainConfig changes on top of the preset (the ablation's variants);
    ``iterations``: training iterations of every method; ``backbone`` / ``pretrained``: the shared
    frozen feature extractor; ``numbing``: the fine distance sweeps on the first family and seed;
    ``store_frames``: per-frame uncertainties in the results; ``resume``: skip cells already written
    with the same configuration; ``threads``: the intra-op threads of every cell, set by each executor
    around the cell, so that a cell's numbers do not depend on the thread count of the process that
    runs it (torch's reductions differ in their last bits between thread counts; a Ray task asks for
    that many CPUs)."""

    out: str = "outputs/benchmark"
    families: tuple[str, ...] = ("corridor", "corridor_landmarks", "room", "hall")
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    methods: tuple[str, ...] = field(default_factory=default_methods)
    ood_families: tuple[str, ...] = ("lateral", "yaw", "light", "unseen")
    image_size: int = 128
    train_frames: int = 500
    test_frames: int = 60
    ood_frames: int = 16
    iterations: int = 800
    preset: str = "cpu"
    backbone: str | None = None  # None: the preset's
    pretrained: bool | None = None  # None: the preset's
    free_bits: float | None = None  # None: the preset's
    samples: int = 100
    method_options: Mapping[str, Mapping[str, Any]] = field(default_factory=default_method_options)
    model_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    train_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    mode_tol_m: float = 0.3
    mode_tol_deg: float = 10.0
    numbing: bool = True
    numbing_frames: int = 10
    numbing_threshold_m: float = 1.0
    novelty_threshold: float = 0.75
    store_frames: bool = True
    resume: bool = True
    progress: bool = False
    threads: int = 1

    def __post_init__(self) -> None:
        for key in ("families", "seeds", "methods", "ood_families"):
            value = getattr(self, key)
            if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
                raise ValueError(f"{key} must be a list, got {value!r}")
            object.__setattr__(self, key, tuple(value))
            if not getattr(self, key):
                raise ValueError(f"need at least one of {key}")
        unknown = sorted(set(self.families) - set(FAMILY_SPECS))
        if unknown:
            raise ValueError(f"unknown benchmark families {unknown}; choose from {sorted(FAMILY_SPECS)}")
        bad_ood = sorted(set(self.ood_families) - set(OOD_FAMILIES))
        if bad_ood:
            raise ValueError(f"unknown OOD families {bad_ood}; choose from {list(OOD_FAMILIES)}")
        if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be non-negative integers, got {list(self.seeds)}")
        if len(set(self.seeds)) != len(self.seeds) or len(set(self.methods)) != len(self.methods):
            raise ValueError("seeds and methods must not repeat")
        for name in self.methods:
            get_method(name)  # one line listing the registered names
        for group in ("method_options", "model_overrides", "train_overrides"):
            value = getattr(self, group)
            if not isinstance(value, Mapping):
                raise ValueError(f"{group} must be a mapping of method name -> options")
            object.__setattr__(self, group, {str(k): dict(v) for k, v in value.items()})
        for name, opts in self.method_options.items():
            if name in self.methods:
                valid = get_method(name).default_options()
                bad = sorted(set(opts) - set(valid))
                if bad:
                    raise ValueError(f"method_options[{name!r}]: unknown options {bad}; valid: {sorted(valid)}")
        get_preset(self.preset)
        for key in (
            "image_size",
            "train_frames",
            "test_frames",
            "ood_frames",
            "iterations",
            "samples",
            "numbing_frames",
            "threads",
        ):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be a positive integer, got {v!r}")
        if self.threads > MAX_THREADS:
            raise ValueError(f"threads must be <= {MAX_THREADS}, got {self.threads}")
        if self.image_size < 16:
            raise ValueError(f"image_size must be >= 16 px, got {self.image_size}")
        if self.free_bits is not None and not self.free_bits >= 0:
            raise ValueError(f"free_bits must be >= 0, got {self.free_bits}")

    # -- derived --------------------------------------------------------------------------------

    def options_for(self, method: str) -> dict[str, Any]:
        """Constructor options of ``method``: its registered defaults updated by ``method_options``."""
        return {**get_method(method).default_options(), **self.method_options.get(method, {})}

    def fitted_methods(self) -> list[str]:
        """The methods a cell trains: the listed model methods and every combination's components."""
        return model_methods(self.methods)

    def replace(self, **changes: Any) -> BenchmarkConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(dataclasses.asdict(self))

    def cell_digest(self) -> str:
        """Hash of what defines a cell's numbers (not the output folder, seeds or families list): the
        configuration, and what it resolves to, so that editing a built-in preset, a default it inherits,
        a family's parameters, the data generator or a method's code (``UncertaintyMethod.version``)
        reruns the cells instead of resuming stale ones."""
        return config_digest(
            {
                **self.to_dict(),
                "resolved": resolved_identity(self.preset, self.methods + tuple(self.fitted_methods())),
                "family_specs": {name: dataclasses.asdict(spec) for name, spec in FAMILY_SPECS.items()},
            },
            exclude=("out", "families", "seeds", "store_frames", "resume", "progress"),
        )

    @classmethod
    def named(cls, name: str, **overrides: Any) -> BenchmarkConfig:
        """A named configuration of :data:`BENCHMARK_PRESETS` with ``overrides`` (a callable value of a
        preset is called: what the registry holds when the configuration is made)."""
        if name not in BENCHMARK_PRESETS:
            raise ValueError(f"unknown benchmark preset {name!r}; choose from {sorted(BENCHMARK_PRESETS)}")
        preset = {k: v() if callable(v) else v for k, v in BENCHMARK_PRESETS[name].items()}
        return cls(**{**preset, **overrides})

    @classmethod
    def quick(cls, out: str = "outputs/benchmark_quick", **overrides: Any) -> BenchmarkConfig:
        return cls.named("quick", **{"out": out, **overrides})


BENCHMARK_PRESETS: dict[str, dict[str, Any]] = {
    "full": {},
    "quick": {
        "out": "outputs/benchmark_quick",
        "families": ("corridor",),
        "seeds": (0,),
        "image_size": 64,
        "methods": lambda: default_methods(costly=False),
        "train_frames": 400,
        "test_frames": 40,
        "ood_frames": 10,
        "iterations": 400,
        "samples": 50,
        "numbing_frames": 6,
        "method_options": lambda: {
            **default_method_options(),
            "bpn": {"passes": 30},
            "rvl": {"passes": 8, "train_masks": 2},
        },
    },
}
