"""The import order inside bg_core, as an explicit ordered list of layers.

The house layer order: exceptions <- types <- elements <- graph <- causality <- equations <-
{simulate, arr} <- fsm, with io, examples and interop on top and nothing in the core
importing them; fileio is a leaf.  ``LAYERS`` below encodes the real layer of every
module of ``bg_core``, lowest first.  A module may import (at module level or inside a
function) only modules of its own layer or of lower ones; there is no import cycle among
bg_core modules; and no module imports another module's underscore names.  Everything is
read with :mod:`ast`, so nothing is imported to check it.

A new module fails :func:`test_every_module_has_a_layer` until it is added to ``LAYERS``.
An import that goes against the order but cannot be fixed yet is listed in
``EXCEPTIONS``, with the reason, instead of weakening the check.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: The layers of bg_core, lowest first: (name, modules).  Modules of one layer may
#: import each other (the cycle check still applies); a module may never import one of
#: a later layer.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # leaves: they import nothing from bg_core, and any module may use them
    ("leaves", ("bg_core._version", "bg_core.exceptions", "bg_core.fileio")),
    # where the shipped data live (the installed package or the checkout)
    ("resources", ("bg_core.resources",)),
    # named input limits and the checks that use them (files, TOML, simulation settings)
    ("limits", ("bg_core.limits",)),
    ("types", ("bg_core.types",)),
    ("elements", ("bg_core.elements",)),
    ("graph", ("bg_core.graph",)),
    ("causality", ("bg_core.causality",)),
    # state equations: the result type, its derivation from the bond graph, its views
    ("equation types", ("bg_core._equation_types",)),
    ("bond equations", ("bg_core._bond_equations", "bg_core._equation_views")),
    ("equations", ("bg_core.equations",)),
    # C sources of the compiled engine (text only, no imports from bg_core)
    ("c sources", ("bg_core._c_printer", "bg_core._c_driver_pack", "bg_core._c_driver_dopri5",
                   "bg_core._c_driver_rodas4", "bg_core._c_driver_entry")),
    # simulation: the reference path, then the compiled campaign path on top of it
    ("simulate", ("bg_core.simulate", "bg_core._codegen", "bg_core._batch_c")),
    ("batch parts", ("bg_core._batch_inputs", "bg_core._batch_result")),
    ("batch kernels", ("bg_core._batch_kernel", "bg_core._batch_reference",
                       "bg_core._batch_table")),
    ("batch", ("bg_core.batch", "bg_core.traction")),
    # diagnosis: operators <- relation model <- ranking <- structure <- diagnostic bond
    # graph <- ARRs <- FSM and sensor placement <- residual evaluation on data
    ("operators", ("bg_core._operators",)),
    ("relations", ("bg_core._relations",)),
    ("ranking", ("bg_core._ranking",)),
    ("structural", ("bg_core._structural",)),
    ("dbg", ("bg_core.dbg",)),
    ("arr types", ("bg_core._arr_types",)),
    ("arr", ("bg_core.arr",)),
    ("fsm", ("bg_core.fsm", "bg_core.placement")),
    # residual evaluation on data: evaluator <- data checks <- thresholds <- isolation
    ("residual evaluator", ("bg_core._residual_evaluator",)),
    ("residual data", ("bg_core._residual_data",)),
    ("thresholds", ("bg_core._thresholds",)),
    ("isolation", ("bg_core._isolation",)),
    ("residuals", ("bg_core.residuals",)),
    # window statistics of residuals: means, CUSUM/GLR, direction classes, estimates
    ("parameter estimates", ("bg_core.parameter_estimates",)),
    ("window tests", ("bg_core.window_tests",)),
    # pictures (matplotlib inside functions only): geometry <- rows <- layout <- drawing
    ("draw geometry", ("bg_core._draw_geometry", "bg_core._draw_canvas")),
    ("draw rows", ("bg_core._draw_rows", "bg_core._draw_signals")),
    ("draw layout", ("bg_core._draw_layout",)),
    ("draw", ("bg_core.draw",)),
    # on top, imported by nothing in the core: model files, shipped examples, bridges
    ("expressions", ("bg_core.expressions",)),
    ("model json", ("bg_core.model_json",)),
    ("io", ("bg_core.io",)),
    ("examples", ("bg_core.examples",)),
    ("interop", ("bg_core.interop", "bg_core.interop.fdt")),
    # the package itself (curated re-exports)
    ("package", ("bg_core",)),
)

#: Imports allowed against the order: (importer, imported) -> why.  Empty today: every
#: import of bg_core follows ``LAYERS``.
EXCEPTIONS: Mapping[tuple[str, str], str] = {}


# ----------------------------------------------------------------------------------
# The checker (pure functions over module sources, so that it can be tested itself)
# ----------------------------------------------------------------------------------


def module_sources(package: Path) -> dict[str, str]:
    """Module name to source text, for every ``.py`` file of a package folder."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path.read_text(encoding="utf-8")
    return out


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def imports(module: str, source: str, modules: Iterable[str]
            ) -> list[tuple[str, tuple[str, ...], int]]:
    """The package modules a module imports: (module, names taken from it, line).

    ``from pkg import sub`` is an import of the module ``pkg.sub`` when that is a module;
    relative imports are resolved; imports inside functions count.
    """
    known = set(modules)
    root = module.split(".")[0]
    is_pkg = any(k.startswith(f"{module}.") for k in known)
    out: list[tuple[str, tuple[str, ...], int]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == root:
                    out.append((a.name, (), node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            if target.split(".")[0] != root:
                continue
            names = []
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in known:
                    out.append((sub, (), node.lineno))
                else:
                    names.append(a.name)
            if names:
                out.append((target, tuple(names), node.lineno))
    return out


def private_attribute_uses(module: str, source: str, modules: Iterable[str]
                           ) -> list[tuple[str, str, int]]:
    """``alias._name`` where ``alias`` is another package module: (module, name, line)."""
    known = set(modules)
    tree = ast.parse(source)
    alias: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in known and a.asname:
                    alias[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for a in node.names:
                if f"{node.module}.{a.name}" in known:
                    alias[a.asname or a.name] = f"{node.module}.{a.name}"
    return [(alias[n.value.id], n.attr, n.lineno) for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
            and n.value.id in alias and alias[n.value.id] != module and _is_private(n.attr)]


def missing_from_table(sources: Mapping[str, str],
                       layers: Iterable[tuple[str, tuple[str, ...]]]) -> list[str]:
    """Modules of the package that no layer lists."""
    listed = {m for _, ms in layers for m in ms}
    return sorted(m for m in sources if m not in listed)


def layer_violations(sources: Mapping[str, str],
                     layers: Iterable[tuple[str, tuple[str, ...]]],
                     exceptions: Mapping[tuple[str, str], str]) -> list[str]:
    """Imports of a module of a later layer, as messages."""
    level = {m: (k, name) for k, (name, ms) in enumerate(layers) for m in ms}
    out = []
    for mod, src in sources.items():
        if mod not in level:
            continue
        for target, _, line in imports(mod, src, sources):
            if target not in level or (mod, target) in exceptions:
                continue
            if level[target][0] > level[mod][0]:
                out.append(f"{mod}:{line} (layer {level[mod][1]!r}) imports {target} "
                           f"(layer {level[target][1]!r}, higher)")
    return out


def import_cycles(sources: Mapping[str, str]) -> list[list[str]]:
    """The import cycles among the package modules (each as a module path)."""
    graph = {m: sorted({t for t, _, _ in imports(m, s, sources) if t in sources and t != m})
             for m, s in sources.items()}
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t):], t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


def private_imports(sources: Mapping[str, str]) -> list[str]:
    """Underscore names one module takes from another, as messages."""
    out = []
    for mod, src in sources.items():
        for target, names, line in imports(mod, src, sources):
            if target == mod:
                continue
            out.extend(f"{mod}:{line} imports {n} from {target}" for n in names
                       if _is_private(n))
        out.extend(f"{mod}:{line} uses {target}.{n}"
                   for target, n, line in private_attribute_uses(mod, src, sources))
    return out


# ----------------------------------------------------------------------------------
# bg_core as it is
# ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bg_core_sources() -> dict[str, str]:
    return module_sources(ROOT / "bg_core")


def test_every_module_has_a_layer(bg_core_sources):
    missing = missing_from_table(bg_core_sources, LAYERS)
    assert not missing, (
        f"bg_core module(s) {', '.join(missing)} have no layer: add each to LAYERS in "
        "tests/test_layers_bg_core.py, in the lowest layer above everything it imports")


def test_every_listed_module_exists(bg_core_sources):
    stale = sorted(m for _, ms in LAYERS for m in ms if m not in bg_core_sources)
    assert not stale, f"LAYERS lists module(s) that no longer exist: {', '.join(stale)}"


def test_no_module_is_listed_twice():
    listed = [m for _, ms in LAYERS for m in ms]
    assert len(listed) == len(set(listed)), sorted({m for m in listed if listed.count(m) > 1})


def test_imports_follow_the_layers(bg_core_sources):
    bad = layer_violations(bg_core_sources, LAYERS, EXCEPTIONS)
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_exceptions_are_still_needed(bg_core_sources):
    level = {m: k for k, (_, ms) in enumerate(LAYERS) for m in ms}
    for (mod, target), why in EXCEPTIONS.items():
        assert why, f"exception {mod} -> {target} gives no reason"
        taken = {t for t, _, _ in imports(mod, bg_core_sources.get(mod, ""), bg_core_sources)}
        assert target in taken and level[target] > level[mod], (
            f"{mod} no longer imports {target} against the order: remove the exception")


def test_no_import_cycle(bg_core_sources):
    cycles = import_cycles(bg_core_sources)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_no_module_imports_underscore_names_of_another(bg_core_sources):
    bad = private_imports(bg_core_sources)
    assert not bad, ("underscore names used across modules (give them a public, "
                     "documented name in the module that defines them):\n" + "\n".join(bad))


def test_style_order_of_the_core_is_kept():
    """The house layer order of the core appears in LAYERS in that order."""
    level = {m: k for k, (_, ms) in enumerate(LAYERS) for m in ms}
    chain = ["exceptions", "types", "elements", "graph", "causality", "equations"]
    ks = [level[f"bg_core.{m}"] for m in chain]
    assert all(a < b for a, b in zip(ks, ks[1:], strict=False)), ks
    for m in ("simulate", "arr"):
        assert level["bg_core.equations"] < level[f"bg_core.{m}"] < level["bg_core.fsm"]
    top = min(level[m] for m in ("bg_core.io", "bg_core.examples", "bg_core.interop"))
    core = ["bg_core.simulate", "bg_core.arr", "bg_core.fsm", "bg_core.residuals",
            "bg_core.batch", "bg_core.dbg", "bg_core.placement", "bg_core.draw"]
    assert all(level[m] < top for m in core)
    assert level["bg_core.fileio"] == 0


# ----------------------------------------------------------------------------------
# The checker finds what it should (a synthetic package)
# ----------------------------------------------------------------------------------

_FAKE = {
    "pkg": "",
    "pkg.low": "import math\n",
    "pkg._impl": "from pkg.low import math\n\ndef _helper():\n    return 1\n",
    "pkg.mid": "from pkg._impl import _helper\nfrom pkg import low\n",
    "pkg.high": "def f():\n    from pkg.mid import x\n    return x\n",
    "pkg.loop_a": "import pkg.loop_b\n",
    "pkg.loop_b": "from pkg import loop_a\n",
    "pkg.attr": "from pkg import _impl\n_impl._helper()\n",
}
_FAKE_LAYERS = (("low", ("pkg.low",)), ("impl", ("pkg._impl", "pkg.high")),
                ("mid", ("pkg.mid",)), ("loops", ("pkg.loop_a", "pkg.loop_b")))


def test_checker_reports_an_unlisted_module():
    assert missing_from_table(_FAKE, _FAKE_LAYERS) == ["pkg", "pkg.attr"]


def test_checker_reports_an_upward_import_inside_a_function():
    bad = layer_violations(_FAKE, _FAKE_LAYERS, {})
    assert bad == ["pkg.high:2 (layer 'impl') imports pkg.mid (layer 'mid', higher)"]
    assert layer_violations(_FAKE, _FAKE_LAYERS, {("pkg.high", "pkg.mid"): "why"}) == []


def test_checker_reports_a_cycle():
    assert import_cycles(_FAKE) == [["pkg.loop_a", "pkg.loop_b", "pkg.loop_a"]]


def test_checker_reports_underscore_names_but_not_private_modules():
    assert private_imports(_FAKE) == ["pkg.mid:1 imports _helper from pkg._impl",
                                      "pkg.attr:2 uses pkg._impl._helper"]
