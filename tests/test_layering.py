"""House rules checked by tests: import direction, lazy heavy imports, one pgmpy adapter,
no eval of model text, public names documented."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _modules(pkg):
    mod = importlib.import_module(pkg)
    yield mod
    for info in pkgutil.walk_packages(mod.__path__, prefix=f"{pkg}."):
        yield importlib.import_module(info.name)


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


def test_bg_core_never_imports_prognosis():
    for path in (ROOT / "bg_core").rglob("*.py"):
        for name in _imports(path):
            assert not name.startswith("prognosis"), f"{path} imports {name}"


def test_pgmpy_only_in_the_adapter():
    users = sorted(str(p.relative_to(ROOT)) for base in ("bg_core", "prognosis")
                   for p in (ROOT / base).rglob("*.py")
                   if any(n.split(".")[0] == "pgmpy" for n in _imports(p)))
    assert users in ([], ["prognosis/network.py"]), users


def test_no_eval_or_exec_in_library_code():
    for base in ("bg_core", "prognosis"):
        for path in (ROOT / base).rglob("*.py"):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                    assert node.func.id not in ("eval", "exec"), f"{path}:{node.lineno}"
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                    assert node.func.attr not in ("sympify", "parse_expr"), \
                        f"{path}:{node.lineno} calls {node.func.attr} (model text is data)"


def test_import_bg_core_is_light():
    code = ("import sys, bg_core, bg_core.io, bg_core.simulate, bg_core.causality, "
            "bg_core.equations\n"
            "heavy = [m for m in ('pandas', 'pgmpy', 'matplotlib', 'pyagrum') if m in sys.modules]\n"
            "print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"importing bg_core pulled in: {out}"


@pytest.mark.parametrize("pkg", ["bg_core", "prognosis"])
def test_all_names_exist_and_are_documented(pkg):
    for mod in _modules(pkg):
        if mod.__name__.split(".")[-1].startswith("_") and not mod.__name__.endswith("__init__"):
            continue
        names = getattr(mod, "__all__", None)
        assert names is not None, f"{mod.__name__} has no __all__"
        for name in names:
            assert hasattr(mod, name), f"{mod.__name__}.__all__ names missing {name!r}"
            obj = getattr(mod, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                assert inspect.getdoc(obj), f"{mod.__name__}.{name} has no docstring"
                if inspect.isfunction(obj):
                    params = [p for p in inspect.signature(obj).parameters
                              if p not in ("self", "cls")]
                    doc = inspect.getdoc(obj)
                    if params and "Parameters" not in doc:
                        pytest.fail(f"{mod.__name__}.{name}: docstring has no Parameters")
