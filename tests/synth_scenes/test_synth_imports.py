"""The import graph of synth_scenes: acyclic, imports at the top, never reloc or envs."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import synth_scenes

PKG = Path(synth_scenes.__file__).parent
MODULES = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")
# the GL backend is another engineer's; its pyrender/OpenGL imports are deliberately deferred
DEFERRED_OK = {"gl", "render"}


def _project_imports(tree: ast.Module) -> set[str]:
    """synth_scenes submodules imported by a module (relative or absolute)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                if node.module:
                    found.add(node.module.split(".")[0])
                else:
                    found.update(a.name for a in node.names)
            elif node.module and node.module.startswith("synth_scenes."):
                found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("synth_scenes."))
    return found


def _module_level_imports(tree: ast.Module) -> set[str]:
    top = ast.Module(body=[n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))], type_ignores=[])
    return _project_imports(top)


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name in MODULES:
        tree = ast.parse((PKG / f"{name}.py").read_text())
        body = [n for n in tree.body if not (isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test))]
        graph[name] = _project_imports(ast.Module(body=body, type_ignores=[])) & set(MODULES)
    return graph


def test_every_project_import_is_at_module_level():
    for name in MODULES:
        tree = ast.parse((PKG / f"{name}.py").read_text())
        everywhere = _project_imports(tree) & set(MODULES)
        top = _module_level_imports(tree)
        typing_only = set()
        for n in tree.body:
            if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
                typing_only |= _project_imports(ast.Module(body=n.body, type_ignores=[]))
        assert everywhere <= top | typing_only, f"{name}.py imports {everywhere - top - typing_only} inside a function"


def test_import_graph_is_acyclic():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        if state.get(node) == 1:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(node) :] + [node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for dep in sorted(graph[node]):
            visit(dep, path + [node])
        state[node] = 2

    for name in MODULES:
        visit(name, [])


def test_only_gl_defers_heavy_imports():
    """Function-local imports elsewhere are optional heavy third-party ones, marked and explained."""
    for name in MODULES:
        if name in DEFERRED_OK:
            continue
        lines = (PKG / f"{name}.py").read_text().splitlines()
        tree = ast.parse("\n".join(lines))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    line = lines[node.lineno - 1]
                    where = f"{name}.py:{node.lineno}"
                    assert "noqa: PLC0415" in line, f"{where}: unmarked function-local import"
                    assert not _project_imports(ast.Module(body=[node], type_ignores=[])), f"{where}: project import"
                    k = node.lineno - 2  # the reason: after the noqa, or a comment above the import group
                    while k >= 0 and lines[k].strip().startswith(("import ", "from ")):
                        k -= 1
                    inline = line.split("noqa: PLC0415", 1)[1].strip(" -")
                    assert inline or lines[k].strip().startswith("#"), f"{where}: say why the import is deferred"


@pytest.mark.parametrize("module", ["synth_scenes"] + [f"synth_scenes.{m}" for m in MODULES])
def test_each_module_imports_alone_without_reloc_or_envs(module):
    code = (
        f"import importlib, json, sys; importlib.import_module({module!r}); "
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('reloc', 'envs'))))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads(res.stdout.strip().splitlines()[-1]) == []
