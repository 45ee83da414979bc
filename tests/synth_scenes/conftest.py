"""Shared fixtures: one scene per family (built once) and a renderer that skips without GL."""

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from synth_scenes import RenderingUnavailable, get_renderer, make_scene  # noqa: E402

SIZE = 48


@pytest.fixture(scope="session")
def gl_ok():
    """Skip (with the RenderingUnavailable message) when no GL platform works."""
    try:
        r = get_renderer(8, 8)
        r.render(make_scene("room", decor_per_wall=0), np.eye(4) @ _at(0.0, 1.6, 0.0))
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    return True


def _at(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@pytest.fixture
def renderer(gl_ok):
    return get_renderer(SIZE, SIZE)


@pytest.fixture(scope="session")
def scenes():
    """Default landmark-free scenes, one per family."""
    return {name: make_scene(name) for name in ("corridor", "room", "hall")}


def _image_diff(a, b) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


@pytest.fixture
def image_diff():
    """Mean absolute difference of two uint8 images, in grey levels."""
    return _image_diff


@pytest.fixture(scope="session")
def tiny_dataset(gl_ok, tmp_path_factory):
    """A small generated dataset (corridor train, 6 frames, 32 px, with depth), read-only."""
    from synth_scenes import GenerateConfig, generate_dataset

    out = tmp_path_factory.mktemp("data") / "corridor_train"
    cfg = GenerateConfig(
        family="corridor",
        params={"landmarks": 2},
        split="train",
        frames=6,
        size=32,
        depth=True,
        seed=1,
        out=out,
        progress=False,
    )
    return cfg, generate_dataset(cfg)
