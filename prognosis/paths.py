"""Ranked fault-propagation paths: component -> variables -> alarmed residual, scored exactly.

:func:`propagation_paths` is re-exported by :mod:`prognosis.inference`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from prognosis import engines
from prognosis.evidence import Engine, check_engine, check_evidence, check_soft_evidence
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.network_model import PrognosisNetwork

__all__ = ["propagation_paths"]

_PATH_COLUMNS: tuple[str, ...] = ("rank", "component", "path", "residual", "probability", "states")


def propagation_paths(
    net: PrognosisNetwork,
    evidence: Mapping[str, Any] | None,
    *,
    top: int | None = 10,
    engine: Engine = "pyagrum-ss",
    soft_evidence: Mapping[str, Any] | None = None,
    max_paths: int = 100_000,
    prefer_variables: bool = False,
) -> pd.DataFrame:
    """Rank the fault-propagation paths that explain the alarms.

    A *propagation path* is a directed path ``c -> v_1 -> ... -> v_k -> r`` from a
    component ``c`` through variable nodes ``v_i`` (``k >= 0``) to a residual ``r``
    observed in an alarm state (any state but the nominal ``"0"``).  Its probability is
    the max-product (Viterbi-style) score of the path's deviation event given all the
    evidence ``e``::

        P(path | e) = max  P(c = s_0, v_1 = s_1, ..., v_k = s_k | e)
                     s_i

    where ``s_0`` ranges over the faulty states of ``c`` and each ``s_i`` over the
    abnormal states of ``v_i`` (every state but ``"normal"``), and every node off the
    path is summed out.  It is the posterior probability that the fault is present at
    ``c`` *and* the deviation travelled through exactly these variable nodes (with their
    most probable abnormal states, reported in ``states``).  For ``k = 0`` it is
    ``P(c faulty | e)``; it never exceeds that, and a longer path through the same nodes
    never scores higher.  It is computed exactly by the chain rule
    ``P(c=s_0 | e) * P(v_1=s_1 | e, c=s_0) * ...``, sharing every prefix between paths.
    An observed node on a path contributes a factor 1 if observed abnormal; a path
    through a node observed nominal has probability 0 and is dropped.

    Parameters
    ----------
    net : PrognosisNetwork
        A network with layers.
    evidence : Mapping[str, str or int] or None
        Hard evidence; alarms are residuals observed in a non-nominal state.
    top : int or None, optional
        Number of paths to return (``None``: all with positive probability).
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine.
    soft_evidence : Mapping, optional
        Likelihood evidence, as in :func:`diagnose`.
    max_paths : int, optional
        Refuse to score more paths than this (the number of paths in a DAG can grow
        exponentially with its depth).
    prefer_variables : bool, optional
        Leave out a direct path ``c -> r`` when ``c`` also reaches ``r`` through
        variable nodes.  A network whose residuals have their components as direct
        parents besides the variables (the FSM edges of
        :func:`prognosis.propagation.propagation_dag`) would otherwise rank the direct
        path first every time (its probability is ``P(c faulty | e)``, an upper bound of
        every longer path), hiding the propagation story.

    Returns
    -------
    pandas.DataFrame
        Columns ``rank`` (1 = most probable), ``component``, ``path`` (nodes joined by
        ``" -> "``, component to residual), ``residual``, ``probability`` and ``states``
        (``node=state`` along the path, same separator); sorted by decreasing
        probability, ties by component, then path, in network order.

    Raises
    ------
    NetworkSpecificationError
        If the network has no layers, a path node has no nominal state, the evidence is
        invalid, or ``top`` is not positive.
    InferenceError
        If the evidence has probability zero or there are more than ``max_paths`` paths.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> propagation_paths(_demo_network(), {"R1": 1})
       rank component          path residual  probability                 states
    0     1    stator  stator -> R1       R1     0.153846  stator=faulty -> R1=1

    References
    ----------
    .. [1] The inference step of this toolkit's bond-graph-to-Bayesian-network mapping (its
       own design): the most likely propagation path is a Viterbi-style max-product path
       over the variable layer, from the MAP root to the firing residuals; cf. Wu, Jiang,
       Lu, Zhou, "Bayesian network based fault prognosis via bond graph modeling of
       high-speed railway traction device", *Mathematical Problems in Engineering*, 2015.
    .. [2] Pearl, J., *Probabilistic Reasoning in Intelligent Systems*, Morgan
       Kaufmann, 1988, section 5.3 (belief revision, most probable explanations).
    """
    check_engine(engine)
    if top is not None and (not isinstance(top, int) or top < 1):
        raise NetworkSpecificationError(f"top={top!r}: expected a positive integer or None")
    if not net.has_layers:
        raise NetworkSpecificationError(
            f"network '{net.name}' has no layer information; propagation paths need "
            "components and residuals (load it with infer_layers=True)"
        )
    hard = check_evidence(net, evidence)
    soft = check_soft_evidence(net, soft_evidence, hard)
    for node in (*net.components, *net.variables, *net.residuals):
        if net.nominal_state(node) is None:
            raise NetworkSpecificationError(
                f"{net.layers[node]} '{node}': states {net.states[node]} have no nominal "
                "state; expected 'ok', 'normal' or '0' by layer"
            )
    alarmed = [r for r in net.residuals if r in hard and hard[r] != net.nominal_state(r)]
    # One query for every component: checks that P(e) > 0 and seeds the path prefixes.
    score = _PathScorer(net, engine, hard, soft)
    rows: list[tuple[float, int, str, str, str, str]] = []
    if alarmed:
        paths = _enumerate_paths(net, set(alarmed), hard, max_paths)
        if prefer_variables:
            indirect = {(p[0], p[-1]) for p in paths if len(p) > 2}
            paths = [p for p in paths if len(p) > 2 or (p[0], p[-1]) not in indirect]
        for order, path in enumerate(paths):
            probability, states = score(path[:-1])
            if probability <= 0.0:
                continue
            residual = path[-1]
            state_text = " -> ".join(
                [f"{n}={s}" for n, s in zip(path[:-1], states, strict=True)]
                + [f"{residual}={hard[residual]}"]
            )
            rows.append((probability, order, path[0], " -> ".join(path), residual, state_text))
    rows.sort(key=lambda row: (-row[0], row[1]))
    if top is not None:
        rows = rows[:top]
    return pd.DataFrame(
        {
            "rank": np.arange(1, len(rows) + 1, dtype=int),
            "component": [r[2] for r in rows],
            "path": [r[3] for r in rows],
            "residual": [r[4] for r in rows],
            "probability": np.asarray([r[0] for r in rows], dtype=float),
            "states": [r[5] for r in rows],
        },
        columns=list(_PATH_COLUMNS),
    )


def _enumerate_paths(
    net: PrognosisNetwork, alarmed: set[str], hard: Mapping[str, str], max_paths: int
) -> list[tuple[str, ...]]:
    order = {n: i for i, n in enumerate(net.nodes)}
    children: dict[str, list[str]] = {n: [] for n in net.nodes}
    for node in net.nodes:
        for parent in net.parents[node]:
            children[parent].append(node)
    for node in children:
        children[node].sort(key=order.__getitem__)

    def blocked(node: str) -> bool:
        return node in hard and hard[node] == net.nominal_state(node)

    paths: list[tuple[str, ...]] = []
    for component in net.components:
        if blocked(component):
            continue
        stack: list[tuple[str, ...]] = [(component,)]
        while stack:  # depth first, children in network order
            prefix = stack.pop()
            tail = prefix[-1]
            extensions: list[tuple[str, ...]] = []
            for child in children[tail]:
                layer = net.layers[child]
                if layer == "residual" and child in alarmed:
                    paths.append((*prefix, child))
                    if len(paths) > max_paths:
                        raise InferenceError(
                            f"more than max_paths={max_paths} propagation paths reach the "
                            "alarmed residuals; raise max_paths or reduce the evidence"
                        )
                elif layer == "variable" and not blocked(child):
                    extensions.append((*prefix, child))
            stack.extend(reversed(extensions))
    return paths


class _PathScorer:
    """Max over abnormal states of P(path nodes | e), by the chain rule, memoised."""

    def __init__(
        self,
        net: PrognosisNetwork,
        engine: str,
        hard: Mapping[str, str],
        soft: Mapping[str, tuple[float, ...]],
    ) -> None:
        self.net = net
        self.engine = engine
        self.hard = dict(hard)
        self.soft = dict(soft)
        self.memo: dict[tuple[tuple[tuple[str, str], ...], str], np.ndarray] = {}
        components = [c for c in net.components if c not in hard]
        marginals, _ = engines.marginals(net, engine, self.hard, self.soft, components)
        for component, distribution in marginals.items():
            self.memo[((), component)] = distribution

    def conditional(self, prefix: tuple[tuple[str, str], ...], node: str) -> np.ndarray:
        key = (prefix, node)
        if key not in self.memo:
            fixed = dict(prefix)
            hard = {**self.hard, **fixed}
            # Soft evidence on a node fixed by the prefix is a constant factor: drop it.
            soft = {n: v for n, v in self.soft.items() if n not in fixed}
            marginals, _ = engines.marginals(self.net, self.engine, hard, soft, [node])
            self.memo[key] = marginals[node]
        return self.memo[key]

    def __call__(self, nodes: Sequence[str]) -> tuple[float, tuple[str, ...]]:
        net = self.net
        best = (0.0, tuple(net.states[n][0] for n in nodes))

        def visit(
            i: int, prefix: tuple[tuple[str, str], ...], states: tuple[str, ...], probability: float
        ) -> None:
            nonlocal best
            if i == len(nodes):
                if probability > best[0]:
                    best = (probability, states)
                return
            node = nodes[i]
            if node in self.hard:
                visit(i + 1, prefix, (*states, self.hard[node]), probability)
                return
            distribution = self.conditional(prefix, node)
            nominal = net.nominal_state(node)
            for state, p in zip(net.states[node], distribution, strict=True):
                q = probability * float(p)
                if state == nominal or q <= best[0]:
                    continue  # conditionals are <= 1, so q bounds every extension
                visit(i + 1, (*prefix, (node, state)), (*states, state), q)

        visit(0, (), (), 1.0)
        return best
