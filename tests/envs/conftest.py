import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.cvae_reloc import CVAERelocEnv
from reloc import CVAE, get_preset
from reloc.diagnostics import LatentCollapseWarning
from reloc.runtime import extract_features
from reloc.training import train_model
from synth_scenes import RenderingUnavailable, get_renderer, make_scene

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # render_mode="human" without a screen (pygame)
TINY = {"n_samples": 8, "m_samples": 8}


def _gl_or_skip():
    T = np.eye(4)
    T[:3, 3] = (0.0, 1.5, -5.0)
    try:
        get_renderer(16, 16).render(make_scene("corridor", seed=0), T)
    except RenderingUnavailable as e:  # pragma: no cover - machines without GL
        pytest.skip(str(e))


@pytest.fixture(scope="session")
def gl():
    """Skip where off-screen GL is unavailable."""
    _gl_or_skip()


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A small, quickly trained CVAE on 32 px corridor views (not the bundled one): API tests."""
    _gl_or_skip()
    scene = make_scene("corridor", seed=0, landmarks=0)
    T = scene.mapped_trajectory(96, np.random.default_rng(0))
    imgs = get_renderer(32, 32).render_many(scene, T)
    preset = get_preset("tiny")
    torch.manual_seed(0)
    model = CVAE(preset.model)
    raw = extract_features(model, imgs)
    with warnings.catch_warnings():  # 60 iterations do not learn the latent: API tests need no more
        warnings.simplefilter("ignore", LatentCollapseWarning)
        train_model(
            model, torch.as_tensor(T), raw_features=raw, cfg=preset.train.replace(iterations=60), progress=False
        )
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    meta = {
        "scene_config": {"family": "corridor", "params": {"landmarks": 0}, "seed": 0, "lighting": "default"},
        "image_size": 32,
        "yfov_deg": 70.0,
        "uncertainty_reference": {"p90_mapped": 1e9},
    }
    model.save(path, meta=meta)
    return path


@pytest.fixture
def make_env(tiny_checkpoint):
    """CVAERelocEnv(checkpoint=tiny, n_samples=8, m_samples=8, **kw), closed after the test."""
    made = []

    def make(**kw):
        env = CVAERelocEnv(checkpoint=tiny_checkpoint, **{**TINY, **kw})
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture(scope="session")
def tiny_kwargs(tiny_checkpoint):
    """Keyword arguments of a fast env on the tiny checkpoint."""
    return {"checkpoint": str(tiny_checkpoint), **TINY}


@pytest.fixture(scope="session")
def run_py():
    """``run_py(code, cwd=None, env_vars=None, timeout=300)``: code in a fresh interpreter."""
    return run_python


def run_python(code: str, *, cwd=None, env_vars=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (this repository importable) and return the result."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    env.setdefault("OMP_NUM_THREADS", "1")
    env.update(env_vars or {})
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env
    )


def _process_ended(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie waiting to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.fixture(scope="session")
def process_ended():
    """``process_ended(pid)``: whether that process has ended (from ``/proc``)."""
    return _process_ended
