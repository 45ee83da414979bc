"""A tiny benchmark configuration (32 px, few frames and iterations) for the benchmark's tests."""

import pytest

from reloc.benchmark import BenchmarkConfig
from reloc.methods.base import UncertaintyMethod
from reloc.registry import register_method, unregister_method
from synth_scenes import RenderingUnavailable, get_renderer, make_scene


@pytest.fixture(scope="session")
def gl():
    try:
        get_renderer(8, 8).render(make_scene("corridor"), make_scene("corridor").mapped_trajectory(3)[1])
    except RenderingUnavailable as e:  # pragma: no cover
        pytest.skip(str(e))


@pytest.fixture
def tiny_benchmark(tmp_path, gl):
    """A seconds-long configuration: corridor, seed 0, 32 px, 60 training frames, 15 iterations."""

    def make(**kw):
        base = dict(
            out=str(tmp_path / "bench"),
            families=("corridor",),
            seeds=(0,),
            image_size=32,
            train_frames=60,
            test_frames=12,
            ood_frames=4,
            iterations=15,
            samples=8,
            numbing=False,
            preset="tiny",
            method_options={
                "cvae": {"n": 6, "m": 6},
                "bpn": {"passes": 6},
                "rvl": {"passes": 3, "train_masks": 1},
                "hrapr": {"radius": 0.5},
            },
        )
        base.update(kw)
        return BenchmarkConfig(**base)

    return make


class NewBaseline(UncertaintyMethod):
    """What adding a baseline takes: one class with its options and what the runs do with it."""

    name = "new-baseline"
    benchmark_options = {"k": 3}
    sample_count_options = ("n",)

    def __init__(self, *, k: int = 1, n: int = 10, batch_size: int = 64) -> None:
        super().__init__(batch_size=batch_size)
        self.k, self.n = k, n


@pytest.fixture
def new_method():
    """``register(**class_attributes)``: register a variant of :class:`NewBaseline` for this test (removed after)."""

    def register(**attrs):
        return register_method(type("NewBaselineVariant", (NewBaseline,), attrs), replace=True)

    yield register
    unregister_method(NewBaseline.name)
