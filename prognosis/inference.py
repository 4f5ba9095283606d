"""Diagnosis queries on a :class:`~prognosis.network.PrognosisNetwork`.

Three exact engines answer the same questions:

- ``"pyagrum-ss"`` (default): pyAgrum's ``ShaferShenoyInference`` (full Shafer-Shenoy
  propagation) on a ``gum.BayesNet`` built from the network's CPDs (same node names,
  same state names in the same order).  The converted net and the engine are built
  once per network and cached on it; each query only changes the evidence, so the join
  tree is reused.  A full component posterior is what every query here asks for, and
  for that it measured 1.2x faster than LazyPropagation on the learned drive network
  (1.45 against 1.70 ms) and 1.5x on 16 drives sharing a supply (32 against 49 ms;
  benchmarks/bench_prognosis.py).  A network whose components have a small joint
  (:data:`JOINT_TARGET_LIMIT`) gets it as one joint posterior, marginalised here.
- ``"pyagrum"``: the same with pyAgrum's ``LazyPropagation``, which computes what a
  query needs on demand (better for a few targets of a large network).
- ``"pgmpy"``: pgmpy's ``VariableElimination``, the reference engine, reached through
  :mod:`prognosis.network` (the only module that imports pgmpy).  It prunes and
  contracts afresh for each query, one query per target node: exact but slow on
  large networks (REFERENCES H: 0.30 s for a full posterior at 20 components).

Public queries: :func:`diagnose` (posterior marginals plus the most probable
explanation), :func:`propagation_paths` (ranked fault-propagation paths) and
:func:`diagnose_batch` (component posteriors for every row of an alarm log, each
distinct evidence pattern computed once).

Evidence is a mapping from node to state name; integers are read as their decimal
text, so ``{"R1": 1}`` means ``{"R1": "1"}``.  Soft (likelihood, "virtual") evidence
is a mapping from node to one non-negative likelihood per state.
"""

from __future__ import annotations

import logging
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import pandas as pd

from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.network import PrognosisNetwork, ve_joint, ve_marginals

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
    "ENGINES",
    "JOINT_TARGET_LIMIT",
    "Diagnosis",
    "diagnose",
    "propagation_paths",
    "diagnose_batch",
]

logger = logging.getLogger(__name__)

#: Names of the inference engines, the fast one first.
ENGINES: tuple[str, ...] = ("pyagrum", "pyagrum-ss", "pgmpy")

Engine = Literal["pyagrum", "pyagrum-ss", "pgmpy"]
Explanation = Literal["mpe", "map", "none"]

# engine name -> pyAgrum inference class (both exact join-tree algorithms)
_GUM_ALGORITHMS = {"pyagrum": "LazyPropagation", "pyagrum-ss": "ShaferShenoyInference"}
_PATH_COLUMNS: tuple[str, ...] = ("rank", "component", "path", "residual", "probability", "states")


# ---------------------------------------------------------------------------------------
# Result object
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class Diagnosis:
    """Result of :func:`diagnose`: posteriors and most probable explanation.

    Attributes
    ----------
    evidence : Mapping[str, str]
        Hard evidence used, node to state, in network node order.
    soft_evidence : Mapping[str, tuple of float]
        Likelihood vectors used, node to one likelihood per state.
    posterior : pandas.DataFrame
        Columns ``node``, ``state``, ``probability``: one row per state of each target
        node, nodes in network order and states in state order.  Treat as read-only.
    map : Mapping[str, str]
        The most probable explanation over the explanation nodes (unobserved components,
        or every unobserved node when the network has no layers); empty when
        ``explanation == "none"``.
    map_probability : float or None
        Posterior probability of the explanation: for ``"mpe"``, of the whole
        configuration of all unobserved nodes; for ``"map"``, of the components'
        assignment, summed over all other nodes.
    explanation : {"mpe", "map", "none"}
        Which explanation :attr:`map` holds.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}
        Engine that computed the result.
    evidence_probability : float or None
        Probability of the evidence (its likelihood, with soft evidence), when asked for
        with ``diagnose(..., evidence_probability=True)`` and a pyAgrum engine;
        otherwise ``None``.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> d = diagnose(_demo_network(), {"R1": 1})
    >>> round(d.probability("stator", "faulty"), 4)
    0.1538
    >>> d.to_dict()["map"]
    {'stator': 'ok'}
    """

    evidence: Mapping[str, str]
    soft_evidence: Mapping[str, tuple[float, ...]]
    posterior: pd.DataFrame
    map: Mapping[str, str]
    map_probability: float | None
    explanation: str
    engine: str
    evidence_probability: float | None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Diagnosis):
            return NotImplemented
        return (
            self.to_dict() == other.to_dict()
            and self.map_probability == other.map_probability
            and self.explanation == other.explanation
            and self.engine == other.engine
            and self.evidence_probability == other.evidence_probability
        )

    __hash__ = None  # type: ignore[assignment]  # holds a DataFrame

    def marginal(self, node: str) -> dict[str, float]:
        """Posterior distribution of one target node.

        Parameters
        ----------
        node : str
            A target node of the query.

        Returns
        -------
        dict of str to float
            State to probability, in state order.

        Raises
        ------
        NetworkSpecificationError
            If ``node`` was not a target of the query.

        Examples
        --------
        >>> from prognosis.network import _demo_network
        >>> diagnose(_demo_network(), {"R1": "0"}).marginal("stator")  # doctest: +ELLIPSIS
        {'ok': 0.99893..., 'faulty': 0.00106...}
        """
        rows = self.posterior[self.posterior["node"] == node]
        if rows.empty:
            targets = tuple(dict.fromkeys(self.posterior["node"]))
            raise NetworkSpecificationError(
                f"node {node!r} was not a target of this diagnosis; expected one of {targets}"
            )
        return {str(s): float(p) for s, p in zip(rows["state"], rows["probability"], strict=True)}

    def probability(self, node: str, state: str) -> float:
        """Posterior probability of one state of one target node.

        Parameters
        ----------
        node : str
            A target node of the query.
        state : str
            One of its states.

        Returns
        -------
        float
            ``P(node = state | evidence)``.

        Raises
        ------
        NetworkSpecificationError
            If ``node`` was not a target or has no such state.

        Examples
        --------
        >>> from prognosis.network import _demo_network
        >>> round(diagnose(_demo_network(), {"R1": 1}).probability("stator", "ok"), 4)
        0.8462
        """
        marginal = self.marginal(node)
        if str(state) not in marginal:
            raise NetworkSpecificationError(
                f"node '{node}': unknown state {state!r}; expected one of {tuple(marginal)}"
            )
        return marginal[str(state)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, the contract of ``prognosis query --format json``.

        Returns
        -------
        dict
            ``{"evidence": {node: state}, "posterior": {node: {state: p}},
            "map": {node: state}}``, plus ``"soft_evidence": {node: [likelihoods]}``
            when soft evidence was used.

        Examples
        --------
        >>> from prognosis.network import _demo_network
        >>> import json
        >>> json.dumps(diagnose(_demo_network(), {"R1": 1}).to_dict())[:40]
        '{"evidence": {"R1": "1"}, "posterior": {'
        """
        posterior: dict[str, dict[str, float]] = {}
        for node, state, p in zip(
            self.posterior["node"],
            self.posterior["state"],
            self.posterior["probability"],
            strict=True,
        ):
            posterior.setdefault(str(node), {})[str(state)] = float(p)
        out: dict[str, Any] = {
            "evidence": dict(self.evidence),
            "posterior": posterior,
            "map": dict(self.map),
        }
        if self.soft_evidence:
            out["soft_evidence"] = {n: list(v) for n, v in self.soft_evidence.items()}
        return out


# ---------------------------------------------------------------------------------------
# Evidence checks
# ---------------------------------------------------------------------------------------


def _check_engine(engine: str) -> None:
    if engine not in ENGINES:
        raise NetworkSpecificationError(f"engine {engine!r} is unknown; expected one of {ENGINES}")


def _check_evidence(net: PrognosisNetwork, evidence: Mapping[str, Any] | None) -> dict[str, str]:
    if evidence is None:
        return {}
    if not isinstance(evidence, Mapping):
        raise NetworkSpecificationError(
            f"evidence: expected a mapping from node to state, found {type(evidence).__name__}"
        )
    checked = {net.check_node(n): net.check_state(n, s) for n, s in evidence.items()}
    return {n: checked[n] for n in net.nodes if n in checked}


def _check_soft_evidence(
    net: PrognosisNetwork,
    soft_evidence: Mapping[str, Any] | None,
    hard: Mapping[str, str],
) -> dict[str, tuple[float, ...]]:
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


def _check_targets(
    net: PrognosisNetwork, targets: Iterable[str] | None, hard: Mapping[str, str]
) -> list[str]:
    if targets is None:
        if net.has_layers and net.components:
            return list(net.components)
        return [n for n in net.nodes if n not in hard]
    if isinstance(targets, str):
        targets = [targets]
    chosen = {net.check_node(t) for t in targets}
    return [n for n in net.nodes if n in chosen]


# ---------------------------------------------------------------------------------------
# The pyAgrum engine
# ---------------------------------------------------------------------------------------


#: Largest joint table of the components that an engine keeps as a joint target.  pyAgrum
#: then answers a full component posterior with one joint posterior, marginalised here,
#: instead of one posterior call per component: 0.5 ms instead of 2.0 ms on the learned
#: drive network (11 binary components, 2,048 entries).  Larger networks (a train of 16
#: drives) keep the per-node posteriors.
JOINT_TARGET_LIMIT = 4096


class _GumEngine:
    """A ``gum.BayesNet`` mirroring a network, with one reusable inference engine."""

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
        self.ie.eraseAllEvidence()
        self.current = {}

    def infer(self, evidence: Mapping[str, str | tuple[float, ...]]) -> None:
        try:
            self.set_evidence(evidence)
            self.ie.makeInference()
        except gum.IncompatibleEvidence as err:
            self.reset()
            raise InferenceError(_zero_message(evidence)) from err

    def marginals(
        self, targets: Sequence[str], evidence: Mapping[str, Any]
    ) -> dict[str, np.ndarray]:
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
            raise InferenceError(_zero_message(evidence)) from err


def _gum_engine(net: PrognosisNetwork, engine: str = "pyagrum") -> _GumEngine:
    return net.cached_engine(engine, lambda: _GumEngine(net, _GUM_ALGORITHMS[engine]))


def _zero_message(evidence: Mapping[str, Any]) -> str:
    shown = {n: (v if isinstance(v, str) else list(v)) for n, v in evidence.items()}
    return f"evidence {shown} has probability zero under the network"


def _gum_joint(
    engine: _GumEngine, variables: Sequence[str], evidence: Mapping[str, Any]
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
        raise InferenceError(_zero_message(evidence)) from err
    axes = list(reversed(tensor.names))
    return np.transpose(
        np.asarray(tensor.toarray(), dtype=float), [axes.index(v) for v in variables]
    )


# ---------------------------------------------------------------------------------------
# Engine-independent primitives
# ---------------------------------------------------------------------------------------


def _marginals(
    net: PrognosisNetwork,
    engine: str,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    targets: Sequence[str],
    *,
    evidence_probability: bool = False,
) -> tuple[dict[str, np.ndarray], float | None]:
    _check_constant_factors(net, hard)
    queried = [*targets, *_witnesses(net, hard, soft, targets)]
    if engine in _GUM_ALGORITHMS:
        gum_engine = _gum_engine(net, engine)
        gum_engine.infer({**hard, **soft})
        result = gum_engine.marginals(queried, {**hard, **soft})
        probability = None
        if evidence_probability:
            probability = float(gum_engine.ie.evidenceProbability()) if (hard or soft) else 1.0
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
                raise InferenceError(_zero_message({**hard}))


def _witnesses(
    net: PrognosisNetwork,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    targets: Sequence[str],
) -> tuple[str, ...]:
    key = (frozenset(hard), frozenset(soft), tuple(targets))
    cache: dict[Any, tuple[str, ...]] = net.cached_engine("witnesses", dict)
    if key in cache:
        return cache[key]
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
    if len(cache) > 1024:
        cache.clear()
    cache[key] = tuple(witnesses)
    return cache[key]


def _joint(
    net: PrognosisNetwork,
    engine: str,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    variables: Sequence[str],
) -> np.ndarray:
    if engine in _GUM_ALGORITHMS:
        return _gum_joint(_gum_engine(net, engine), variables, {**hard, **soft})
    return ve_joint(net, variables, hard, soft)


def _joint_size(net: PrognosisNetwork, nodes: Sequence[str]) -> int:
    return math.prod(len(net.states[n]) for n in nodes)


# ---------------------------------------------------------------------------------------
# diagnose
# ---------------------------------------------------------------------------------------


def diagnose(
    net: PrognosisNetwork,
    evidence: Mapping[str, Any] | None,
    *,
    engine: Engine = "pyagrum-ss",
    soft_evidence: Mapping[str, Any] | None = None,
    targets: Iterable[str] | None = None,
    explanation: Explanation = "mpe",
    max_joint_states: int = 1 << 16,
    evidence_probability: bool = False,
) -> Diagnosis:
    """Posterior of the target nodes and the most probable explanation of the evidence.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    evidence : Mapping[str, str or int] or None
        Hard evidence, node to state (for example ``{"R1": 1, "R2": 0}``).
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        ``"pyagrum-ss"`` (Shafer-Shenoy, cached on the network; the default, fastest
        for full posteriors), ``"pyagrum"`` (LazyPropagation, cached likewise) or
        ``"pgmpy"`` (variable elimination, the slow reference).  All are exact.
    soft_evidence : Mapping[str, sequence of float or Mapping[str, float]], optional
        Likelihood evidence: per node, one non-negative likelihood per state (a
        sequence in state order, or a mapping state to likelihood).
    targets : iterable of str, optional
        Nodes whose posterior to report (default: the components, or every unobserved
        node when the network has no layers).  Observed nodes may be targets; their
        posterior is the point mass on the observation.
    explanation : {"mpe", "map", "none"}, optional
        ``"mpe"``: the most probable explanation, the joint argmax of
        ``P(x | e)`` over *all* unobserved nodes (max-product), reported on the
        explanation nodes.  ``"map"``: the marginal MAP over the explanation nodes,
        ``argmax_c P(c | e)`` with every other node summed out.  ``"none"``: skip.
        The explanation nodes are the unobserved components, or all unobserved nodes
        when the network has no layers.  ``"mpe"`` is computed by exact max-product
        variable elimination on the network's CPDs, whichever the engine (pyAgrum
        3.3.1's own ``mpe`` fails on some networks), and scales like inference itself;
        ``"map"`` asks the engine for the joint table of the explanation nodes (as
        pgmpy's ``map_query`` does), which is only feasible for a handful of nodes: see
        ``max_joint_states``.
    max_joint_states : int, optional
        Largest joint table that ``"map"`` may build.
    evidence_probability : bool, optional
        Also compute ``P(e)`` (pyAgrum engines only; it costs about as much as the
        posteriors themselves on small networks, so it is off by default).

    Returns
    -------
    Diagnosis
        Evidence used, posterior table, explanation and its probability.

    Raises
    ------
    NetworkSpecificationError
        If an evidence or target node is unknown, a state is unknown, a node has both
        hard and soft evidence, a likelihood vector is malformed, or the engine or
        explanation is unknown.
    InferenceError
        If the evidence has probability zero, ``"map"`` would need a joint table larger
        than ``max_joint_states``, or the network is too densely connected for exact MPE.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> net = _demo_network()
    >>> d = diagnose(net, {"R1": "1"})
    >>> d.posterior
         node   state  probability
    0  stator      ok     0.846154
    1  stator  faulty     0.153846
    >>> d.map, round(d.map_probability, 6)
    (mappingproxy({'stator': 'ok'}), 0.846154)
    >>> round(diagnose(net, {"R1": "1"}, engine="pgmpy").probability("stator", "faulty"), 6)
    0.153846

    References
    ----------
    .. [1] Madsen, A. L. and Jensen, F. V., "Lazy propagation: a junction tree inference
       algorithm based on lazy evaluation", *Artificial Intelligence* 113, 1999.
    .. [2] Dawid, A. P., "Applications of a general propagation algorithm for
       probabilistic expert systems", *Statistics and Computing* 2, 1992 (max-product,
       most probable configuration).
    .. [3] Park, J. D. and Darwiche, A., "Complexity results and approximation
       strategies for MAP explanations", *JAIR* 21, 2004 (marginal MAP).
    """
    _check_engine(engine)
    if explanation not in ("mpe", "map", "none"):
        raise NetworkSpecificationError(
            f"explanation {explanation!r} is unknown; expected 'mpe', 'map' or 'none'"
        )
    hard = _check_evidence(net, evidence)
    soft = _check_soft_evidence(net, soft_evidence, hard)
    chosen = _check_targets(net, targets, hard)
    marginals, probability_of_evidence = _marginals(
        net, engine, hard, soft, chosen, evidence_probability=evidence_probability
    )

    explained: dict[str, str] = {}
    map_probability: float | None = None
    if explanation != "none":
        explained, map_probability = _explain(
            net, engine, hard, soft, explanation, max_joint_states
        )

    nodes: list[str] = []
    states: list[str] = []
    probabilities: list[float] = []
    for target in chosen:
        for state, p in zip(net.states[target], marginals[target], strict=True):
            nodes.append(target)
            states.append(state)
            probabilities.append(float(p))
    posterior = pd.DataFrame(
        {"node": nodes, "state": states, "probability": np.asarray(probabilities, dtype=float)}
    )
    return Diagnosis(
        evidence=MappingProxyType(hard),
        soft_evidence=MappingProxyType(soft),
        posterior=posterior,
        map=MappingProxyType(explained),
        map_probability=map_probability,
        explanation=explanation,
        engine=engine,
        evidence_probability=probability_of_evidence,
    )


def _explanation_nodes(net: PrognosisNetwork, hard: Mapping[str, str]) -> list[str]:
    if net.has_layers and net.components:
        return [c for c in net.components if c not in hard]
    return [n for n in net.nodes if n not in hard]


def _explain(
    net: PrognosisNetwork,
    engine: str,
    hard: Mapping[str, str],
    soft: Mapping[str, tuple[float, ...]],
    explanation: str,
    max_joint_states: int,
) -> tuple[dict[str, str], float | None]:
    nodes = _explanation_nodes(net, hard)
    unobserved = [n for n in net.nodes if n not in hard]
    if not unobserved or (explanation == "map" and not nodes):
        return {}, 1.0
    if explanation == "mpe":
        assignment, probability = _max_product_mpe(net, hard, soft)
        return {n: assignment[n] for n in nodes}, probability
    size = _joint_size(net, nodes)
    if size > max_joint_states:
        raise InferenceError(
            f"explanation 'map' with engine '{engine}' needs the joint table of {len(nodes)} "
            f"nodes ({size} states, limit max_joint_states={max_joint_states}); use "
            "explanation='mpe' or explanation='none'"
        )
    table = _joint(net, engine, hard, soft, nodes)
    flat = int(np.argmax(table))  # first maximum in C order: deterministic tie-break
    index = np.unravel_index(flat, table.shape)
    assignment = {n: net.states[n][i] for n, i in zip(nodes, index, strict=True)}
    return assignment, float(table.flat[flat])


# ---------------------------------------------------------------------------------------
# Most probable explanation: max-product variable elimination
# ---------------------------------------------------------------------------------------

# pyAgrum 3.3.1's LazyPropagation.mpe() / mpeLog2Posterior() fail with "FatalError: Empty
# tensor" on some networks with hard evidence (for example 4 components, 2 variables and
# 6 residuals, one alarmed), whatever the barren-node and relevance settings; pgmpy's
# map_query materialises the joint.  So the MPE is computed here, by max-product variable
# elimination in log space (max-sum) over the network's own CPDs, with the normalising
# constant from the same elimination in sum mode; both are exact and checked against
# enumeration in the tests.

_MAX_FACTOR_ENTRIES = 1 << 24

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


def _elimination_order(factors: Sequence[_Factor], net: PrognosisNetwork) -> list[str]:
    neighbours: dict[str, set[str]] = {}
    for variables, _ in factors:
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
    return order


def _max_product_mpe(
    net: PrognosisNetwork, hard: Mapping[str, str], soft: Mapping[str, tuple[float, ...]]
) -> tuple[dict[str, str], float]:
    factors, constant = _log_factors(net, hard, soft)
    orders = net.cached_engine("mpe-orders", dict)
    key = (frozenset(hard), frozenset(soft))
    if key not in orders:  # the order depends only on which nodes are observed
        if len(orders) > 256:
            orders.clear()
        orders[key] = _elimination_order(factors, net)
    order = orders[key]
    traceback: list[tuple[str, tuple[str, ...], np.ndarray]] = []
    log_max = _eliminate(factors, order, net, traceback)
    log_evidence = _eliminate(factors, order, net, None)
    if not np.isfinite(log_evidence + constant):
        raise InferenceError(_zero_message({**hard, **soft}))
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


# ---------------------------------------------------------------------------------------
# propagation paths
# ---------------------------------------------------------------------------------------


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
    .. [1] REFERENCES.md, section C.1, item 5 (most likely propagation path as a
       Viterbi-style max-product path over the middle layer).
    .. [2] Pearl, J., *Probabilistic Reasoning in Intelligent Systems*, Morgan
       Kaufmann, 1988, section 5.3 (belief revision, most probable explanations).
    """
    _check_engine(engine)
    if top is not None and (not isinstance(top, int) or top < 1):
        raise NetworkSpecificationError(f"top={top!r}: expected a positive integer or None")
    if not net.has_layers:
        raise NetworkSpecificationError(
            f"network '{net.name}' has no layer information; propagation paths need "
            "components and residuals (load it with infer_layers=True)"
        )
    hard = _check_evidence(net, evidence)
    soft = _check_soft_evidence(net, soft_evidence, hard)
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
        marginals, _ = _marginals(net, engine, self.hard, self.soft, components)
        for component, distribution in marginals.items():
            self.memo[((), component)] = distribution

    def conditional(self, prefix: tuple[tuple[str, str], ...], node: str) -> np.ndarray:
        key = (prefix, node)
        if key not in self.memo:
            fixed = dict(prefix)
            hard = {**self.hard, **fixed}
            # Soft evidence on a node fixed by the prefix is a constant factor: drop it.
            soft = {n: v for n, v in self.soft.items() if n not in fixed}
            marginals, _ = _marginals(self.net, self.engine, hard, soft, [node])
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


# ---------------------------------------------------------------------------------------
# batch diagnosis over an alarm log
# ---------------------------------------------------------------------------------------


def diagnose_batch(
    net: PrognosisNetwork,
    alarm_log: pd.DataFrame | str | os.PathLike[str],
    *,
    engine: Engine = "pyagrum-ss",
    id_columns: Sequence[str] = ("time", "train"),
    targets: Iterable[str] | None = None,
) -> pd.DataFrame:
    """Component posteriors for every row of an alarm log.

    Each row's evidence is its node columns (a residual's 0/1 flag, or any node's
    state); an empty cell (NaN) leaves that node unobserved.  Each distinct evidence
    pattern is computed once, so a long log of repeated patterns costs a few queries.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    alarm_log : pandas.DataFrame or path-like
        The log, or a CSV file holding it.  Columns: the ``id_columns`` present (carried
        through unchanged) and one column per observed node.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine.
    id_columns : sequence of str, optional
        Columns that identify a row rather than observe a node.
    targets : iterable of str, optional
        Nodes to report (default: the components, or every node not observed in the log
        when the network has no layers).

    Returns
    -------
    pandas.DataFrame
        Same index and row order as the log: the id columns present, then for each
        target node and each of its states other than the nominal one a column holding
        the posterior probability of that state.  The column is named after the node when
        the node has exactly one such state (a binary component: ``P(faulty | e)``),
        ``"<node>=<state>"`` otherwise.

    Raises
    ------
    NetworkSpecificationError
        If the file is missing or unreadable, a column is neither an id column nor a
        node, a cell is not a state of its node, or a target is unknown.
    InferenceError
        If a row's evidence has probability zero (the message names the first such row).

    Examples
    --------
    >>> import pandas as pd
    >>> from prognosis.network import _demo_network
    >>> log = pd.DataFrame({"time": [0.0, 1.0, 2.0], "train": ["T1"] * 3, "R1": [0, 1, 1]})
    >>> diagnose_batch(_demo_network(), log).round(6)
       time train    stator
    0   0.0    T1  0.001062
    1   1.0    T1  0.153846
    2   2.0    T1  0.153846

    References
    ----------
    .. [1] Madsen, A. L. and Jensen, F. V., "Lazy propagation: a junction tree inference
       algorithm based on lazy evaluation", *Artificial Intelligence* 113, 1999.
    """
    _check_engine(engine)
    log = _read_log(alarm_log)
    ids = [c for c in log.columns if c in set(id_columns)]
    observed = [c for c in log.columns if c not in set(id_columns)]
    for column in observed:
        if column not in net.states:
            raise NetworkSpecificationError(
                f"alarm log column {column!r} is not a node of the network; expected a node "
                f"name or one of the id columns {tuple(id_columns)}"
            )
    observed = [n for n in net.nodes if n in set(observed)]
    if targets is None:
        chosen = (
            list(net.components)
            if (net.has_layers and net.components)
            else [n for n in net.nodes if n not in set(observed)]
        )
    else:
        chosen = _check_targets(net, targets, {})

    patterns: dict[tuple[str | None, ...], list[int]] = {}
    cells = {c: _log_cells(net, log, c) for c in observed}
    for position in range(len(log)):
        key = tuple(cells[c][position] for c in observed)
        patterns.setdefault(key, []).append(position)

    columns = _batch_columns(net, chosen)
    out = np.empty((len(log), len(columns)), dtype=float)
    for key, positions in patterns.items():
        hard = {c: s for c, s in zip(observed, key, strict=True) if s is not None}
        try:
            marginals, _ = _marginals(net, engine, hard, {}, chosen)
        except InferenceError as err:
            label = _plain(log.index[positions[0]])
            raise InferenceError(
                f"alarm log row {label!r}: evidence {hard} has probability zero under the network"
            ) from err
        row = [float(marginals[node][net.states[node].index(state)]) for _, node, state in columns]
        out[positions, :] = row
    logger.debug("diagnose_batch: %d rows, %d distinct patterns", len(log), len(patterns))
    result = log.loc[:, ids].copy()
    for j, (name, _, _) in enumerate(columns):
        result[name] = out[:, j]
    return result


def _read_log(alarm_log: pd.DataFrame | str | os.PathLike[str]) -> pd.DataFrame:
    if isinstance(alarm_log, pd.DataFrame):
        return alarm_log
    path = os.fspath(alarm_log)
    if not os.path.isfile(path):
        raise NetworkSpecificationError(f"alarm log file '{path}' does not exist")
    try:
        return pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as err:
        text = " ".join(str(err).split())
        raise NetworkSpecificationError(
            f"alarm log file '{path}' is not a readable CSV file: {text}"
        ) from err


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python value (so that messages print 11, not np.int64(11))."""
    return value.item() if isinstance(value, np.generic) else value


def _log_cells(net: PrognosisNetwork, log: pd.DataFrame, column: str) -> list[str | None]:
    states = net.states[column]
    cells: list[str | None] = []
    for label, value in zip(log.index, log[column].tolist(), strict=True):
        if value is None or (isinstance(value, float) and math.isnan(value)):
            cells.append(None)
            continue
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            text = str(int(value))  # a CSV column with empty cells is read as float
        elif isinstance(value, bool | np.bool_):
            text = repr(value)
        else:
            text = str(value)
        if text not in states:
            raise NetworkSpecificationError(
                f"alarm log row {_plain(label)!r}, column '{column}': unknown state "
                f"{_plain(value)!r}; "
                f"expected one of {states}"
            )
        cells.append(text)
    return cells


def _batch_columns(net: PrognosisNetwork, targets: Sequence[str]) -> list[tuple[str, str, str]]:
    columns: list[tuple[str, str, str]] = []
    for node in targets:
        nominal = net.nominal_state(node)
        reported = [s for s in net.states[node] if s != nominal]
        for state in reported:
            name = node if len(reported) == 1 else f"{node}={state}"
            columns.append((name, node, state))
    return columns
