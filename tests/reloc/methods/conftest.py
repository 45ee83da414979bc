"""Every method test runs with one intra-op thread (see tests/reloc/conftest.py)."""

import pytest


@pytest.fixture(autouse=True)
def _one_thread(one_thread):
    yield
