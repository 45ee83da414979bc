import os

import pytest
import torch

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("CVAE_RELOC_OFFLINE", "1")  # nothing may download during tests
torch.set_num_threads(max(1, int(os.environ.get("CVAE_RELOC_THREADS", "1"))))  # shared CI cores: 1 thread


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(0)
