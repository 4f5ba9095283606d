"""The most probable explanation by max-product variable elimination over a network's CPDs.

pyAgrum 3.3.1's LazyPropagation.mpe() / mpeLog2Posterior() fail with "FatalError: Empty
tensor" on some networks with hard evidence (for example 4 components, 2 variables and
6 residuals, one alarmed), whatever the barren-node and relevance settings; pgmpy's
map_query materialises the joint.  So the MPE is computed here, by max-product variable
elimination in log space (max-sum) over the network's own CPDs, with the normalising
constant from the same elimination in sum mode; both are exact and checked against
enumeration in the tests.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence

import numpy as np

from prognosis.engines import zero_evidence_message
from prognosis.exceptions import InferenceError
from prognosis.network_model import PrognosisNetwork

__all__ = ["max_product_mpe"]

_MAX_FACTOR_ENTRIES = 1 << 24
#: Most elimination orders remembered per network (one per pattern of observed nodes).
_ORDER_CACHE_SIZE = 256


_Factor = tuple[tuple[str, ...], np.ndarray]


def _log_factors(
    net: PrognosisNetwork, hard: Mapping[str, str], soft: Mapping[str, tuple[float, ...]]
) -> tuple[list[_Factor], float]:
    factors: list[_Factor] = []
    constant = 0.0
    logs = net.cached_engine("log-cpds", lambda: _log_tables(net))
    with np.errstate(divide="ignore"):
        for node in net.nodes:
            scope, table = logs[node]
            index = tuple(net.states[v].index(hard[v]) if v in hard else slice(None) for v in scope)
            table = table[index]
            kept = tuple(v for v in scope if v not in hard)
            if kept:
                factors.append((kept, np.asarray(table)))
            else:
                constant += float(table)
        for node, likelihood in soft.items():
            factors.append(((node,), np.log(np.asarray(likelihood, dtype=float))))
    return factors, constant


def _log_tables(net: PrognosisNetwork) -> dict[str, _Factor]:
    tables: dict[str, _Factor] = {}
    with np.errstate(divide="ignore"):
        for node in net.nodes:
            cpd = net.cpd(node)
            shape = (len(cpd.states), *(len(s) for s in cpd.parent_states))
            tables[node] = ((node, *cpd.parents), np.log(cpd.values).reshape(shape))
    return tables


def _combine(factors: Sequence[_Factor], net: PrognosisNetwork) -> _Factor:
    scope: list[str] = []
    for variables, _ in factors:
        scope.extend(v for v in variables if v not in scope)
    shape = tuple(len(net.states[v]) for v in scope)
    if math.prod(shape) > _MAX_FACTOR_ENTRIES:
        raise InferenceError(
            f"the most probable explanation needs an intermediate table of "
            f"{math.prod(shape)} entries over {len(scope)} nodes (limit "
            f"{_MAX_FACTOR_ENTRIES}); the network is too densely connected for exact MPE"
        )
    total = np.zeros(shape)
    for variables, table in factors:
        order = sorted(range(len(variables)), key=lambda i: scope.index(variables[i]))
        aligned = np.transpose(table, order)
        expand = [slice(None) if v in variables else np.newaxis for v in scope]
        total = total + aligned[tuple(expand)]
    return tuple(scope), total


def _elimination_order(
    net: PrognosisNetwork, scopes: tuple[tuple[str, ...], ...]
) -> tuple[str, ...]:
    neighbours: dict[str, set[str]] = {}
    for variables in scopes:
        for v in variables:
            neighbours.setdefault(v, set()).update(variables)
    for v in neighbours:
        neighbours[v].discard(v)
    position = {n: i for i, n in enumerate(net.nodes)}
    order: list[str] = []
    remaining = set(neighbours)
    while remaining:
        # greedy min-weight: the variable whose elimination builds the smallest table
        best = min(
            remaining,
            key=lambda v: (
                math.prod(len(net.states[u]) for u in neighbours[v] | {v}),
                position[v],
            ),
        )
        order.append(best)
        remaining.discard(best)
        for u in neighbours[best]:
            neighbours[u].update(neighbours[best] - {u})
            neighbours[u].discard(best)
        del neighbours[best]
    return tuple(order)


def max_product_mpe(
    net: PrognosisNetwork, hard: Mapping[str, str], soft: Mapping[str, tuple[float, ...]]
) -> tuple[dict[str, str], float]:
    """The most probable joint state of every unobserved node, and its posterior.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    hard : Mapping[str, str]
        Checked hard evidence.
    soft : Mapping[str, tuple of float]
        Checked likelihood evidence.

    Returns
    -------
    (dict of str to str, float)
        The state of every unobserved node (ties broken by the elimination), and
        P(assignment | evidence).

    Raises
    ------
    InferenceError
        If the evidence has probability zero, or an intermediate factor would exceed
        2**24 entries.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> state, p = max_product_mpe(_demo_network(), {"R1": "1"}, {})
    >>> state, round(p, 6)
    ({'stator': 'ok'}, 0.846154)

    References
    ----------
    .. [1] Dechter, R., "Bucket elimination: a unifying framework for reasoning",
       *Artificial Intelligence* 113, 1999, pp. 41-85.
    """
    factors, constant = _log_factors(net, hard, soft)
    # The order depends only on the factors' scopes, that is on which nodes are observed.
    order_of = net.cached_engine(
        "mpe-orders",
        lambda: functools.lru_cache(maxsize=_ORDER_CACHE_SIZE)(
            functools.partial(_elimination_order, net)
        ),
    )
    order = list(order_of(tuple(scope for scope, _ in factors)))
    traceback: list[tuple[str, tuple[str, ...], np.ndarray]] = []
    log_max = _eliminate(factors, order, net, traceback)
    log_evidence = _eliminate(factors, order, net, None)
    if not np.isfinite(log_evidence + constant):
        raise InferenceError(zero_evidence_message({**hard, **soft}))
    assignment: dict[str, int] = {}
    for variable, rest, argmax in reversed(traceback):
        index = tuple(assignment[v] for v in rest)
        assignment[variable] = int(argmax[index])
    states = {v: net.states[v][i] for v, i in assignment.items()}
    return states, float(np.exp(log_max - log_evidence))  # the constant cancels


def _eliminate(
    factors: Sequence[_Factor],
    order: Sequence[str],
    net: PrognosisNetwork,
    traceback: list[tuple[str, tuple[str, ...], np.ndarray]] | None,
) -> float:
    """Eliminate ``order`` by max (``traceback`` given) or by log-sum-exp; return log value."""
    pool: dict[int, _Factor] = dict(enumerate(factors))
    buckets: dict[str, set[int]] = {}
    for key, (variables, _) in pool.items():
        for v in variables:
            buckets.setdefault(v, set()).add(key)
    next_key = len(pool)
    for variable in order:
        keys = sorted(buckets.pop(variable, ()))
        for k in keys:
            for v in pool[k][0]:
                if v != variable:
                    buckets[v].discard(k)
        touching = [pool.pop(k) for k in keys]
        scope, table = _combine(touching, net)
        axis = scope.index(variable)
        rest = scope[:axis] + scope[axis + 1 :]
        if traceback is not None:
            traceback.append((variable, rest, np.argmax(table, axis=axis)))
            reduced = np.max(table, axis=axis)
        else:
            peak = np.max(table, axis=axis, keepdims=True)
            safe = np.where(np.isfinite(peak), peak, 0.0)
            with np.errstate(divide="ignore"):
                reduced = np.squeeze(
                    safe + np.log(np.sum(np.exp(table - safe), axis=axis, keepdims=True)),
                    axis=axis,
                )
        pool[next_key] = (rest, reduced)
        for v in rest:
            buckets[v].add(next_key)
        next_key += 1
    return float(sum(float(np.asarray(table)) for _, table in pool.values()))
