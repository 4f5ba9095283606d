"""Bayesian-network container of :mod:`prognosis`, and its adapter to pgmpy.

This is the only module of the project that imports pgmpy (DESIGN "Imports go one
way"; STYLE section 2).  It holds

- the structure checks for the layered fault-propagation DAG handed over by the
  propagation builder (component roots, variable nodes, residual leaves);
- :class:`TableCPD`, a pgmpy-free, immutable conditional probability table;
- :class:`PrognosisNetwork`, the validated wrapper around a pgmpy
  ``DiscreteBayesianNetwork`` that records which nodes are components, variables and
  residuals, and caches inference engines;
- CPD estimation with pgmpy's Bayesian estimators (BDeu or Dirichlet priors, never
  maximum likelihood, whose unseen parent configurations get a silent uniform column);
- reading and writing BIF and XMLBIF through pgmpy's readers and writers;
- the variable-elimination query adapter used by :mod:`prognosis.inference` as the
  reference engine.

Conventions: a CPD's ``values`` has one row per state of the node and one column per
configuration of its parents, parents in C order (the last parent changes fastest),
as in pgmpy and in BIF files.  Networks that this module builds order every CPD's
parents by name (pgmpy's estimators do the same).
"""

from __future__ import annotations

import functools
import logging
import math
import re
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, TypeVar

import networkx as nx
import numpy as np
import pandas as pd
import pyparsing as pp

from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.structure import (
    DEFAULT_STATES,
    LAYERS,
    LOAD_SUM_TOLERANCE,
    NETWORK_NAME,
    NODE_NAME,
    NOMINAL_STATES,
    SUM_TOLERANCE,
    WRITABLE_STATE,
    TableCPD,
    check_campaign_data,
    node_order,
    one_line,
    validate_structure,
)

# pgmpy's `pgmpy.inference` package imports the deprecated `pgmpy.estimators` package,
# whose __init__ emits a FutureWarning ("`pgmpy.estimators.StructureScore` is deprecated
# ...") at import time.  That is pgmpy's own noise, not something our code does: we
# never use `pgmpy.estimators`.  Silence exactly that warning, here only, so that
# `filterwarnings = error` keeps catching everything else.  (Star imports from
# `pgmpy.readwrite` and `pgmpy.inference` are broken in 1.1.2, see REFERENCES H: import
# names explicitly.)
with warnings.catch_warnings():
    warnings.filterwarnings(
        "ignore",
        message=r"`pgmpy\.estimators\.\w+` is deprecated",
        category=FutureWarning,
    )
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteBayesianNetwork
    from pgmpy.parameter_estimator import DiscreteBayesianEstimator
    from pgmpy.readwrite import BIFReader, BIFWriter, XMLBIFReader, XMLBIFWriter

__all__ = [
    "LAYERS",
    "DEFAULT_STATES",
    "NOMINAL_STATES",
    "TableCPD",
    "PrognosisNetwork",
    "validate_structure",
    "check_campaign_data",
    "fit_tabular_cpds",
    "build_prognosis_network",
    "save_network",
    "load_network",
    "ve_marginals",
    "ve_joint",
]

logger = logging.getLogger(__name__)

_T = TypeVar("_T")


# ---------------------------------------------------------------------------------------
# The network wrapper
# ---------------------------------------------------------------------------------------


class PrognosisNetwork:
    """A validated discrete Bayesian network with layer information.

    Build one with :func:`build_prognosis_network` (or
    :func:`prognosis.learning.learn_network`), or read one with :func:`load_network`;
    the constructor is not public.  The wrapper holds a pgmpy
    ``DiscreteBayesianNetwork`` that is never exposed for mutation, immutable
    :class:`TableCPD` copies of its CPDs, and a cache of inference engines that
    :mod:`prognosis.inference` fills on first use (an engine carries evidence between
    queries, so one network must not be queried from several threads at once).

    Attributes
    ----------
    name : str
        Network name (written into BIF/XMLBIF files).
    nodes : tuple of str
        All nodes, in a topological order: with layers, components by name, then
        variables (lexicographic topological order), then residuals by name; without
        layers, lexicographic topological order.
    states : Mapping[str, tuple of str]
        States of each node.
    parents : Mapping[str, tuple of str]
        Parents of each node, in the column order of its CPD.
    layers : Mapping[str, str or None]
        Layer of each node, or ``None`` for every node of a network read from a file
        that does not record layers.
    components, variables, residuals : tuple of str
        Nodes of each layer, in node order (empty when layers are unknown).
    has_layers : bool
        Whether every node has a known layer: ``True`` for networks built from a
        layered structure or read from a file that records layers.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph([("stator", "R1")])
    >>> nx.set_node_attributes(g, {"stator": "component", "R1": "residual"}, "layer")
    >>> net = build_prognosis_network(g, {
    ...     "stator": TableCPD("stator", ("ok", "faulty"), [0.99, 0.01]),
    ...     "R1": TableCPD("R1", ("0", "1"), [[0.95, 0.1], [0.05, 0.9]],
    ...                    parents=("stator",), parent_states=(("ok", "faulty"),)),
    ... })
    >>> net
    PrognosisNetwork(name='prognosis', nodes=2, components=1, variables=0, residuals=1)
    """

    __slots__ = (
        "_model",
        "_cpds",
        "_engines",
        "name",
        "nodes",
        "states",
        "parents",
        "layers",
        "components",
        "variables",
        "residuals",
        "has_layers",
        "_index",
        "_sealed",
    )

    def __init__(
        self,
        model: DiscreteBayesianNetwork,
        layers: Mapping[str, str | None],
        *,
        _token: object = None,
    ) -> None:
        if _token is not _CONSTRUCT:
            raise TypeError(
                "PrognosisNetwork is built by build_prognosis_network(), "
                "prognosis.learning.learn_network() or load_network()"
            )
        self._model = model
        graph = nx.DiGraph()
        graph.add_nodes_from(model.nodes)
        graph.add_edges_from(model.edges)
        nodes = tuple(node_order(graph, layers))
        cpds: dict[str, TableCPD] = {}
        for node in nodes:
            cpd = model.get_cpds(node)
            evidence = tuple(cpd.variables[1:])
            cpds[node] = TableCPD(
                node,
                tuple(str(s) for s in cpd.state_names[node]),
                np.asarray(cpd.get_values(), dtype=float),
                parents=evidence,
                parent_states=tuple(tuple(str(s) for s in cpd.state_names[p]) for p in evidence),
            )
        self._cpds = MappingProxyType(cpds)
        self._engines: dict[str, Any] = {}
        self.name = str(model.name) if model.name else "prognosis"
        self.nodes = nodes
        self._index = MappingProxyType({n: i for i, n in enumerate(nodes)})
        self.states = MappingProxyType({n: cpds[n].states for n in nodes})
        self.parents = MappingProxyType({n: cpds[n].parents for n in nodes})
        self.layers = MappingProxyType({n: layers.get(n) for n in nodes})
        self.components = tuple(n for n in nodes if self.layers[n] == "component")
        self.variables = tuple(n for n in nodes if self.layers[n] == "variable")
        self.residuals = tuple(n for n in nodes if self.layers[n] == "residual")
        self.has_layers = all(layer is not None for layer in self.layers.values())
        self._sealed = True

    def __repr__(self) -> str:
        return (
            f"PrognosisNetwork(name={self.name!r}, nodes={len(self.nodes)}, "
            f"components={len(self.components)}, variables={len(self.variables)}, "
            f"residuals={len(self.residuals)})"
        )

    __hash__ = None  # type: ignore[assignment]  # holds a mutable engine cache

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_sealed", False):
            raise AttributeError(f"PrognosisNetwork is read-only: cannot set {name!r}")
        object.__setattr__(self, name, value)

    def cpd(self, node: str) -> TableCPD:
        """The conditional probability table of one node.

        Parameters
        ----------
        node : str
            A node of the network.

        Returns
        -------
        TableCPD
            Immutable copy of the node's CPD.

        Raises
        ------
        NetworkSpecificationError
            If ``node`` is not in the network.

        Examples
        --------
        >>> _demo_network().cpd("R1").column({"stator": "faulty"})
        {'0': 0.1, '1': 0.9}
        """
        self.check_node(node)
        return self._cpds[node]

    def check_node(self, node: Any) -> str:
        """Return ``node`` if it names a node of the network, else raise.

        Parameters
        ----------
        node : object
            Candidate node name.

        Returns
        -------
        str
            The node name.

        Raises
        ------
        NetworkSpecificationError
            If ``node`` is not in the network.

        Examples
        --------
        >>> _demo_network().check_node("R9")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        prognosis.exceptions.NetworkSpecificationError: unknown node 'R9'; expected one of ...
        """
        if node not in self._index:
            shown = ", ".join(self.nodes[:8]) + (", ..." if len(self.nodes) > 8 else "")
            raise NetworkSpecificationError(
                f"unknown node {node!r}; expected one of the network's "
                f"{len(self.nodes)} nodes ({shown})"
            )
        return str(node)

    def check_state(self, node: str, state: Any) -> str:
        """Return the state name ``str(state)`` if ``node`` has it, else raise.

        Parameters
        ----------
        node : str
            A node of the network.
        state : object
            Candidate state; integers are read as their decimal text (``1`` -> ``"1"``).

        Returns
        -------
        str
            The state name.

        Raises
        ------
        NetworkSpecificationError
            If the node is unknown or has no such state.

        Examples
        --------
        >>> _demo_network().check_state("R1", 1)
        '1'
        """
        self.check_node(node)
        if isinstance(state, bool) or not isinstance(state, (str, int, np.integer)):
            raise NetworkSpecificationError(
                f"node '{node}': state {state!r} is not a state name; "
                f"expected one of {self.states[node]}"
            )
        text = str(state)
        if text not in self.states[node]:
            raise NetworkSpecificationError(
                f"node '{node}': unknown state {text!r}; expected one of {self.states[node]}"
            )
        return text

    def nominal_state(self, node: str) -> str | None:
        """The nominal (fault-free) state of a node, if its layer defines one.

        Parameters
        ----------
        node : str
            A node of the network.

        Returns
        -------
        str or None
            ``"ok"``, ``"normal"`` or ``"0"`` for a component, variable or residual that
            has that state; ``None`` when the layer is unknown.

        Raises
        ------
        NetworkSpecificationError
            If ``node`` is not in the network.

        Examples
        --------
        >>> _demo_network().nominal_state("stator")
        'ok'
        """
        self.check_node(node)
        layer = self.layers[node]
        if layer is None:
            return None
        nominal = NOMINAL_STATES[layer]
        return nominal if nominal in self.states[node] else None

    def to_digraph(self) -> nx.DiGraph:
        """The structure as a networkx graph with ``layer`` and ``states`` attributes.

        Returns
        -------
        networkx.DiGraph
            A new, mutable graph (``layer`` is ``None`` where unknown).

        Examples
        --------
        >>> sorted(_demo_network().to_digraph().edges)
        [('stator', 'R1')]
        """
        graph = nx.DiGraph()
        for node in self.nodes:
            graph.add_node(node, layer=self.layers[node], states=self.states[node])
        for node in self.nodes:
            graph.add_edges_from((p, node) for p in self.parents[node])
        return graph

    def cached_engine(self, key: str, factory: Callable[[], _T]) -> _T:
        """Return the engine cached under ``key``, building it with ``factory`` once.

        Parameters
        ----------
        key : str
            Engine name, for example ``"pyagrum"``.
        factory : callable
            Builds the engine on first use.

        Returns
        -------
        object
            The cached engine.

        Examples
        --------
        >>> net = _demo_network()
        >>> net.cached_engine("demo", dict) is net.cached_engine("demo", dict)
        True
        """
        if key not in self._engines:
            self._engines[key] = factory()
        return self._engines[key]  # type: ignore[no-any-return]

    def drop_engine(self, key: str) -> None:
        """Forget the engine cached under ``key`` (no error if there is none).

        Parameters
        ----------
        key : str
            Engine name.

        Returns
        -------
        None

        Examples
        --------
        >>> net = _demo_network()
        >>> first = net.cached_engine("demo", dict)
        >>> net.drop_engine("demo")
        >>> net.cached_engine("demo", dict) is first
        False
        """
        self._engines.pop(key, None)


_CONSTRUCT = object()


def build_prognosis_network(
    structure: nx.DiGraph,
    cpds: Mapping[str, TableCPD],
    *,
    name: str = "prognosis",
) -> PrognosisNetwork:
    """Assemble a validated network from a layered structure and one CPD per node.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`validate_structure`.
    cpds : Mapping[str, TableCPD]
        One CPD per node; its parents must be the node's parents in ``structure`` (any
        order) with the same states.
    name : str, optional
        Network name: letters, digits, ``_`` and ``-``.

    Returns
    -------
    PrognosisNetwork
        The network, layers recorded.

    Raises
    ------
    NetworkSpecificationError
        If the structure is invalid, a CPD is missing or belongs to no node, or a CPD
        disagrees with the structure (parents, states).

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph([("stator", "R1")])
    >>> nx.set_node_attributes(g, {"stator": "component", "R1": "residual"}, "layer")
    >>> net = build_prognosis_network(g, {
    ...     "stator": TableCPD("stator", ("ok", "faulty"), [0.99, 0.01]),
    ...     "R1": TableCPD("R1", ("0", "1"), [[0.95, 0.1], [0.05, 0.9]],
    ...                    parents=("stator",), parent_states=(("ok", "faulty"),)),
    ... })
    >>> net.components, net.residuals
    (('stator',), ('R1',))

    References
    ----------
    .. [1] Ankan, A. and Textor, J., "pgmpy: A Python toolkit for Bayesian networks",
       *Journal of Machine Learning Research* 25(265), 2024.
    """
    structure = validate_structure(structure)
    if not isinstance(name, str) or not NETWORK_NAME.fullmatch(name):
        raise NetworkSpecificationError(
            f"network name {name!r}: expected letters, digits, '_' or '-'"
        )
    extra = sorted(set(cpds) - set(structure.nodes))
    if extra:
        raise NetworkSpecificationError(
            f"CPD given for node '{extra[0]}', which is not in the structure"
        )
    model = DiscreteBayesianNetwork()
    model.add_nodes_from(structure.nodes)
    model.add_edges_from(structure.edges)
    model.name = name
    tabular = []
    for node in structure.nodes:
        if node not in cpds:
            raise NetworkSpecificationError(f"node '{node}' has no CPD; expected one per node")
        cpd = cpds[node]
        if not isinstance(cpd, TableCPD):
            raise NetworkSpecificationError(
                f"CPD of node '{node}': expected a TableCPD, found {type(cpd).__name__}"
            )
        if cpd.node != node:
            raise NetworkSpecificationError(
                f"CPD given for node '{node}' is the CPD of node '{cpd.node}'"
            )
        states = structure.nodes[node]["states"]
        if cpd.states != states:
            raise NetworkSpecificationError(
                f"CPD of node '{node}': states {cpd.states}; expected {states} (structure)"
            )
        expected_parents = set(structure.predecessors(node))
        if set(cpd.parents) != expected_parents or len(cpd.parents) != len(expected_parents):
            raise NetworkSpecificationError(
                f"CPD of node '{node}': parents {cpd.parents}; expected "
                f"{tuple(sorted(expected_parents))} (structure)"
            )
        for parent, pstates in zip(cpd.parents, cpd.parent_states, strict=True):
            if pstates != structure.nodes[parent]["states"]:
                raise NetworkSpecificationError(
                    f"CPD of node '{node}': parent '{parent}' states {pstates}; expected "
                    f"{structure.nodes[parent]['states']} (structure)"
                )
        tabular.append(_to_pgmpy_cpd(cpd))
        model.nodes[node]["layer"] = structure.nodes[node]["layer"]
    model.add_cpds(*tabular)
    _check_pgmpy_model(model, source="network")
    layers = {n: structure.nodes[n]["layer"] for n in structure.nodes}
    return PrognosisNetwork(model, layers, _token=_CONSTRUCT)


def _to_pgmpy_cpd(cpd: TableCPD) -> TabularCPD:
    state_names = {cpd.node: list(cpd.states)}
    state_names.update({p: list(s) for p, s in zip(cpd.parents, cpd.parent_states, strict=True)})
    return TabularCPD(
        cpd.node,
        len(cpd.states),
        np.array(cpd.values),
        evidence=list(cpd.parents) or None,
        evidence_card=[len(s) for s in cpd.parent_states] or None,
        state_names=state_names,
    )


def _check_pgmpy_model(model: DiscreteBayesianNetwork, *, source: str) -> None:
    try:
        model.check_model()
    except ValueError as err:
        raise NetworkSpecificationError(f"{source}: {one_line(err)}") from err


# ---------------------------------------------------------------------------------------
# Learning with pgmpy's Bayesian estimator
# ---------------------------------------------------------------------------------------


def fit_tabular_cpds(
    structure: nx.DiGraph,
    data: pd.DataFrame,
    *,
    nodes: Iterable[str] | None = None,
    prior_type: Literal["BDeu", "dirichlet"] = "BDeu",
    equivalent_sample_size: float = 5.0,
    pseudo_counts: float | Mapping[str, Any] | None = None,
) -> dict[str, TableCPD]:
    """Estimate full CPTs from campaign statistics with a Bayesian (Dirichlet) prior.

    Uses pgmpy's ``DiscreteBayesianEstimator``.  Counts are taken over all rows; the
    estimate of column ``j`` is ``(N_ijk + a_ijk) / sum_k (N_ijk + a_ijk)``.  With the
    BDeu prior ``a_ijk = ESS / (r_i q_i)`` (``r_i`` states, ``q_i`` parent
    configurations), so an unseen parent configuration gets the uniform column *because
    the prior says so*; with a Dirichlet prior it gets the normalised pseudo counts.
    Maximum likelihood (zero pseudo counts) is refused: its unseen columns are 0/0.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`validate_structure`.
    data : pandas.DataFrame
        Campaign table, see :func:`check_campaign_data`.
    nodes : iterable of str, optional
        Nodes whose CPDs to estimate (default: all).
    prior_type : {"BDeu", "dirichlet"}, optional
        Prior family.
    equivalent_sample_size : float, optional
        BDeu equivalent sample size per node (must be > 0).
    pseudo_counts : float or Mapping[str, float or array_like], optional
        Dirichlet pseudo counts: one positive number for every cell, or per node a
        number or an array of shape ``(states, parent configurations)`` with parents in
        sorted order.  Nodes missing from the mapping get 1 (the K2 prior).

    Returns
    -------
    dict of str to TableCPD
        One CPD per requested node, parents sorted by name, in node order.

    Raises
    ------
    NetworkSpecificationError
        If the structure or the data are invalid, a node is unknown, the prior type is
        unknown, or the prior has a non-positive pseudo count or a wrong shape.

    Examples
    --------
    >>> import networkx as nx, pandas as pd
    >>> g = nx.DiGraph([("c", "R")])
    >>> nx.set_node_attributes(g, {"c": "component", "R": "residual"}, "layer")
    >>> df = pd.DataFrame({"c": ["ok", "ok", "faulty"], "R": ["0", "0", "1"]})
    >>> cpd = fit_tabular_cpds(g, df, equivalent_sample_size=4.0)["R"]
    >>> [round(p, 4) for p in cpd.column({"c": "faulty"}).values()]  # (0+1)/(1+2), (1+1)/3
    [0.3333, 0.6667]

    References
    ----------
    .. [1] Heckerman, D., Geiger, D. and Chickering, D. M., "Learning Bayesian
       networks: the combination of knowledge and statistical data", *Machine
       Learning* 20, 1995, pp. 197-243 (BDe/BDeu).
    .. [2] REFERENCES.md, section H (pgmpy's ``DiscreteMLE`` leaves unseen columns
       uniform without saying so).
    """
    structure = validate_structure(structure)
    table = check_campaign_data(structure, data)
    targets = list(structure.nodes) if nodes is None else [str(n) for n in nodes]
    for node in targets:
        if node not in structure.nodes:
            raise NetworkSpecificationError(
                f"cannot fit CPD of unknown node '{node}'; expected a node of the structure"
            )
    if not targets:
        return {}
    targets = [n for n in structure.nodes if n in set(targets)]
    if prior_type not in ("BDeu", "dirichlet"):
        raise NetworkSpecificationError(
            f"prior_type {prior_type!r} is unknown; expected 'BDeu' or 'dirichlet'"
        )
    ess = float(equivalent_sample_size)
    if prior_type == "BDeu" and not (ess > 0 and math.isfinite(ess)):
        raise NetworkSpecificationError(
            f"equivalent_sample_size {equivalent_sample_size!r}: expected a positive number"
        )
    states = {n: structure.nodes[n]["states"] for n in structure.nodes}

    # A sub-model holding the target nodes and their parents: the estimator fits every
    # node of the model it is given, and parents of targets are cheap roots.
    model = DiscreteBayesianNetwork()
    involved = set(targets)
    for node in targets:
        involved.update(structure.predecessors(node))
    model.add_nodes_from(n for n in structure.nodes if n in involved)
    model.add_edges_from((p, n) for n in targets for p in structure.predecessors(n))

    pseudo: dict[str, np.ndarray] = {}
    if prior_type == "dirichlet":
        for node in model.nodes:
            parents = sorted(model.get_parents(node))
            shape = (len(states[node]), math.prod(len(states[p]) for p in parents))
            pseudo[node] = _resolve_pseudo_counts(node, shape, pseudo_counts)

    estimator = DiscreteBayesianEstimator(
        state_names={n: list(states[n]) for n in model.nodes},
        prior_type=prior_type,
        equivalent_sample_size=ess,
        pseudo_counts=pseudo if prior_type == "dirichlet" else None,
    )
    fitted = estimator.fit(model, table.loc[:, list(model.nodes)])
    by_node = {cpd.variable: cpd for cpd in fitted.parameters_}
    result: dict[str, TableCPD] = {}
    for node in targets:
        cpd = by_node[node]
        evidence = tuple(cpd.variables[1:])
        result[node] = TableCPD(
            node,
            tuple(cpd.state_names[node]),
            np.asarray(cpd.get_values(), dtype=float),
            parents=evidence,
            parent_states=tuple(tuple(cpd.state_names[p]) for p in evidence),
        )
    return result


def _resolve_pseudo_counts(node: str, shape: tuple[int, int], spec: Any) -> np.ndarray:
    value = spec.get(node, 1.0) if isinstance(spec, Mapping) else spec
    if value is None:
        raise NetworkSpecificationError(
            f"node '{node}': the dirichlet prior needs pseudo_counts; expected positive counts"
        )
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(shape, float(array))
    if array.shape != shape:
        raise NetworkSpecificationError(
            f"node '{node}': pseudo_counts have shape {array.shape}; expected {shape} "
            "(states x configurations of the sorted parents)"
        )
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise NetworkSpecificationError(
            f"node '{node}': pseudo_counts must be positive and finite; a zero count leaves "
            "unseen parent configurations undefined"
        )
    return array


# ---------------------------------------------------------------------------------------
# BIF and XMLBIF
# ---------------------------------------------------------------------------------------

_SUFFIXES = {".bif": "bif", ".xml": "xmlbif", ".xmlbif": "xmlbif"}


def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in ("bif", "xmlbif"):
            raise NetworkSpecificationError(
                f"network file '{path}': format {fmt!r} is unknown; expected 'bif' or 'xmlbif'"
            )
        return fmt
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise NetworkSpecificationError(
            f"network file '{path}': cannot tell the format from suffix {suffix!r}; "
            "expected .bif, .xml or .xmlbif, or pass format="
        )
    return _SUFFIXES[suffix]


def save_network(
    net: PrognosisNetwork,
    path: str | Path,
    *,
    format: Literal["bif", "xmlbif"] | None = None,  # noqa: A002 - mirrors the CLI flag
) -> Path:
    """Write a network as BIF or XMLBIF with pgmpy's writers.

    Layers are written as a node property ``layer = <layer>`` so that
    :func:`load_network` restores them; other tools ignore the property.  Values are
    written at full precision (Python ``repr`` of each float), so a round trip is exact.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    path : str or pathlib.Path
        Output file; the format follows the suffix (``.bif``; ``.xml`` or ``.xmlbif``)
        unless ``format`` is given.
    format : {"bif", "xmlbif"}, optional
        Force the format.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    NetworkSpecificationError
        If the format is unknown, a node or state name cannot be written in that
        format, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> save_network(_demo_network(), folder / "drive.bif").name
    'drive.bif'

    References
    ----------
    .. [1] Cozman, F. G., "The Interchange Format for Bayesian Networks" (BIF 0.15),
       1998; XMLBIF 0.3, Carnegie Mellon University, 1998.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    for node in net.nodes:
        if not NODE_NAME.fullmatch(node):
            raise NetworkSpecificationError(
                f"network file '{path}': node name {node!r} cannot be written as {fmt.upper()}"
            )
        pattern, expected = WRITABLE_STATE[fmt]
        for state in net.states[node]:
            if not pattern.fullmatch(state):
                raise NetworkSpecificationError(
                    f"network file '{path}': node '{node}' state {state!r} cannot be "
                    f"written as {fmt.upper()}; expected {expected}"
                )
    model = net._model.copy()
    model.name = net.name if NETWORK_NAME.fullmatch(net.name) else "prognosis"
    for node in model.nodes:
        attrs = model.nodes[node]
        attrs.clear()
        if net.layers[node] is not None:
            attrs["layer"] = net.layers[node]
    writer = BIFWriter(model) if fmt == "bif" else XMLBIFWriter(model)
    try:
        writer.write(str(path))
    except OSError as err:
        raise NetworkSpecificationError(
            f"network file '{path}': cannot write ({one_line(err)})"
        ) from err
    return path


def load_network(
    path: str | Path,
    *,
    format: Literal["bif", "xmlbif"] | None = None,  # noqa: A002 - mirrors the CLI flag
    infer_layers: bool = False,
) -> PrognosisNetwork:
    """Read a BIF or XMLBIF file with pgmpy's readers, ours or any other tool's.

    Layers come from the ``layer`` node property written by :func:`save_network`.
    Files without it (or with it on only some nodes) give a network whose layers are
    all ``None``; every query works on such a network, but component-level summaries
    need ``infer_layers=True``, which makes the roots components, the leaves residuals
    and the rest variables.  CPD columns of foreign files that sum to 1 within 1e-2
    (pgmpy's tolerance) are renormalised.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    format : {"bif", "xmlbif"}, optional
        Force the format (default: from the suffix).
    infer_layers : bool, optional
        Assign layers from the graph when the file records none.

    Returns
    -------
    PrognosisNetwork
        The network.

    Raises
    ------
    NetworkSpecificationError
        If the file is missing, unreadable or malformed, its CPDs are inconsistent, or
        its recorded layers violate the layering rules; the message names the file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "drive.xml"
    >>> load_network(save_network(_demo_network(), path)).layers["stator"]
    'component'
    >>> _ = path.write_text(path.read_text().replace("layer = ", "colour = "))
    >>> load_network(path).layers["stator"] is None
    True
    >>> load_network(path, infer_layers=True).components
    ('stator',)

    References
    ----------
    .. [1] Cozman, F. G., "The Interchange Format for Bayesian Networks" (BIF 0.15),
       1998; XMLBIF 0.3, Carnegie Mellon University, 1998.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if not path.is_file():
        raise NetworkSpecificationError(f"network file '{path}' does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise NetworkSpecificationError(
            f"network file '{path}': cannot read ({one_line(err)})"
        ) from err
    model = _read_model(path, text, fmt)
    if model.number_of_nodes() == 0:
        raise NetworkSpecificationError(
            f"network file '{path}' is not a valid {fmt.upper()} file: it declares no variable"
        )
    missing = sorted(n for n in model.nodes if model.get_cpds(n) is None)
    if missing:
        raise NetworkSpecificationError(
            f"network file '{path}': variable '{missing[0]}' has no probability table"
        )
    _renormalise(model, path)
    _check_pgmpy_model(model, source=f"network file '{path}'")

    recorded = {n: model.nodes[n].get("layer") for n in model.nodes}
    layers: dict[str, str | None]
    if all(v is not None for v in recorded.values()):
        layers = {n: str(v) for n, v in recorded.items()}
        _check_loaded_layers(model, layers, path)
    elif infer_layers:
        layers = {}
        for node in model.nodes:
            if not list(model.predecessors(node)):
                layers[node] = "component"
            elif not list(model.successors(node)):
                layers[node] = "residual"
            else:
                layers[node] = "variable"
    else:
        layers = {n: None for n in model.nodes}
    for node in model.nodes:
        model.nodes[node].clear()
        if layers[node] is not None:
            model.nodes[node]["layer"] = layers[node]
    return PrognosisNetwork(model, layers, _token=_CONSTRUCT)


def _read_model(path: Path, text: str, fmt: str) -> DiscreteBayesianNetwork:
    # pgmpy's readers fail with whatever their parsers raise (AttributeError, IndexError,
    # ParseException, ElementTree.ParseError, ...): catch broadly here, at the boundary,
    # and turn every failure into one line that names the file.
    try:
        if fmt == "bif":
            try:
                reader = _BIFReader(string=text, include_properties=True)
                return reader.get_model()
            except ValueError:
                # A foreign property without exactly one "=" breaks pgmpy's property
                # parser; the properties are optional, so read the file without them.
                return _BIFReader(string=text, include_properties=False).get_model()
        return XMLBIFReader(string=_strip_foreign_xml_properties(text)).get_model()
    except NetworkSpecificationError:
        raise
    except Exception as err:  # noqa: BLE001 - third-party parser boundary, see above
        raise NetworkSpecificationError(
            f"network file '{path}' is not a valid {fmt.upper()} file: {one_line(err)}"
        ) from err


@functools.cache
def _bif_grammar() -> tuple[tuple[Any, Any, Any], tuple[Any, Any]]:
    # The grammar of pgmpy 1.1.2's BIFReader.get_variable_grammar and
    # get_probability_grammar, with one change: its two words built from
    # `pyparsing.unicode.alphanums` (a set of ~130,000 characters that pyparsing
    # collapses into ranges every time, 2-3 s per file read) are the equivalent regular
    # expression `[\w.-]+` here, and the grammar is built once per process.
    word = pp.Regex(r"[\w.\-]+")
    name_expr = (
        pp.Suppress("variable")
        + pp.Regex(r"[^{]+").set_parse_action(lambda t: t[0].strip())
        + pp.Suppress("{")
    )
    state_value = pp.Regex(r"[^,};]+").set_parse_action(lambda t: t[0].strip())
    variable_state_expr = (
        pp.Suppress("type")
        + pp.Suppress(word)
        + pp.Suppress("[")
        + pp.Suppress(pp.Word(pp.nums))
        + pp.Suppress("]")
        + pp.Suppress("{")
        + pp.Group(state_value + pp.ZeroOrMore(pp.Suppress(",") + state_value))
        + pp.Suppress("}")
        + pp.Suppress(";")
    )
    property_expr = pp.Suppress("property") + pp.CharsNotIn(";") + pp.Suppress(";")

    word_expr = word + pp.Suppress(pp.Optional("|")) + pp.Suppress(pp.Optional(","))
    num_expr = pp.Word(pp.nums + "-" + "+" + "e" + "E" + ".") + pp.Suppress(pp.Optional(","))
    probability_expr = (
        pp.Suppress("probability") + pp.Suppress("(") + pp.OneOrMore(word_expr) + pp.Suppress(")")
    )
    row_state = pp.Regex(r"[^,)]+").set_parse_action(lambda t: t[0].strip())
    optional_expr = (
        pp.Suppress("(")
        + row_state
        + pp.ZeroOrMore(pp.Suppress(",") + row_state)
        + pp.Suppress(")")
    )
    attributes = optional_expr | pp.Suppress("table") | pp.Suppress("default")
    cpd_expr = attributes + pp.OneOrMore(num_expr)
    return (name_expr, variable_state_expr, property_expr), (probability_expr, cpd_expr)


class _BIFReader(BIFReader):
    """pgmpy's BIFReader with a grammar built once (see :func:`_bif_grammar`)."""

    def get_variable_grammar(self) -> tuple[Any, Any, Any]:
        return _bif_grammar()[0]

    def get_probability_grammar(self) -> tuple[Any, Any]:
        return _bif_grammar()[1]


_XML_PROPERTY = re.compile(r"<PROPERTY>(.*?)</PROPERTY>", re.DOTALL | re.IGNORECASE)


def _strip_foreign_xml_properties(text: str) -> str:
    # pgmpy's XMLBIF reader splits every PROPERTY on "="; keep only ours ("layer = x"),
    # which it reads back as a node attribute.
    def keep(match: re.Match[str]) -> str:
        body = match.group(1).strip()
        return match.group(0) if re.fullmatch(r"layer\s*=\s*\w+", body) else ""

    return _XML_PROPERTY.sub(keep, text)


def _renormalise(model: DiscreteBayesianNetwork, path: Path) -> None:
    for cpd in model.get_cpds():
        values = np.asarray(cpd.get_values(), dtype=float)
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise NetworkSpecificationError(
                f"network file '{path}': variable '{cpd.variable}' has a negative or "
                "non-finite probability"
            )
        sums = values.sum(axis=0)
        if np.any(np.abs(sums - 1.0) > LOAD_SUM_TOLERANCE):
            j = int(np.flatnonzero(np.abs(sums - 1.0) > LOAD_SUM_TOLERANCE)[0])
            raise NetworkSpecificationError(
                f"network file '{path}': variable '{cpd.variable}' column {j} sums to "
                f"{sums[j]:.6g}; expected 1"
            )
        if np.any(np.abs(sums - 1.0) > SUM_TOLERANCE):
            logger.info("network file '%s': renormalised CPD of '%s'", path, cpd.variable)
            cpd.normalize(inplace=True)


def _check_loaded_layers(
    model: DiscreteBayesianNetwork, layers: Mapping[str, str], path: Path
) -> None:
    graph = nx.DiGraph()
    for node in model.nodes:
        graph.add_node(
            node, layer=layers[node], states=tuple(model.get_cpds(node).state_names[node])
        )
    graph.add_edges_from(model.edges)
    try:
        validate_structure(graph)
    except NetworkSpecificationError as err:
        raise NetworkSpecificationError(f"network file '{path}': {err}") from err


# ---------------------------------------------------------------------------------------
# Variable-elimination adapter (the reference engine)
# ---------------------------------------------------------------------------------------


def _virtual_cpds(
    net: PrognosisNetwork, soft_evidence: Mapping[str, Sequence[float]]
) -> list[TabularCPD] | None:
    if not soft_evidence:
        return None
    cpds = []
    for node, likelihood in soft_evidence.items():
        values = np.asarray(likelihood, dtype=float)
        values = values / values.max()  # pgmpy wants likelihoods in [0, 1]
        cpds.append(
            TabularCPD(
                node, len(values), values.reshape(-1, 1), state_names={node: list(net.states[node])}
            )
        )
    return cpds


def _ve(net: PrognosisNetwork, soft: bool) -> VariableElimination:
    # VariableElimination.query with virtual evidence re-initialises the engine on a
    # copy of the model with extra "__<node>" children (pgmpy 1.1.2,
    # Inference._virtual_evidence), so such an engine must never be cached.
    if soft:
        return VariableElimination(net._model)
    return net.cached_engine("pgmpy-ve", lambda: VariableElimination(net._model))


def _run_ve(
    net: PrognosisNetwork,
    variables: Sequence[str],
    evidence: Mapping[str, str],
    soft_evidence: Mapping[str, Sequence[float]],
) -> Any:
    engine = _ve(net, bool(soft_evidence))
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = engine.query(
            variables=list(variables),
            evidence=dict(evidence) or None,
            virtual_evidence=_virtual_cpds(net, soft_evidence),
            joint=True,
            show_progress=False,
        )
    values = np.asarray(factor.values, dtype=float)
    if not np.all(np.isfinite(values)) or values.sum() <= 0:
        raise InferenceError(f"evidence {dict(evidence)} has probability zero under the network")
    order = [list(factor.variables).index(v) for v in variables]
    return np.transpose(values, order)


def ve_marginals(
    net: PrognosisNetwork,
    targets: Sequence[str],
    evidence: Mapping[str, str],
    soft_evidence: Mapping[str, Sequence[float]] | None = None,
) -> dict[str, np.ndarray]:
    """Posterior marginals by pgmpy variable elimination, one query per target.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    targets : sequence of str
        Unobserved nodes whose marginals to compute.
    evidence : Mapping[str, str]
        Hard evidence, already checked (node to state name).
    soft_evidence : Mapping[str, sequence of float], optional
        Likelihood vector per node, already checked (non-negative, not all zero).

    Returns
    -------
    dict of str to numpy.ndarray
        Posterior of each target, in state order.

    Raises
    ------
    InferenceError
        If the evidence has probability zero.

    Examples
    --------
    >>> ve_marginals(_demo_network(), ["stator"], {"R1": "1"})["stator"].round(6)
    array([0.846154, 0.153846])

    References
    ----------
    .. [1] Zhang, N. L. and Poole, D., "Exploiting causal independence in Bayesian
       network inference", *JAIR* 5, 1996 (variable elimination).
    """
    soft = dict(soft_evidence or {})
    return {t: _run_ve(net, [t], evidence, soft) for t in targets}


def ve_joint(
    net: PrognosisNetwork,
    variables: Sequence[str],
    evidence: Mapping[str, str],
    soft_evidence: Mapping[str, Sequence[float]] | None = None,
) -> np.ndarray:
    """Joint posterior over a few nodes by pgmpy variable elimination.

    This materialises the joint table, as pgmpy's ``map_query`` does: affordable for a
    handful of nodes only (REFERENCES H).

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    variables : sequence of str
        Unobserved nodes; the result's axes follow this order.
    evidence : Mapping[str, str]
        Hard evidence, already checked.
    soft_evidence : Mapping[str, sequence of float], optional
        Likelihood vector per node, already checked.

    Returns
    -------
    numpy.ndarray
        Array of shape ``tuple(len(net.states[v]) for v in variables)`` summing to 1.

    Raises
    ------
    InferenceError
        If the evidence has probability zero.

    Examples
    --------
    >>> ve_joint(_demo_network(), ["stator", "R1"], {}).round(4)
    array([[0.9405, 0.0495],
           [0.001 , 0.009 ]])

    References
    ----------
    .. [1] Koller, D. and Friedman, N., *Probabilistic Graphical Models*, MIT Press,
       2009, section 9.3 (sum-product variable elimination).
    """
    return _run_ve(net, list(variables), evidence, dict(soft_evidence or {}))


def _demo_network() -> PrognosisNetwork:
    """Two-node network (stator -> R1) used by the docstring examples."""
    structure = nx.DiGraph([("stator", "R1")])
    nx.set_node_attributes(structure, {"stator": "component", "R1": "residual"}, "layer")
    return build_prognosis_network(
        structure,
        {
            "stator": TableCPD("stator", ("ok", "faulty"), [0.99, 0.01]),
            "R1": TableCPD(
                "R1",
                ("0", "1"),
                [[0.95, 0.1], [0.05, 0.9]],
                parents=("stator",),
                parent_states=(("ok", "faulty"),),
            ),
        },
        name="demo",
    )
