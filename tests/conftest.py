import os

import pytest
import torch

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("CVAE_RELOC_OFFLINE", "1")  # nothing may download during tests
torch.set_num_threads(max(1, int(os.environ.get("CVAE_RELOC_THREADS", "1"))))  # shared CI cores: 1 thread


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(0)


SLOW_TIERS = ("imports", "integration", "fuzz_long")
"""Test tiers outside the default run (pyproject's markers): a test marked with one is also ``slow``."""


@pytest.hookimpl(tryfirst=True)  # before -m deselects: ``-m "not slow"`` leaves every tier out
def pytest_collection_modifyitems(items):
    for item in items:
        if item.get_closest_marker("slow") is None and any(item.get_closest_marker(m) for m in SLOW_TIERS):
            item.add_marker(pytest.mark.slow)
