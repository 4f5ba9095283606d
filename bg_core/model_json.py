"""JSON descriptions of models and state equations (the CLI's machine-readable output).

:func:`model_to_dict` describes a flattened model; :func:`equations_to_json` is the JSON
contract of ``prognosis equations --format json``.  Both are re-exported by
:mod:`bg_core.io`.
"""

from __future__ import annotations

import json
from typing import Any

from bg_core.graph import BondGraph

__all__ = ["model_to_dict", "equations_to_json"]


def model_to_dict(bg: BondGraph) -> dict[str, Any]:
    """A JSON-able description of a (flattened) model.

    Parameters
    ----------
    bg : BondGraph
        The model.

    Returns
    -------
    dict
        Elements, bonds, parameters, inputs and sensors.
    """
    return {
        "name": bg.name,
        "elements": {n: {"type": e.kind.value, **{k: str(v) for k, v in e.exprs.items()},
                         **({"law": e.law.text} if e.law else {})}
                     for n, e in bg.elements.items()},
        "bonds": [str(b) for b in bg.bonds],
        "parameters": {n: {"value": p.value, "unit": p.unit, "component": p.component,
                           "tolerance": p.tolerance} for n, p in bg.parameters.items()},
        "inputs": {n: {"expr": str(i.expr), "unit": i.unit} for n, i in bg.inputs.items()},
        "sensors": {n: {"type": s.kind.value, "at": s.at, "unit": s.unit,
                        "diagnostic": s.diagnostic} for n, s in bg.sensors.items()},
    }


def equations_to_json(eqs: Any) -> str:
    """The JSON contract of ``prognosis equations --format json``.

    Parameters
    ----------
    eqs : StateEquations
        The equations.

    Returns
    -------
    str
        ``{"states": [...], "inputs": [...], "parameters": [...], "equations": {...}}``.
    """
    return json.dumps({
        "states": [x.name for x in eqs.states],
        "inputs": [u.name for u in eqs.inputs],
        "parameters": [p.name for p in eqs.params],
        "equations": {x.name: str(eqs.rhs[i, 0]) for i, x in enumerate(eqs.states)},
        "outputs": {y: str(eqs.out[i, 0]) for i, y in enumerate(eqs.outputs)},
    }, indent=2)
