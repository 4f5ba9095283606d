"""Checks of a query's evidence, soft evidence, targets and engine name, against a network.

Evidence is a mapping from node to state name; integers are read as their decimal
text, so ``{"R1": 1}`` means ``{"R1": "1"}``.  Soft (likelihood, "virtual") evidence
is a mapping from node to one non-negative likelihood per state.  Every query of
:mod:`prognosis.inference` checks its arguments here first.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Literal

import numpy as np

from prognosis.exceptions import NetworkSpecificationError
from prognosis.network_model import PrognosisNetwork

__all__ = [
    "ENGINES",
    "Engine",
    "check_engine",
    "check_evidence",
    "check_soft_evidence",
    "check_targets",
]

#: Names of the inference engines, the fast one first.
ENGINES: tuple[str, ...] = ("pyagrum", "pyagrum-ss", "pgmpy")


Engine = Literal["pyagrum", "pyagrum-ss", "pgmpy"]


def check_engine(engine: str) -> None:
    """Refuse an unknown engine name.

    Parameters
    ----------
    engine : str
        The name.

    Raises
    ------
    NetworkSpecificationError
        If it is not one of :data:`ENGINES`.
    """
    if engine not in ENGINES:
        raise NetworkSpecificationError(f"engine {engine!r} is unknown; expected one of {ENGINES}")


def check_evidence(net: PrognosisNetwork, evidence: Mapping[str, Any] | None) -> dict[str, str]:
    """Hard evidence as state names, in network order.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    evidence : Mapping[str, str or int] or None
        Node to state (an integer means its decimal text).

    Returns
    -------
    dict of str to str
        The checked evidence.

    Raises
    ------
    NetworkSpecificationError
        If it is not a mapping, or names an unknown node or state.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> check_evidence(_demo_network(), {"R1": 1})
    {'R1': '1'}
    """
    if evidence is None:
        return {}
    if not isinstance(evidence, Mapping):
        raise NetworkSpecificationError(
            f"evidence: expected a mapping from node to state, found {type(evidence).__name__}"
        )
    checked = {net.check_node(n): net.check_state(n, s) for n, s in evidence.items()}
    return {n: checked[n] for n in net.nodes if n in checked}


def check_soft_evidence(
    net: PrognosisNetwork,
    soft_evidence: Mapping[str, Any] | None,
    hard: Mapping[str, str],
) -> dict[str, tuple[float, ...]]:
    """Likelihood evidence as one float per state, in network order.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    soft_evidence : Mapping[str, sequence or Mapping of float] or None
        Node to likelihoods, in state order or by state name.
    hard : Mapping[str, str]
        The checked hard evidence (a node may not have both).

    Returns
    -------
    dict of str to tuple of float
        The checked likelihoods.

    Raises
    ------
    NetworkSpecificationError
        If a node is unknown or has hard evidence too, or its likelihoods are not one
        finite non-negative number per state, not all zero.
    """
    if not soft_evidence:
        return {}
    if not isinstance(soft_evidence, Mapping):
        raise NetworkSpecificationError(
            "soft_evidence: expected a mapping from node to likelihoods, "
            f"found {type(soft_evidence).__name__}"
        )
    out: dict[str, tuple[float, ...]] = {}
    for node, likelihood in soft_evidence.items():
        node = net.check_node(node)
        states = net.states[node]
        if node in hard:
            raise NetworkSpecificationError(
                f"node '{node}' has both hard and soft evidence; expected one of them"
            )
        if isinstance(likelihood, Mapping):
            unknown = sorted(set(map(str, likelihood)) - set(states))
            if unknown:
                raise NetworkSpecificationError(
                    f"soft evidence for node '{node}': unknown state {unknown[0]!r}; "
                    f"expected states of {states}"
                )
            missing = [s for s in states if s not in {str(k) for k in likelihood}]
            if missing:
                raise NetworkSpecificationError(
                    f"soft evidence for node '{node}': no likelihood for state '{missing[0]}'; "
                    f"expected one for each of {states}"
                )
            values = [likelihood[s] if s in likelihood else likelihood[int(s)] for s in states]
        else:
            values = list(likelihood)
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as err:
            raise NetworkSpecificationError(
                f"soft evidence for node '{node}': likelihoods must be numbers"
            ) from err
        if array.shape != (len(states),):
            raise NetworkSpecificationError(
                f"soft evidence for node '{node}': {array.size} likelihoods; expected "
                f"{len(states)}, one per state of {states}"
            )
        if not np.all(np.isfinite(array)) or np.any(array < 0) or not np.any(array > 0):
            raise NetworkSpecificationError(
                f"soft evidence for node '{node}': likelihoods must be finite, non-negative "
                "and not all zero"
            )
        out[node] = tuple(float(v) for v in array)
    return {n: out[n] for n in net.nodes if n in out}


def check_targets(
    net: PrognosisNetwork, targets: Iterable[str] | None, hard: Mapping[str, str]
) -> list[str]:
    """The target nodes of a query, in network order.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    targets : iterable of str, str or None
        The nodes asked for; ``None`` means the components (or, without layers, every
        unobserved node).
    hard : Mapping[str, str]
        The checked hard evidence.

    Returns
    -------
    list of str
        The targets.

    Raises
    ------
    NetworkSpecificationError
        If a target is not a node.
    """
    if targets is None:
        if net.has_layers and net.components:
            return list(net.components)
        return [n for n in net.nodes if n not in hard]
    if isinstance(targets, str):
        targets = [targets]
    chosen = {net.check_node(t) for t in targets}
    return [n for n in net.nodes if n in chosen]
