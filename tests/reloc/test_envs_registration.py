"""reloc.envs_registration: CVAEReloc-v0 without the name ``envs``, and a loud, actionable clash report.

The clash tests run fresh interpreters with a foreign ``envs`` first on ``sys.path`` (a project's own
root ``envs/``), or with a copy of this tree whose ``envs/__init__.py`` was overwritten (what
installing PyPI's ``envs`` after cvae-reloc does).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from reloc import CVAE, get_preset
from reloc.envs_registration import (
    PRIVATE_PACKAGE,
    diagnose_envs_name,
    load_envs_package,
    locate_envs_dir,
)
from synth_scenes import make_scene

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """An untrained tiny CVAE (these tests make envs, they do not judge them)."""
    torch.manual_seed(0)
    model = CVAE(get_preset("tiny").model)
    model.fit_data_stats(torch.as_tensor(make_scene("corridor", seed=0, landmarks=0).mapped_trajectory(16)))
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    meta = {"scene_config": {"family": "corridor", "params": {"landmarks": 0}, "seed": 0}, "image_size": 32}
    model.save(path, meta=meta)
    return path


def run(code: str, *, cwd: Path, pythonpath: list[Path], timeout: int = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in pythonpath)
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    env.setdefault("OMP_NUM_THREADS", "1")
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env
    )


def _make_and_step(checkpoint) -> str:
    return f"""
env = gym.make("CVAEReloc-v0", checkpoint=r"{checkpoint}", n_samples=4, m_samples=4)
env.reset(seed=0)
env.step(0)
assert type(env.unwrapped).__module__ == "{PRIVATE_PACKAGE}.cvae_reloc", type(env.unwrapped).__module__
vec = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="vector_entry_point",
                   checkpoint=r"{checkpoint}", n_samples=4, m_samples=4)
vec.reset(seed=0)
vec.step(np.array([0, 1]))
print("made")
"""


CLASH_PROLOGUE = """
import sys, warnings
import numpy as np
import gymnasium as gym
import envs
assert getattr(envs, "FOREIGN", False), envs.__file__
try:
    gym.make("CVAEReloc-v0")
    raise SystemExit("a foreign envs registered CVAEReloc-v0?")
except gym.error.NameNotFound:
    print("NameNotFound")  # what the user saw
from reloc.envs_registration import EnvsNameClash, register_envs
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    register_envs()
clash = [str(w.message) for w in caught if issubclass(w.category, EnvsNameClash)]
assert len(clash) == 1, [str(w.message) for w in caught]
print("CLASH:", clash[0])
assert getattr(sys.modules["envs"], "FOREIGN", False)  # the user's envs is left alone
"""


def test_a_foreign_envs_first_on_sys_path_is_reported_and_bypassed(tmp_path, checkpoint):
    foreign = tmp_path / "project" / "envs"
    foreign.mkdir(parents=True)
    (foreign / "__init__.py").write_text("FOREIGN = True  # someone else's envs\n")
    out = run(CLASH_PROLOGUE + _make_and_step(checkpoint), cwd=foreign.parent, pythonpath=[ROOT])
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert "NameNotFound" in out.stdout and "made" in out.stdout
    clash = next(line for line in out.stdout.splitlines() if line.startswith("CLASH:"))
    assert str(foreign.resolve()) in clash  # what was found
    assert f"not to cvae-reloc's envs at {ROOT / 'envs'}" in clash  # what it should be
    assert "NameNotFound" in clash and "Fix: rename or move that envs/" in clash  # why it matters, the fix
    assert "register_envs()" in clash


def test_an_overwritten_envs_init_is_reported_and_bypassed(tmp_path, checkpoint):
    site = tmp_path / "site"
    for pkg in ("reloc", "synth_scenes", "envs"):
        shutil.copytree(ROOT / pkg, site / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pt"))
    (site / "envs" / "__init__.py").write_text("FOREIGN = True  # envs 0.x from PyPI\n")
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    out = run(CLASH_PROLOGUE + _make_and_step(checkpoint), cwd=elsewhere, pythonpath=[site])
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    clash = next(line for line in out.stdout.splitlines() if line.startswith("CLASH:"))
    assert f"{site / 'envs' / '__init__.py'} is not cvae-reloc's: it was overwritten" in clash
    assert "pip uninstall envs && pip install --force-reinstall --no-deps cvae-reloc" in clash
    assert "made" in out.stdout


def test_module_entry_point_makes_the_env_from_a_fresh_interpreter_without_the_envs_name(tmp_path, checkpoint):
    code = f"""
import sys
import numpy as np
import gymnasium as gym
env = gym.make("reloc.envs_registration:CVAEReloc-v0", checkpoint=r"{checkpoint}", n_samples=4, m_samples=4)
env.reset(seed=0)
assert "envs" not in sys.modules, "the envs name was imported"
assert env.spec.max_episode_steps == 100 and env.spec.nondeterministic is False
v = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="async", vector_kwargs={{"context": "spawn"}},
                 checkpoint=r"{checkpoint}", n_samples=4, m_samples=4)
v.reset(seed=0)
v.step(np.array([0, 1]))
v.close()
print("ok")
"""
    out = run(code, cwd=tmp_path, pythonpath=[ROOT])
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ok" in out.stdout


def test_locate_load_and_diagnose_in_this_tree():
    assert locate_envs_dir() == (ROOT / "envs").resolve()
    pkg = load_envs_package()
    assert pkg.__name__ == PRIVATE_PACKAGE and load_envs_package() is pkg
    assert pkg.registration.ENV_ID == "CVAEReloc-v0"
    assert diagnose_envs_name() is None  # `envs` here is ours
