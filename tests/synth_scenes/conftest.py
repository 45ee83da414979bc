"""Shared fixtures: one scene per family (built once) and a renderer that skips without GL."""

import os
import tempfile
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset, get_renderer, make_scene  # noqa: E402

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


def _tree_bytes(root) -> dict:
    """{relative path: bytes} of every file under ``root`` (a dataset compared byte for byte)."""
    root = Path(root)
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def tree_bytes():
    return _tree_bytes


def _unwritable_dir(tmp_path):
    """A directory this process cannot create files in, or None (root ignores permission bits)."""
    candidates = []
    if os.geteuid() != 0:
        d = tmp_path / "readonly"
        d.mkdir()
        d.chmod(0o500)
        candidates.append(d)
    candidates.append(Path("/sys"))  # read-only for everyone, root included, on Linux
    for d in candidates:
        try:
            fd, p = tempfile.mkstemp(dir=d)
        except OSError:
            return d
        os.close(fd)
        os.unlink(p)
    return None


@pytest.fixture
def unwritable_dir(tmp_path):
    d = _unwritable_dir(tmp_path)
    if d is None:
        pytest.skip("no unwritable directory available here")
    yield d
    if d.is_relative_to(tmp_path):
        d.chmod(0o700)
