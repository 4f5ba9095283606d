"""The import order inside prognosis, as an explicit table of layers.

Each module may import (at module level or inside a function) only modules of its own
layer or of a lower one; the module graph has no cycle; no module imports another
module's underscore names.  Every module of the package must be in the table: a new
module fails ``test_every_module_is_in_the_table`` until it is added to the layer it
belongs to.  Known departures of today's code are listed in ``EXCEPTIONS`` and
``UNDERSCORE_EXCEPTIONS``, each with its reason, rather than weakening the checks.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "prognosis"

#: Lowest layer first.  Module names are relative to ``prognosis`` ("" is the package).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("package", ("", "exceptions")),
    # degradation laws (the catalogue parses them), RUL filters and prognostic metrics
    ("degradation", ("degradation", "rul", "prognostic_metrics")),
    ("structure", ("structure",)),
    ("catalogue", ("catalogue_values", "catalogue")),
    # campaigns: values and storage, then building, workers, running and reading them
    ("campaign values and store",
     ("_campaign_values", "_campaign_rows", "_campaign_store", "_campaign_lifeline",
      "_campaign_forkserver")),
    ("campaign building", ("_campaign_build", "_campaign_workers")),
    ("campaign running", ("_campaign_read", "_campaign_run", "campaign")),
    ("campaign specification", ("spec_values", "campaign_spec")),
    ("evaluator", ("calibration", "_model_setup", "_scenario_batch", "nominal_calibration",
                   "evaluator", "_preload")),
    ("propagation DAG", ("dag", "dag_views", "propagation")),
    ("network container and files", ("network_model", "network_files")),
    ("network: the only pgmpy importer", ("network",)),
    # learning builds networks (network.build_prognosis_network, fit_tabular_cpds), so
    # it sits above the adapter; noisy_or needs the structure only.
    ("learning", ("noisy_or", "learning")),
    # root priors for a horizon: laws, health histories and rates into a new network
    ("horizon priors", ("horizon_priors",)),
    ("inference", ("evidence", "engines", "mpe", "paths", "batch", "inference")),
    # fleet logs streamed through the batch posteriors, and the maintenance list
    ("fleet", ("fleet", "fleet_report")),
    ("accuracy", ("accuracy_report", "accuracy_plots", "accuracy")),
    ("monitoring", ("monitoring",)),
    ("report figures and rendering", ("_report_figures", "report_render")),
    ("report data and folder", ("report_data", "report_folder")),
    ("report", ("report",)),
    ("pipeline", ("diagnosis_system", "pipeline")),
    ("cli", ("cli._common", "cli._model", "cli._diagnosis", "cli._query", "cli._campaign",
             "cli._prognosis", "cli._rul", "cli", "__main__")),
)

#: (importer, imported) pairs allowed against the layer order, with the reason.
EXCEPTIONS: dict[tuple[str, str], str] = {}

#: (importer, imported module, name) underscore imports of today's code, to be made
#: public names by the owners of these modules.
UNDERSCORE_EXCEPTIONS: dict[tuple[str, str, str], str] = {}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _rank() -> dict[str, int]:
    rank: dict[str, int] = {}
    for i, (_, names) in enumerate(LAYERS):
        for name in names:
            assert name not in rank, f"module {name!r} is listed in two layers"
            rank[name] = i
    return rank


def _imports(path: Path, known: set[str]) -> list[tuple[str, str | None, int]]:
    """(imported module, imported name or None, line) for every prognosis import."""
    out: list[tuple[str, str | None, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "prognosis" or alias.name.startswith("prognosis."):
                    out.append((alias.name.removeprefix("prognosis").lstrip("."), None,
                                node.lineno))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module != "prognosis" and not node.module.startswith("prognosis."):
                continue
            module = node.module.removeprefix("prognosis").lstrip(".")
            for alias in node.names:
                sub = f"{module}.{alias.name}" if module else alias.name
                if sub in known:  # `from prognosis import engines`: a module
                    out.append((sub, None, node.lineno))
                else:
                    out.append((module, alias.name, node.lineno))
    return out


def test_every_module_is_in_the_table():
    rank = _rank()
    missing = sorted(set(_modules()) - set(rank))
    assert not missing, (
        f"prognosis modules missing from LAYERS in {Path(__file__).name}: {missing}; add "
        "each to the layer it belongs to (it may import only its own and lower layers)"
    )
    gone = sorted(set(rank) - set(_modules()))
    assert not gone, f"LAYERS names modules that do not exist: {gone}"


def test_imports_follow_the_layers():
    rank = _rank()
    modules = _modules()
    bad = []
    for name, path in modules.items():
        if name not in rank:
            continue  # reported by test_every_module_is_in_the_table
        for target, _, line in _imports(path, set(modules)):
            if target == name or target not in rank:
                continue
            if rank[target] > rank[name] and (name, target) not in EXCEPTIONS:
                bad.append(f"prognosis/{path.relative_to(PACKAGE)}:{line} ({LAYERS[rank[name]][0]})"
                           f" imports {target or 'prognosis'} ({LAYERS[rank[target]][0]})")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_the_module_graph_has_no_cycle():
    modules = _modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        for target, _, _ in _imports(path, set(modules)):
            if target != name and target in modules:
                graph.add_edge(name, target)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, f"import cycles: {cycles[:3]}"


def test_no_cross_module_underscore_imports():
    modules = _modules()
    bad = []
    for name, path in modules.items():
        for target, imported, line in _imports(path, set(modules)):
            if imported is None or not imported.startswith("_") or target == name:
                continue
            if imported.startswith("__"):  # __version__ and the like
                continue
            if (name, target, imported) not in UNDERSCORE_EXCEPTIONS:
                bad.append(f"prognosis/{path.relative_to(PACKAGE)}:{line} imports {imported} "
                           f"from {target or 'prognosis'}")
    assert not bad, "underscore names imported across modules:\n" + "\n".join(bad)


def test_exceptions_are_still_needed():
    """A recorded exception that the code no longer needs must be removed."""
    modules = _modules()
    rank = _rank()
    for (importer, target), _ in EXCEPTIONS.items():
        found = any(t == target for t, _, _ in _imports(modules[importer], set(modules)))
        assert found and rank[target] > rank[importer], (importer, target)
    for (importer, target, name), _ in UNDERSCORE_EXCEPTIONS.items():
        assert (target, name) in {(t, n) for t, n, _ in _imports(modules[importer],
                                                                  set(modules))}, \
            f"UNDERSCORE_EXCEPTIONS lists {importer} <- {target}.{name}, which is gone"


@pytest.mark.parametrize(("source", "message"), [
    ("from prognosis.report import write_report\n", "imports report"),
    ("def f():\n    from prognosis.pipeline import run_main_job\n", "imports pipeline"),
])
def test_the_check_sees_upward_imports(tmp_path, monkeypatch, source, message):
    """The check itself: an upward import, module level or in a function, is reported."""
    fake = tmp_path / "prognosis"
    for path in _modules().values():
        target = fake / path.relative_to(PACKAGE)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text("")
    (fake / "structure.py").write_text(source)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    with pytest.raises(AssertionError, match=message):
        test_imports_follow_the_layers()
