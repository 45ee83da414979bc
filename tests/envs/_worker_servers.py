"""Servers for tests/envs/test_workers.py: importable by name in a spawned worker (not a test module)."""

import os

import torch


class Echo:
    """Answers 2 * x; "raise" raises, "exit" ends the process with code 3."""

    def setup(self):
        return {"pid": os.getpid(), "threads": torch.get_num_threads()}

    def __call__(self, request):
        if request == "raise":
            raise ValueError("a bad request")
        if request == "exit":
            os._exit(3)
        return 2 * request


class FailingSetup:
    def setup(self):
        raise RuntimeError("no model here")

    def __call__(self, request):  # never reached
        return request
