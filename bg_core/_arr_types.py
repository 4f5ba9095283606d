"""The ARR result types: one analytical redundancy relation, a set of them, and LaTeX.

:class:`ARR` is one relation ``expr = 0`` in known signals with its signature and
support; :class:`ARRSet` is the read-only sequence :func:`bg_core.arr.derive_arrs` and
:func:`bg_core.arr.extended_arrs` return.  Both are re-exported by :mod:`bg_core.arr`.

References
----------
.. [1] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision: A Bond Graph
   Approach*, Springer 2008, ch. 5 (ARRs and their fault signatures).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

import sympy

from bg_core._ranking import Observer
from bg_core.dbg import DiagnosticBondGraph

__all__ = ["ARR", "ARRSet", "arr_latex"]


@dataclass(frozen=True, slots=True)
class ARR:
    """One analytical redundancy relation, ``expr = 0`` on fault-free data.

    Parameters
    ----------
    name : str
        ``ARR_<owner>`` for the base set (the junction or element of the residual sink),
        ``MSO<k>_<owner>`` for the extended set.
    expr : sympy.Expr
        The relation in known signals, with :class:`D` and :class:`Int` operators.
    source : str
        The junction, element or sensor whose relation is the residual sink.
    relation : str
        Identifier of that relation (``j_a:balance``).
    sensors, inputs, parameters : tuple of str
        Measured signals, known inputs and parameters in ``expr``.
    faults : tuple of str
        Signature (Samantaray & Ould Bouamama 2008): the fault candidates (parameters, known inputs,
        sensors) that appear in the ARR after elimination, including in the dynamics of
        the observers it uses.
    support : tuple of str
        The relations used (the residual sink and every relation on its causal paths).
    elements : tuple of str
        Junctions, elements and sensors those relations belong to.
    initial : tuple of str
        Initial values of integrated storage states that ``expr`` needs.
    causality : str
        ``algebraic``, ``derivative``, ``integral`` or ``mixed`` (both operators).
    unknowns : tuple of str
        For an incomplete relation, the variables that could not be eliminated.
    observers : tuple of str
        Names of the observers (numerically integrated storage states, see
        :class:`~bg_core.dbg.Observer`) whose states ``expr`` uses.
    derivative_order : int
        Highest order of time derivative of measured signals the ARR needs (nested
        ``D``).  Each order amplifies measurement noise: ARRs of order 3 or more are
        rarely usable on sampled data.
    structural_faults : tuple of str
        Structural signature: the fault candidates of every relation used to derive the
        ARR (what structural analysis, such as the Fault Diagnosis Toolbox's, sees).  It
        contains ``faults``; it is larger where a parameter cancels out, as the
        inductances do from an induction motor's torque written in stator flux and
        current.
    """

    name: str
    expr: sympy.Expr
    source: str
    relation: str
    sensors: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    faults: tuple[str, ...]
    support: tuple[str, ...]
    elements: tuple[str, ...]
    initial: tuple[str, ...]
    causality: str
    unknowns: tuple[str, ...] = ()
    observers: tuple[str, ...] = ()
    derivative_order: int = 0
    structural_faults: tuple[str, ...] = ()

    def text(self) -> str:
        """The relation as text, ``<expr>``; the ARR is ``text = 0``.

        Returns
        -------
        str
            ``str(expr)`` with ``D(x)`` for dx/dt and ``Int(x)`` for the integral.
        """
        return str(self.expr)

    def latex(self) -> str:
        """The relation in LaTeX, ``<expr> = 0``.

        Returns
        -------
        str
            LaTeX source.
        """
        return arr_latex(self)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description.

        Returns
        -------
        dict
            ``name``, ``expression``, ``sensors``, ``parameters`` and the other fields.
        """
        return {
            "name": self.name, "expression": self.text(), "sensors": list(self.sensors),
            "parameters": list(self.parameters), "inputs": list(self.inputs),
            "source": self.source, "relation": self.relation, "faults": list(self.faults),
            "structural_faults": list(self.structural_faults),
            "causality": self.causality, "initial": list(self.initial),
            "latex": self.latex(), "unknowns": list(self.unknowns),
            "observers": list(self.observers), "derivative_order": self.derivative_order,
        }


@dataclass(frozen=True, eq=False)
class ARRSet(Sequence[ARR]):
    """A set of ARRs derived from one diagnostic bond graph (a read-only sequence).

    Parameters
    ----------
    model : str
        Model name.
    arrs : tuple of ARR
        The complete ARRs, in model order of their residual sinks.
    kind : str
        ``"base"`` or ``"extended"``.
    causality : str
        ``"mixed"`` (derivative preferred, integrals and observers where needed) or
        ``"derivative"`` (no integral).
    structural_redundancy : int
        The structural redundancy of the model with these sensors.
    incomplete : tuple of ARR
        Candidate relations whose unknowns could not all be eliminated (their
        ``unknowns`` say which); they are not residuals.
    unresolved : tuple of str
        Variables of the model that no propagation computes.
    skipped : int
        Extended sets only: MSO sets for which no residual was realised in this
        causality.
    dbg : DiagnosticBondGraph
        The diagnostic bond graph they come from.
    observers : tuple of Observer
        The observers the ARRs use, with their rates in known signals and observer
        states (integrated by :mod:`bg_core.residuals`).
    """

    model: str
    arrs: tuple[ARR, ...]
    kind: str
    causality: str
    structural_redundancy: int
    incomplete: tuple[ARR, ...]
    unresolved: tuple[str, ...]
    skipped: int
    dbg: DiagnosticBondGraph
    observers: tuple[Observer, ...] = ()

    def __len__(self) -> int:  # noqa: D105
        return len(self.arrs)

    @overload
    def __getitem__(self, key: int | str) -> ARR: ...

    @overload
    def __getitem__(self, key: slice) -> tuple[ARR, ...]: ...

    def __getitem__(self, key: int | str | slice) -> ARR | tuple[ARR, ...]:
        """An ARR by position or by name.

        Parameters
        ----------
        key : int, str or slice
            Position, slice, or ARR name.

        Returns
        -------
        ARR or tuple of ARR
            The ARR(s).
        """
        if isinstance(key, str):
            for a in self.arrs:
                if a.name == key:
                    return a
            raise KeyError(f"no ARR {key!r} in {self.model!r} (ARRs: "
                           f"{', '.join(a.name for a in self.arrs) or 'none'})")
        return self.arrs[key]

    def __iter__(self) -> Iterator[ARR]:  # noqa: D105
        return iter(self.arrs)

    @property
    def names(self) -> tuple[str, ...]:
        """The ARR names, in order."""
        return tuple(a.name for a in self.arrs)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``prognosis arr --format json``.

        Returns
        -------
        dict
            ``{"arrs": [...], "structural_redundancy": n, "incomplete": [...], ...}``.
        """
        return {
            "model": self.model, "kind": self.kind, "causality": self.causality,
            "arrs": [a.to_dict() for a in self.arrs],
            "structural_redundancy": self.structural_redundancy,
            "incomplete": [a.to_dict() for a in self.incomplete],
            "unresolved": list(self.unresolved),
            "observers": [{"name": o.name, "states": list(o.states),
                           "rates": [str(r) for r in o.rates]} for o in self.observers],
        }

    def to_frame(self) -> Any:
        """The ARRs as a pandas DataFrame, one row per ARR.

        Returns
        -------
        pandas.DataFrame
            Columns ``name``, ``expression``, ``source``, ``sensors``, ``parameters``,
            ``inputs``, ``faults``, ``causality``.
        """
        import pandas as pd

        rows = [{"name": a.name, "expression": a.text(), "source": a.source,
                 "sensors": ", ".join(a.sensors), "parameters": ", ".join(a.parameters),
                 "inputs": ", ".join(a.inputs), "faults": ", ".join(a.faults),
                 "causality": a.causality} for a in (*self.arrs, *self.incomplete)]
        df = pd.DataFrame(rows, columns=["name", "expression", "source", "sensors",
                                         "parameters", "inputs", "faults", "causality"])
        df.attrs["model"] = self.model
        df.attrs["structural_redundancy"] = self.structural_redundancy
        return df


def _tex_name(name: str) -> str:
    prefix, _, local = name.rpartition(".")
    tail = ""
    if local.endswith("(0)"):
        local, tail = local[:-3], "(0)"
    if "_" in local:
        head, _, sub = local.partition("_")
        local = f"{head}_{{{sub.replace('_', ',')}}}"
    return (f"\\mathrm{{{prefix}}}.{local}" if prefix else local) + tail


def arr_latex(arr: ARR) -> str:
    r"""An ARR in LaTeX, ``<expr> = 0``.

    Parameters
    ----------
    arr : ARR
        The ARR.

    Returns
    -------
    str
        LaTeX source; ``D(x)`` prints as dx/dt and ``Int(x)`` as an integral from 0 to t.

    Examples
    --------
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.examples import load_example
    >>> arr_latex(derive_arrs(load_example("dc_motor"))[1])
    '- J \\frac{d w}{dt} + \\Psi i_{a} - TL - b w = 0'
    """
    names = {s: sympy.Symbol(_tex_name(s.name)) for s in arr.expr.free_symbols}
    return f"{sympy.latex(arr.expr.xreplace(names))} = 0"

