import numpy as np
import pytest
import torch


def _gl_or_skip():
    from synth_scenes import RenderingUnavailable, get_renderer, make_scene

    try:
        get_renderer(16, 16).render(make_scene("corridor", seed=0), np.eye(4) @ _start())
    except RenderingUnavailable as e:  # pragma: no cover - machines without GL
        pytest.skip(str(e))


def _start():
    T = np.eye(4)
    T[:3, 3] = (0.0, 1.5, -5.0)
    return T


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A small, quickly trained CVAE on 32 px corridor views (not the bundled one): API tests."""
    _gl_or_skip()
    from reloc import CVAE, get_preset
    from reloc.train import extract_features, train_cvae
    from synth_scenes import get_renderer, make_scene

    scene = make_scene("corridor", seed=0, landmarks=0)
    T = scene.mapped_trajectory(96, np.random.default_rng(0))
    imgs = get_renderer(32, 32).render_many(scene, T)
    preset = get_preset("tiny")
    torch.manual_seed(0)
    model = CVAE(preset.model)
    raw = extract_features(model, imgs)
    train_cvae(model, torch.as_tensor(T), raw_features=raw, cfg=preset.train.replace(iterations=60), progress=False)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    meta = {
        "scene_config": {"family": "corridor", "params": {"landmarks": 0}, "seed": 0, "lighting": "default"},
        "image_size": 32,
        "yfov_deg": 70.0,
        "uncertainty_reference": {"p90_mapped": 1e9},
    }
    model.save(path, meta=meta)
    return path
