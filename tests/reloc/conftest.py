"""Shared fixtures of the reloc tests: ``one_thread``, and ``scenes``, tiny synthetic scenes.

* ``scenes.latent(n, seed)``: raw "backbone features" (n, 256) = a smooth random embedding of a 3-d
  latent u in [0, 1]^3 plus a little noise, and poses that are smooth functions of u (camera centre
  = u metres, rotation about three axes). Nearby poses have similar features, as for real images.
* ``scenes.images(n, seed)``: 32 px uint8 images of three sinusoids whose phases are u, poses as above.
* ``scenes.noise_features`` / ``scenes.noise_images``: inputs far outside the training distribution.
* ``scenes.tiny(iterations, seed)``: the ``tiny`` preset (small_cnn, 32 px, MLP 3 x 64).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch

from reloc.config import get_preset
from reloc.geometry import make_pose, so3_exp
from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset

FEATURE_DIM = 256  # small_cnn
_W = torch.randn(FEATURE_DIM, 3, generator=torch.Generator().manual_seed(1234)) * 3
_B = torch.rand(FEATURE_DIM, generator=torch.Generator().manual_seed(1235)) * 2 * math.pi


def poses_of(u: torch.Tensor) -> torch.Tensor:
    R = so3_exp(torch.stack([0.3 * u[:, 1], 0.3 * u[:, 2], 1.0 * u[:, 0]], -1))
    return make_pose(R, u.clone())


def make_latent_scene(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, 3, generator=g)
    feats = torch.cos(u @ _W.T + _B) + 0.05 * torch.randn(n, FEATURE_DIM, generator=g)
    return feats, poses_of(u)


def make_image_scene(n: int, seed: int, size: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    u = torch.rand(n, 3, generator=torch.Generator().manual_seed(seed))
    yy, xx = torch.meshgrid(torch.linspace(0, 1, size), torch.linspace(0, 1, size), indexing="ij")
    a, b, c = (u[:, i, None, None] for i in range(3))
    img = torch.stack(
        [
            0.5 + 0.4 * torch.sin(2 * math.pi * (xx + a)),
            0.5 + 0.4 * torch.sin(2 * math.pi * (yy + b)),
            0.5 + 0.4 * torch.cos(2 * math.pi * (xx + yy) * (0.5 + c)),
        ],
        dim=-1,
    )
    return (img * 255).round().to(torch.uint8), poses_of(u)


def noise_features(n: int, seed: int, scale: float = 3.0) -> torch.Tensor:
    """Scaled Gaussian noise: features far outside the training distribution."""
    return scale * torch.randn(n, FEATURE_DIM, generator=torch.Generator().manual_seed(seed))


def noise_images(n: int, seed: int, size: int = 32) -> torch.Tensor:
    return (torch.rand(n, size, size, 3, generator=torch.Generator().manual_seed(seed)) * 255).to(torch.uint8)


def tiny(iterations: int = 300, seed: int = 0):
    """The ``tiny`` preset (small_cnn, 32 px, MLP 3 x 64): (ModelConfig, TrainConfig)."""
    preset = get_preset("tiny")
    return preset.model, preset.train.replace(iterations=iterations, log_every=100, seed=seed)


@pytest.fixture(scope="session")
def scenes():
    return SimpleNamespace(
        latent=make_latent_scene,
        images=make_image_scene,
        noise_features=noise_features,
        noise_images=noise_images,
        tiny=tiny,
        feature_dim=FEATURE_DIM,
    )


@pytest.fixture(scope="module")
def one_thread():
    """Tiny tensors: one intra-op thread is faster than two (and much faster on a busy machine).

    Use with ``pytestmark = pytest.mark.usefixtures("one_thread")``."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """{"train": 48 mapped frames, "test": 12, "yaw": levels 0 and 1.0 rad x 6, "light": scales 1.0 and 0.15 x 6}."""
    root = tmp_path_factory.mktemp("stage_data")
    specs = {
        "train": dict(split="train", frames=48, seed=0),
        "test": dict(split="test", frames=12, seed=1),
        "yaw": dict(split="ood", ood="yaw", levels=(0.0, 1.0), frames=6, seed=2),
        "light": dict(split="ood", ood="light", levels=(1.0, 0.15), frames=6, seed=3),
    }
    try:
        return {
            name: generate_dataset(GenerateConfig(family="corridor", size=32, out=root / name, progress=False, **kw))
            for name, kw in specs.items()
        }
    except RenderingUnavailable as e:  # pragma: no cover - machines without GL
        pytest.skip(str(e))
