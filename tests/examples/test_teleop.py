"""examples/teleop.py: without a screen it refuses at once (exit 2, one line) instead of waiting for keys."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from envs.human import NO_SCREEN

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the no-screen case is Linux's (DISPLAY unset)")
def test_teleop_refuses_at_once_without_a_screen():
    pytest.importorskip("pygame")  # without it the refusal names the extra instead
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    res = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "teleop.py")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,  # it used to hang until killed
    )
    err = res.stderr.strip()
    assert res.returncode == 2, err
    assert err.splitlines() == [f"teleop.py: error: {NO_SCREEN}"]
