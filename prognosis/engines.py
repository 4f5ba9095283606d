"""The exact engines behind every query: pyAgrum join trees and pgmpy variable elimination.

:func:`marginals` and :func:`joint` answer with the engine named (``"pyagrum"``:
LazyPropagation, ``"pyagrum-ss"``: Shafer-Shenoy, both on a ``gum.BayesNet`` mirroring
the network and cached on it, see :class:`GumEngine`; ``"pgmpy"``: variable
elimination through :mod:`prognosis.network`, the only module that imports pgmpy).
Both engines prune what the targets do not need; the witness nodes added here make
every engine notice evidence of probability zero anywhere in the network.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from prognosis.exceptions import InferenceError
from prognosis.network import ve_joint, ve_marginals
from prognosis.network_model import PrognosisNetwork

# pyAgrum's SWIG bindings emit "builtin type SwigPyPacked has no __module__ attribute"
# DeprecationWarnings while the extension module loads.  That is pyAgrum's noise, and
# under `-W error` / pytest's `filterwarnings = error` the import does not merely fail:
# the interpreter segfaults (pyAgrum 3.3.1, CPython 3.11).  Silence exactly these
# warnings, for this import only.
with warnings.catch_warnings():
    warnings.filterwarnings(
        "ignore",
        message=r"builtin type \w+ has no __module__ attribute",
        category=DeprecationWarning,
    )
    import pyagrum as gum

__all__ = [
    "JOINT_TARGET_LIMIT",
    "GumEngine",
    "gum_engine",
    "marginals",
    "joint",
    "joint_size",
    "zero_evidence_message",
]

#: Most witness sets remembered per network (one per pattern of observed nodes).
_WITNESS_CACHE_SIZE = 1024

# engine name -> pyAgrum inference class (both exact join-tree algorithms)
_GUM_ALGORITHMS = {"pyagrum": "LazyPropagation", "pyagrum-ss": "ShaferShenoyInference"}


#: Largest joint table of the components that an engine keeps as a joint target.  pyAgrum
#: then answers a full component posterior with one joint posterior, marginalised here,
#: instead of one posterior call per component: 0.5 ms instead of 2.0 ms on the learned
#: drive network (11 binary components, 2,048 entries).  Larger networks (a train of 16
#: drives) keep the per-node posteriors.
JOINT_TARGET_LIMIT = 4096


class GumEngine:
    """A ``gum.BayesNet`` mirroring a network, with one reusable inference engine.

    Same node names, same state names in the same order; the CPDs are copied from the
    network.  The engine keeps its evidence between queries and changes only what
    differs, so the join tree is reused.  Get one through :func:`gum_engine`, which
    caches it on the network.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    algorithm : {"LazyPropagation", "ShaferShenoyInference"}
        The pyAgrum inference class.

    Attributes
    ----------
    bn : pyagrum.BayesNet
        The mirrored network.
    ie : pyagrum inference engine
        The engine.
    current : dict
        The evidence set on the engine.
    joint : tuple of str
        The components kept as one joint target (empty when their joint table is over
        :data:`JOINT_TARGET_LIMIT` or there is at most one).

    References
    ----------
    .. [1] Gonzales, C., Torti, L. and Wuillemin, P.-H., "aGrUM: a graphical universal
       model framework", *IEA/AIE 2017*, LNCS 10351, pp. 171-177.
    """

    __slots__ = ("bn", "ie", "current", "joint")

    def __init__(self, net: PrognosisNetwork, algorithm: str = "LazyPropagation") -> None:
        bn = gum.BayesNet(net.name)
        for node in net.nodes:
            bn.add(gum.LabelizedVariable(node, node, list(net.states[node])))
        for node in net.nodes:
            for parent in net.parents[node]:
                bn.addArc(parent, node)
        for node in net.nodes:
            cpd = net.cpd(node)
            shape = (len(cpd.states), *(len(s) for s in cpd.parent_states))
            values = cpd.values.reshape(shape)
            tensor = bn.cpt(node)
            # gum tensors list their variables fastest-first; filling follows C order over
            # the reversed list, so move the pgmpy axes (node, *parents) into that order.
            axes = [node, *cpd.parents]
            order = [axes.index(name) for name in reversed(tensor.names)]
            tensor.fillWith(np.ascontiguousarray(values.transpose(order)).ravel().tolist())
        self.bn = bn
        self.ie = getattr(gum, algorithm)(bn)
        self.current: dict[str, str | tuple[float, ...]] = {}
        comps = tuple(net.components) if net.has_layers else ()
        size = math.prod(len(net.states[c]) for c in comps)
        self.joint = comps if len(comps) > 1 and size <= JOINT_TARGET_LIMIT else ()
        if self.joint:
            self.ie.addAllTargets()  # a joint target would otherwise restrict the queries
            self.ie.addJointTarget(set(self.joint))

    def set_evidence(self, evidence: Mapping[str, str | tuple[float, ...]]) -> None:
        """Make the engine's evidence ``evidence``, changing only what differs."""
        ie = self.ie
        for node in [n for n in self.current if n not in evidence]:
            ie.eraseEvidence(node)
            del self.current[node]
        for node, value in evidence.items():
            old = self.current.get(node)
            if old == value:
                continue
            arg = value if isinstance(value, str) else list(value)
            if old is None:
                ie.addEvidence(node, arg)
            elif isinstance(old, str) == isinstance(value, str):
                ie.chgEvidence(node, arg)
            else:
                ie.eraseEvidence(node)
                ie.addEvidence(node, arg)
            self.current[node] = value

    def reset(self) -> None:
        """Erase all evidence."""
        self.ie.eraseAllEvidence()
        self.current = {}

    def infer(self, evidence: Mapping[str, str | tuple[float, ...]]) -> None:
        """Set the evidence and propagate it; incompatible evidence is an InferenceError."""
        try:
            self.set_evidence(evidence)
            self.ie.makeInference()
        except gum.IncompatibleEvidence as err:
            self.reset()
            raise InferenceError(zero_evidence_message(evidence)) from err

    def marginals(
        self, targets: Sequence[str], evidence: Mapping[str, Any]
    ) -> dict[str, np.ndarray]:
        """Posterior marginals of ``targets`` (node name to probability vector)."""
        posterior = self.ie.posterior
        try:
            out: dict[str, np.ndarray] = {}
            from_joint = [t for t in targets if t in self.joint]
            if len(from_joint) > 1:
                table = self.ie.jointPosterior(set(self.joint))
                # gum lists the variables fastest first (reversed array axes), in an order
                # that may change with the evidence: read it from every table
                names = list(table.names)
                axes = {n: len(names) - 1 - i for i, n in enumerate(names)}
                values = np.asarray(table.toarray(), dtype=float)
                every = tuple(range(values.ndim))
                for t in from_joint:
                    axis = axes[t]
                    out[t] = values.sum(axis=tuple(k for k in every if k != axis))
            for t in targets:
                if t not in out:
                    out[t] = np.asarray(posterior(t).toarray(), dtype=float)
            return out
        except gum.IncompatibleEvidence as err:
            self.reset()
            raise InferenceError(zero_evidence_message(evidence)) from err


def gum_engine(net: PrognosisNetwork, engine: str = "pyagrum") -> GumEngine:
    """The pyAgrum engine of a network, built on first use and cached on the network.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    engine : {"pyagrum", "pyagrum-ss"}
        LazyPropagation or Shafer-Shenoy.

    Returns
    -------
    GumEngine
        The same object on every call for the same network and engine.
    """
    return net.cached_engine(engine, lambda: GumEngine(net, _GUM_ALGORITHMS[engine]))


def zero_evidence_message(evidence: Mapping[str, Any]) -> str:
    """The message of the error raised for evidence of probability zero.

    Parameters
    ----------
    evidence : Mapping[str, str or tuple of float]
        Hard and soft evidence.

    Returns
    -------
    str
        ``evidence {...} has probability zero under the network``.

    Examples
    --------
    >>> zero_evidence_message({"R1": "1"})
    "evidence {'R1': '1'} has probability zero under the network"
    """
    shown = {n: (v if isinstance(v, str) else list(v)) for n, v in evidence.items()}
    return f"evidence {shown} has probability zero under the network"


def _gum_joint(
    engine: GumEngine, variables: Sequence[str], evidence: Mapping[str, Any]
) -> np.ndarray:
    # A joint target changes the triangulation, so use a throw-away engine rather than
    # the cached one.
    ie = gum.LazyPropagation(engine.bn)
    ie.addJointTarget(set(variables))
    try:
        ie.setEvidence({n: (v if isinstance(v, str) else list(v)) for n, v in evidence.items()})
        ie.makeInference()
        tensor = ie.jointPosterior(set(variables))
    except gum.IncompatibleEvidence as err:
        raise InferenceError(zero_evidence_message(evidence)) from err
    axes = list(reversed(tensor.names))
    return np.transpose(
        np.asarray(tensor.toarray(), dtype=float), [axes.index(v) for v in variables]
    )


def marginals(
    net: PrognosisNetwork,
    engine: str,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    targets: Sequence[str],
    *,
    evidence_probability: bool = False,
) -> tuple[dict[str, np.ndarray], float | None]:
    """Posterior marginals of some nodes with the engine named.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}
        The engine (already checked).
    hard : Mapping[str, str]
        Hard evidence (already checked).
    soft : Mapping[str, tuple of float]
        Likelihood evidence (already checked).
    targets : sequence of str
        Nodes whose posteriors to return; an observed target gets its indicator.
    evidence_probability : bool
        Also return P(evidence) (pyAgrum engines only; ``None`` otherwise).

    Returns
    -------
    (dict of str to numpy.ndarray, float or None)
        Posterior of each target in state order, and P(evidence) when asked for.

    Raises
    ------
    InferenceError
        If the evidence has probability zero, wherever it sits in the network.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> marginals(_demo_network(), "pyagrum", {"R1": "1"}, {}, ["stator"])[0]["stator"].round(6)
    array([0.846154, 0.153846])
    """
    _check_constant_factors(net, hard)
    queried = [*targets, *_witnesses(net, hard, soft, targets)]
    if engine in _GUM_ALGORITHMS:
        cached = gum_engine(net, engine)
        cached.infer({**hard, **soft})
        result = cached.marginals(queried, {**hard, **soft})
        probability = None
        if evidence_probability:
            probability = float(cached.ie.evidenceProbability()) if (hard or soft) else 1.0
        return {t: result[t] for t in targets}, probability
    result = ve_marginals(net, [t for t in queried if t not in hard], hard, soft)
    for t in targets:
        if t in hard:
            result[t] = np.array([1.0 if s == hard[t] else 0.0 for s in net.states[t]])
    return {t: result[t] for t in targets}, None


# Both engines prune what the targets do not need, so evidence of probability zero goes
# unnoticed when it sits in a part of the network that no target reaches (for example an
# impossible alarm on a residual whose parents are all observed).  P(e) factorises into
# constant factors (CPD entries of observed nodes whose parents are all observed) and
# one normalising constant per connected part of the moralised ancestral graph with the
# observed nodes removed.  Parts without evidence sum to 1; a part holding a target is
# normalised by the engine, which then reports a zero.  So: check the constants, and
# query one extra "witness" node in every evidence-bearing part that holds no target.


def _check_constant_factors(net: PrognosisNetwork, hard: Mapping[str, str]) -> None:
    for node, state in hard.items():
        parents = net.parents[node]
        if all(p in hard for p in parents):
            cpd = net.cpd(node)
            column = cpd.column_index({p: hard[p] for p in parents})
            if cpd.values[cpd.states.index(state), column] == 0.0:
                raise InferenceError(zero_evidence_message({**hard}))


def _witnesses(
    net: PrognosisNetwork,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    targets: Sequence[str],
) -> tuple[str, ...]:
    # The witnesses depend only on which nodes are observed, not on their states.
    find = net.cached_engine(
        "witnesses",
        lambda: functools.lru_cache(maxsize=_WITNESS_CACHE_SIZE)(
            functools.partial(_find_witnesses, net)
        ),
    )
    return find(frozenset(hard), frozenset(soft), tuple(targets))


def _find_witnesses(
    net: PrognosisNetwork,
    hard: frozenset[str],
    soft: frozenset[str],
    targets: tuple[str, ...],
) -> tuple[str, ...]:
    relevant = set(targets) | set(hard) | set(soft)
    stack = list(relevant)
    while stack:
        for parent in net.parents[stack.pop()]:
            if parent not in relevant:
                relevant.add(parent)
                stack.append(parent)
    root = {n: n for n in relevant if n not in hard}

    def find(n: str) -> str:
        while root[n] != n:
            root[n] = root[root[n]]
            n = root[n]
        return n

    for node in relevant:
        scope = [x for x in (node, *net.parents[node]) if x not in hard]
        for other in scope[1:]:
            a, b = find(scope[0]), find(other)
            if a != b:
                root[b] = a
    bearing = {find(n) for n in soft}
    for node in hard:
        bearing.update(find(p) for p in net.parents[node] if p not in hard)
    bearing -= {find(t) for t in targets if t not in hard}
    witnesses: list[str] = []
    for node in net.nodes:  # first node of each uncovered part, in network order
        if node in root and find(node) in bearing:
            witnesses.append(node)
            bearing.discard(find(node))
    return tuple(witnesses)


def joint(
    net: PrognosisNetwork,
    engine: str,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    variables: Sequence[str],
) -> np.ndarray:
    """Joint posterior over a few nodes with the engine named.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}
        The engine (pyAgrum engines use a throw-away LazyPropagation, since a joint
        target changes the triangulation).
    hard, soft : Mapping
        Checked hard and likelihood evidence.
    variables : sequence of str
        Unobserved nodes; the result's axes follow this order.

    Returns
    -------
    numpy.ndarray
        The joint table, summing to 1.

    Raises
    ------
    InferenceError
        If the evidence has probability zero.
    """
    if engine in _GUM_ALGORITHMS:
        return _gum_joint(gum_engine(net, engine), variables, {**hard, **soft})
    return ve_joint(net, variables, hard, soft)


def joint_size(net: PrognosisNetwork, nodes: Sequence[str]) -> int:
    """Number of entries of the joint table of ``nodes``.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    nodes : sequence of str
        Its nodes.

    Returns
    -------
    int
        The product of their state counts.
    """
    return math.prod(len(net.states[n]) for n in nodes)
