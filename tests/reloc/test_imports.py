"""The import graph: every module imports on its own in a fresh interpreter; reloc never imports envs;
imports of the project's own modules are at the top of each module (no cycles hidden inside functions)."""

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import reloc

ROOT = Path(reloc.__file__).resolve().parent.parent
MODULES = sorted(m.name for m in pkgutil.walk_packages([str(ROOT / "reloc")], prefix="reloc."))


def test_there_are_modules():
    assert {"reloc.registry", "reloc.methods.cvae", "reloc.benchmark.cell", "reloc.stages.evaluate"} <= set(MODULES)


def _fresh_import(modules: list[str]) -> subprocess.CompletedProcess:
    code = (
        f"import sys, importlib\nfor m in {modules!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m == 'envs' or m.startswith('envs.'))\n"
        "print('ENVS', bad); sys.exit(1 if bad else 0)"
    )
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_every_module_imports_in_a_fresh_interpreter_and_never_imports_envs():
    r = _fresh_import(MODULES)
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]


@pytest.mark.imports
@pytest.mark.parametrize("module", MODULES)
def test_each_module_imports_alone(module):
    r = _fresh_import([module])
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]


PROJECT = ("reloc", "synth_scenes", "envs")

LAZY_LOADERS = {"reloc/__init__.py", "reloc/registry.py", "reloc/cli.py", "reloc/envs_registration.py"}
"""Modules that load project modules by name on purpose (PEP 562 exports, the registry's built-in methods,
the command line whose --help must not wait for torch, the env registration), and the CLI's commands."""


def _local_project_imports(path: Path) -> list[tuple[int, str]]:
    """Import statements of project modules below the top level, and (outside :data:`LAZY_LOADERS`)
    calls with a project module's dotted name as their first argument (``importlib.import_module(...)``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = set(map(id, tree.body))
    rel = path.relative_to(ROOT).as_posix()
    lazy_ok = rel in LAZY_LOADERS or rel.startswith("reloc/commands/")
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top:
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            if any(n.split(".")[0] in PROJECT for n in names):
                out.append((node.lineno, names[0]))
        elif isinstance(node, ast.Call) and not lazy_ok and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and arg.value.split(".")[0] in PROJECT:
                if "." in arg.value and " " not in arg.value:
                    out.append((node.lineno, arg.value))
    return out


def test_project_imports_are_at_the_top():
    offenders = {
        str(p.relative_to(ROOT)): hits
        for p in sorted((ROOT / "reloc").rglob("*.py"))
        if (hits := _local_project_imports(p))
    }
    assert not offenders, offenders
