"""Tiny rendered corridor datasets for the stage tests (32 px, a few frames each), built once per session."""

import pytest

from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset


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
