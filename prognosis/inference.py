"""Diagnosis queries on a PrognosisNetwork: diagnose() and Diagnosis, one import for all.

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
  large networks (measured with pgmpy 1.1.2: 0.30 s for a full posterior at 20
  components).

Public queries: :func:`diagnose` (posterior marginals plus the most probable
explanation, defined here), :func:`propagation_paths` (ranked fault-propagation paths,
:mod:`prognosis.paths`) and :func:`diagnose_batch` (component posteriors for every row
of an alarm log, each distinct evidence pattern computed once, :mod:`prognosis.batch`).
The engines are in :mod:`prognosis.engines`, the argument checks in
:mod:`prognosis.evidence`, the most probable explanation in :mod:`prognosis.mpe`.

Evidence is a mapping from node to state name; integers are read as their decimal
text, so ``{"R1": 1}`` means ``{"R1": "1"}``.  Soft (likelihood, "virtual") evidence
is a mapping from node to one non-negative likelihood per state.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import pandas as pd

from prognosis import engines
from prognosis.batch import diagnose_batch
from prognosis.engines import JOINT_TARGET_LIMIT, joint, joint_size
from prognosis.evidence import (
    ENGINES,
    Engine,
    check_engine,
    check_evidence,
    check_soft_evidence,
    check_targets,
)
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.mpe import max_product_mpe
from prognosis.network_model import PrognosisNetwork
from prognosis.paths import propagation_paths

__all__ = [
    "ENGINES",
    "JOINT_TARGET_LIMIT",
    "Diagnosis",
    "diagnose",
    "propagation_paths",
    "diagnose_batch",
]

logger = logging.getLogger(__name__)


Explanation = Literal["mpe", "map", "none"]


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
    check_engine(engine)
    if explanation not in ("mpe", "map", "none"):
        raise NetworkSpecificationError(
            f"explanation {explanation!r} is unknown; expected 'mpe', 'map' or 'none'"
        )
    hard = check_evidence(net, evidence)
    soft = check_soft_evidence(net, soft_evidence, hard)
    chosen = check_targets(net, targets, hard)
    marginals, probability_of_evidence = engines.marginals(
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
        assignment, probability = max_product_mpe(net, hard, soft)
        return {n: assignment[n] for n in nodes}, probability
    size = joint_size(net, nodes)
    if size > max_joint_states:
        raise InferenceError(
            f"explanation 'map' with engine '{engine}' needs the joint table of {len(nodes)} "
            f"nodes ({size} states, limit max_joint_states={max_joint_states}); use "
            "explanation='mpe' or explanation='none'"
        )
    table = joint(net, engine, hard, soft, nodes)
    flat = int(np.argmax(table))  # first maximum in C order: deterministic tie-break
    index = np.unravel_index(flat, table.shape)
    assignment = {n: net.states[n][i] for n, i in zip(nodes, index, strict=True)}
    return assignment, float(table.flat[flat])


# pyAgrum 3.3.1's LazyPropagation.mpe() / mpeLog2Posterior() fail with "FatalError: Empty
# tensor" on some networks with hard evidence (for example 4 components, 2 variables and
# 6 residuals, one alarmed), whatever the barren-node and relevance settings; pgmpy's
# map_query materialises the joint.  So the MPE is computed here, by max-product variable
# elimination in log space (max-sum) over the network's own CPDs, with the normalising
# constant from the same elimination in sum mode; both are exact and checked against
# enumeration in the tests.


