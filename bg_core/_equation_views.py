"""Views of derived state equations: linearisation and LaTeX.

:mod:`bg_core.equations` re-exports :func:`linearize` and :func:`to_latex`.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy

from bg_core._equation_types import StateEquations

__all__ = ["linearize", "to_latex"]


def linearize(
    eqs: StateEquations, *, x0: Mapping[str, float] | None = None,
    u0: Mapping[str, float] | None = None,
) -> tuple[sympy.Matrix, sympy.Matrix, sympy.Matrix, sympy.Matrix]:
    """Symbolic Jacobians ``A, B, C, D`` of the state and output equations.

    Parameters
    ----------
    eqs : StateEquations
        The equations.
    x0, u0 : mapping of str to float, optional
        Operating point (states and inputs by name); zero where not given.  For linear
        models the result does not depend on it.

    Returns
    -------
    tuple of sympy.Matrix
        ``A = df/dx``, ``B = df/du``, ``C = dy/dx``, ``D = dy/du``, in parameters.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> a, b, c, d = linearize(derive_state_equations(bg, assign_causality(bg)))
    >>> a
    Matrix([
    [-R/L, -1/C],
    [ 1/L,    0]])
    """
    x = sympy.Matrix(eqs.states)
    u = sympy.Matrix(eqs.inputs) if eqs.inputs else sympy.zeros(0, 1)
    point = {s: (x0 or {}).get(s.name, 0.0) for s in eqs.states}
    point.update({s: (u0 or {}).get(s.name, 0.0) for s in eqs.inputs})
    f = sympy.Matrix(eqs.rhs)
    y = sympy.Matrix(eqs.out)

    def jac(m: sympy.Matrix, v: sympy.Matrix) -> sympy.Matrix:
        if v.shape[0] == 0 or m.shape[0] == 0:
            return sympy.zeros(m.shape[0], v.shape[0])
        j = m.jacobian(v)
        j = j.xreplace({k: sympy.Integer(0) if val == 0 else sympy.Float(val)
                        for k, val in point.items()})
        return j.applyfunc(sympy.cancel)

    return jac(f, x), jac(f, u), jac(y, x), jac(y, u)


def to_latex(eqs: StateEquations) -> str:
    r"""The state equations as a LaTeX ``align*`` block.

    Parameters
    ----------
    eqs : StateEquations
        The equations.

    Returns
    -------
    str
        One line per state, ``\dot{x} &= ...``, then the outputs.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> print(to_latex(derive_state_equations(bg, assign_causality(bg))).splitlines()[1])
    \dot{p_{L}} &= E - \frac{R p_{L}}{L} - \frac{q_{C}}{C} \\
    """
    lines = ["\\begin{align*}"]
    names = {s: sympy.Symbol(_latex_name(s.name)) for s in
             (*eqs.states, *eqs.params, *eqs.inputs)}
    rows = []
    for i, x in enumerate(eqs.states):
        rhs = sympy.latex(eqs.rhs[i, 0].xreplace(names))
        rows.append(f"\\dot{{{_latex_name(x.name)}}} &= {rhs}")
    for i, y in enumerate(eqs.outputs):
        rows.append(f"{_latex_name(y)} &= {sympy.latex(eqs.out[i, 0].xreplace(names))}")
    lines.append(" \\\\\n".join(rows) + (" \\\\" if rows else ""))
    lines.append("\\end{align*}")
    return "\n".join(lines)


def _latex_name(name: str) -> str:
    prefix, _, local = name.rpartition(".")
    if "_" in local:
        head, _, tail = local.partition("_")
        local = f"{head}_{{{tail.replace('_', ',')}}}"
    return f"{prefix.replace('.', ',')}.{local}" if prefix else local

