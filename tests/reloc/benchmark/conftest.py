"""A tiny benchmark configuration (32 px, few frames and iterations) for the benchmark's tests."""

import pytest

from reloc.benchmark import BenchmarkConfig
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
