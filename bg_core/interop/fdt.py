"""Export to the Fault Diagnosis Toolbox and its structural analyses.

The relations of a :class:`~bg_core.dbg.DiagnosticBondGraph` are written in the toolbox's
symbolic model format: unknown variables ``x`` (bond variables, storage states, unknown
inputs, and one derivative variable ``d<state>`` per storage state, tied to its state by a
``DiffConstraint``), known variables ``z`` (sensors, known inputs), and one fault variable
per fault candidate (parameter, input or sensor), added to every relation the candidate
appears in.  The toolbox then gives the structural detectability and single-fault
isolability in derivative, integral or mixed causality, against which the ARRs and signature
matrices of :mod:`bg_core.arr` and :mod:`bg_core.fsm` are checked.

The toolbox is optional (a test dependency); it is imported inside the functions that need
it, and it imports matplotlib.

References
----------
.. [1] E. Frisk, M. Krysander, D. Jung, "A toolbox for analysis and design of model based
   diagnosis systems for large scale models", IFAC World Congress 2017.
.. [2] E. Frisk, A. Bregon, J. Aslund, M. Krysander, B. Pulido, G. Biswas, "Diagnosability
   analysis considering causal interpretations for differential constraints", *IEEE Trans.
   SMC-A* 42(5) (2012) 1216-1229.
"""

from __future__ import annotations

import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy

from bg_core.dbg import D, DiagnosticBondGraph, fault_order
from bg_core.fileio import readonly

__all__ = ["FdtExport", "FdtAnalysis", "to_fdt", "fdt_model", "fdt_analysis",
           "isolability_from_fsm"]


@dataclass(frozen=True, eq=False)
class FdtExport:
    """A diagnostic model in the Fault Diagnosis Toolbox's symbolic format.

    Parameters
    ----------
    name : str
        Model name.
    model_def : dict
        The toolbox's model definition (``type``, ``x``, ``f``, ``z``, ``parameters``,
        ``rels``), ready for ``faultdiagnosistoolbox.DiagnosisModel``.
    faults : tuple of str
        Our fault names, in the order of ``model_def["f"]``.
    names : mapping of str to str
        Our symbol names to the toolbox's (sanitised) names.
    relations : tuple of str
        Our relation identifier of each toolbox relation (``<state>:diff`` for the added
        differential constraints).
    """

    name: str
    model_def: dict[str, Any]
    faults: tuple[str, ...]
    names: Mapping[str, str]
    relations: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class FdtAnalysis:
    """The toolbox's structural analysis of an exported model.

    Parameters
    ----------
    causality : str
        ``"mixed"``, ``"der"`` or ``"int"``.
    faults : tuple of str
        Our fault names (rows and columns of ``im``).
    detectable : tuple of str
        Structurally detectable faults in that causality.
    im : numpy.ndarray
        Isolability matrix, ``im[i, j] = 1`` if fault ``i`` cannot be isolated from
        fault ``j`` (read-only).
    redundancy : int
        Structural redundancy of the exported model.
    seconds : float
        Wall time of the toolbox's detectability and isolability analyses.
    """

    causality: str
    faults: tuple[str, ...]
    detectable: tuple[str, ...]
    im: np.ndarray
    redundancy: int
    seconds: float


def _safe(name: str, taken: set[str]) -> str:
    base = re.sub(r"[^0-9A-Za-z_]", "_", name)
    if not base or base[0].isdigit():
        base = f"v_{base}"
    out, k = base, 1
    while out in taken:
        k += 1
        out = f"{base}_{k}"
    taken.add(out)
    return out


def to_fdt(dbg: DiagnosticBondGraph, *, faults: Sequence[str] | None = None) -> FdtExport:
    """Export the diagnostic relations in the Fault Diagnosis Toolbox's format.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.
    faults : sequence of str, optional
        Fault candidates to declare (default: all, as the fault signature matrix has).

    Returns
    -------
    FdtExport
        The model definition and the name maps; no toolbox import is needed for this.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> ex = to_fdt(diagnostic_bond_graph(load_example("dc_motor")))
    >>> len(ex.model_def["rels"]), ex.model_def["z"]
    (16, ['i_a', 'w', 'U', 'TL'])
    """
    taken: set[str] = set()
    names: dict[str, str] = {}

    def nm(n: str) -> str:
        if n not in names:
            names[n] = _safe(n, taken)
        return names[n]

    fault_rel = dbg.fault_relations()
    order = [f for f in fault_order(dbg) if f in fault_rel]
    chosen = order if faults is None else list(faults)
    unknown_faults = [f for f in chosen if f not in fault_rel]
    if unknown_faults:
        raise KeyError(f"{unknown_faults[0]!r} is not a fault candidate of {dbg.name!r}")
    sensors = [s.name for s in dbg.sensors]
    z = [nm(s) for s in (*sensors, *dbg.known_inputs)]
    params = [nm(p) for p in dbg.bg.parameters]
    x = [nm(v) for v in dbg.variables]
    fsyms = {f: sympy.Symbol(nm(f"f_{f}")) for f in chosen}
    rels: list[Any] = []
    rel_ids: list[str] = []
    dvars: list[str] = []
    for r in dbg.relations:
        rep = {s: sympy.Symbol(nm(s.name)) for s in r.expr.free_symbols}
        expr = r.expr
        diff: tuple[str, str] | None = None
        if expr.has(D):
            (datom,) = expr.atoms(D)
            state = datom.args[0].name
            dname = nm(f"d{state}")
            dvars.append(dname)
            expr = expr.xreplace({datom: sympy.Symbol(dname)})
            diff = (dname, nm(state))
        expr = expr.xreplace(rep)
        for f in r.faults:
            if f in fsyms:
                expr = expr + fsyms[f]
        rels.append(expr)
        rel_ids.append(r.id)
        if diff is not None:
            rels.append([diff[0], diff[1], "diff"])
            rel_ids.append(f"{r.owner}:{diff[1]}:diff")
    model_def = {"type": "Symbolic", "x": [*x, *dvars], "f": [fsyms[f].name for f in chosen],
                 "z": z, "parameters": params, "rels": rels}
    return FdtExport(dbg.name, model_def, tuple(chosen), MappingProxyType(dict(names)),
                     tuple(rel_ids))


def fdt_model(export: FdtExport) -> Any:
    """Build the toolbox's ``DiagnosisModel`` from an export.

    Parameters
    ----------
    export : FdtExport
        From :func:`to_fdt`.

    Returns
    -------
    faultdiagnosistoolbox.DiagnosisModel
        The toolbox model.

    Raises
    ------
    ImportError
        If the toolbox is not installed.
    """
    try:
        import faultdiagnosistoolbox as fdt
    except ImportError as err:  # pragma: no cover
        raise ImportError("the Fault Diagnosis Toolbox is needed for this cross-check "
                          "(pip install faultdiagnosistoolbox)") from err
    return fdt.DiagnosisModel(export.model_def, name=export.name)


def fdt_analysis(export: FdtExport, causality: str = "mixed", *, model: Any = None
                 ) -> FdtAnalysis:
    """The toolbox's structural detectability and isolability of an exported model.

    Parameters
    ----------
    export : FdtExport
        From :func:`to_fdt`.
    causality : str
        ``"mixed"``, ``"der"`` (derivative causality: differentiation of known signals
        only) or ``"int"`` (integration only).
    model : faultdiagnosistoolbox.DiagnosisModel, optional
        A model already built from ``export`` (saves rebuilding it).

    Returns
    -------
    FdtAnalysis
        Detectable faults and the isolability matrix, with the analysis time.

    Raises
    ------
    ValueError
        On an unknown causality.
    ImportError
        If the toolbox is not installed.
    """
    if causality not in ("mixed", "der", "int"):
        raise ValueError(f"causality must be 'mixed', 'der' or 'int', found {causality!r}")
    from faultdiagnosistoolbox import dmperm

    mdl = fdt_model(export) if model is None else model
    t0 = time.perf_counter()
    mplus = set(int(i) for i in dmperm.Mplus(mdl.X, causality=causality))
    im = np.asarray(mdl.IsolabilityAnalysis(causality=causality), dtype=np.int64)
    seconds = time.perf_counter() - t0
    det = tuple(f for k, f in enumerate(export.faults)
                if any(int(e) in mplus for e in np.flatnonzero(mdl.F[:, k])))
    im = readonly(im, copy=False)
    return FdtAnalysis(causality, export.faults, det, im, int(mdl.Redundancy()), seconds)


def isolability_from_fsm(fsm: Any, faults: Sequence[str]) -> np.ndarray:
    """Our isolability matrix restricted and ordered as ``faults`` (toolbox convention).

    Parameters
    ----------
    fsm : FaultSignatureMatrix
        A fault-level signature matrix.
    faults : sequence of str
        Fault order (for example ``FdtAnalysis.faults``).

    Returns
    -------
    numpy.ndarray
        ``im[i, j] = 1`` if fault ``i`` cannot be isolated from fault ``j``.
    """
    idx = [fsm.faults.index(f) for f in faults]
    full = fsm.isolability_matrix()
    return np.asarray(full[np.ix_(idx, idx)])
