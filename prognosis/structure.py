"""The layered structure of a prognosis network, and its CPD values, without pgmpy.

A fault-propagation network has three layers: component health nodes (roots), deviation
variables, residuals (leaves).  :func:`validate_structure` checks a networkx DAG against
that shape and the naming rules that a BIF and an XMLBIF round trip keep;
:class:`TableCPD` is an immutable conditional probability table;
:func:`check_campaign_data` checks a campaign table against a structure.  The pgmpy
adapter, :mod:`prognosis.network`, builds and stores networks from these.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import networkx as nx
import numpy as np
import pandas as pd

from bg_core.fileio import readonly
from prognosis.exceptions import NetworkSpecificationError

__all__ = [
    "LAYERS",
    "DEFAULT_STATES",
    "NOMINAL_STATES",
    "TableCPD",
    "validate_structure",
    "check_campaign_data",
    "NODE_NAME",
    "NETWORK_NAME",
    "WRITABLE_STATE",
    "SUM_TOLERANCE",
    "LOAD_SUM_TOLERANCE",
    "node_order",
    "one_line",
    "resolve_pseudo_counts",
    "check_cpds",
]

logger = logging.getLogger("prognosis.network")

Layer = Literal["component", "variable", "residual"]

#: The three layers of a fault-propagation network, roots first.
LAYERS: tuple[str, ...] = ("component", "variable", "residual")

#: States given to a node of each layer when the structure does not name them.
DEFAULT_STATES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "component": ("ok", "faulty"),
        "variable": ("low", "normal", "high"),
        "residual": ("0", "1"),
    }
)

#: The fault-free ("nominal") state of each layer.  Every other state is abnormal: a
#: fault for a component, a deviation for a variable, an alarm for a residual.
NOMINAL_STATES: Mapping[str, str] = MappingProxyType(
    {"component": "ok", "variable": "normal", "residual": "0"}
)

#: Node names that survive a BIF and an XMLBIF round trip unchanged (pgmpy's BIF
#: grammar reads words of letters, digits, "-", "_" and "."; XMLBIF outcomes allow
#: letters, digits and "_" only).
NODE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
_STATE_NAME = re.compile(r"[A-Za-z0-9_]+")
#: Per file format, the state names its writer can carry through its reader, and their
#: description for messages: BIF splits states on commas and whitespace and ends blocks
#: at braces; XMLBIF rewrites anything but [A-Za-z0-9_].
WRITABLE_STATE: Mapping[str, tuple[re.Pattern[str], str]] = {
    "bif": (re.compile(r"[^\s,;{}()\[\]|\"]+"), "no whitespace, quotes or ,;{}()[]|"),
    "xmlbif": (_STATE_NAME, "letters, digits or '_'"),
}
#: Network names that a BIF and an XMLBIF file can carry.
NETWORK_NAME = re.compile(r"[A-Za-z0-9_\-]+")

#: How far a CPD column built by this package may stray from summing to 1.
SUM_TOLERANCE = 1e-9
#: The same for a CPD read from a foreign file (pgmpy's own check_model tolerance);
#: columns within it are renormalised.
LOAD_SUM_TOLERANCE = 1e-2


def one_line(err: BaseException) -> str:
    """An exception as one line for an error message that names its source.

    Parameters
    ----------
    err : BaseException
        The exception, typically raised by a third-party reader.

    Returns
    -------
    str
        Its text with runs of whitespace collapsed; a ``KeyError`` reads
        ``undeclared name 'x'`` (what pgmpy's readers raise for an undeclared name); the
        exception's type name when it has no text.

    Examples
    --------
    >>> one_line(ValueError("bad   value"))
    'bad value'
    >>> one_line(KeyError("ghost"))
    "undeclared name 'ghost'"
    """
    if isinstance(err, KeyError) and err.args:
        return f"undeclared name {err.args[0]!r}"
    text = " ".join(str(err).split())
    return text if text else type(err).__name__


# ---------------------------------------------------------------------------------------
# CPD value object
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class TableCPD:
    """Conditional probability table ``P(node | parents)``, independent of pgmpy.

    Parameters
    ----------
    node : str
        The child node.
    states : tuple of str
        States of ``node``, in table-row order.
    values : numpy.ndarray
        Array of shape ``(len(states), prod(len(s) for s in parent_states))``; column
        ``j`` is the distribution of ``node`` for the ``j``-th parent configuration in C
        order (the last parent changes fastest).  Stored as a read-only float copy.
    parents : tuple of str, optional
        Parent nodes, in column order.
    parent_states : tuple of tuple of str, optional
        States of each parent, in the order that indexes the columns.

    Raises
    ------
    NetworkSpecificationError
        If the shape does not match the states, a value is negative or not finite, or a
        column does not sum to 1 (within 1e-9).

    Examples
    --------
    >>> cpd = TableCPD("R1", ("0", "1"), [[0.99, 0.2], [0.01, 0.8]],
    ...                parents=("stator",), parent_states=(("ok", "faulty"),))
    >>> cpd.column({"stator": "faulty"})
    {'0': 0.2, '1': 0.8}

    References
    ----------
    .. [1] Koller, D. and Friedman, N., *Probabilistic Graphical Models*, MIT Press,
       2009, section 5.2 (tabular CPDs).
    """

    node: str
    states: tuple[str, ...]
    values: np.ndarray
    parents: tuple[str, ...] = ()
    parent_states: tuple[tuple[str, ...], ...] = field(default=())

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", tuple(str(s) for s in self.states))
        object.__setattr__(self, "parents", tuple(str(p) for p in self.parents))
        object.__setattr__(
            self, "parent_states", tuple(tuple(str(s) for s in ps) for ps in self.parent_states)
        )
        if len(self.parents) != len(self.parent_states):
            raise NetworkSpecificationError(
                f"CPD of node '{self.node}': {len(self.parents)} parents but "
                f"{len(self.parent_states)} parent state tuples; expected one per parent"
            )
        n_columns = math.prod(len(ps) for ps in self.parent_states)
        values = np.asarray(self.values, dtype=float)
        if values.ndim == 1 and not self.parents:
            values = values.reshape(-1, 1)
        expected = (len(self.states), n_columns)
        if values.shape != expected:
            raise NetworkSpecificationError(
                f"CPD of node '{self.node}': values have shape {values.shape}; "
                f"expected {expected} (states x parent configurations)"
            )
        if not np.all(np.isfinite(values)) or np.any(values < 0.0):
            raise NetworkSpecificationError(
                f"CPD of node '{self.node}': values must be finite and non-negative"
            )
        sums = values.sum(axis=0)
        bad = np.flatnonzero(np.abs(sums - 1.0) > SUM_TOLERANCE)
        if bad.size:
            j = int(bad[0])
            raise NetworkSpecificationError(
                f"CPD of node '{self.node}': column {j} "
                f"({self._configuration_text(j)}) sums to {float(sums[j]):.12g}; expected 1"
            )
        object.__setattr__(self, "values", readonly(values, dtype=float))

    # -- value semantics ------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TableCPD):
            return NotImplemented
        return (
            self.node == other.node
            and self.states == other.states
            and self.parents == other.parents
            and self.parent_states == other.parent_states
            and np.array_equal(self.values, other.values)
        )

    def __hash__(self) -> int:
        return hash(
            (self.node, self.states, self.parents, self.parent_states, self.values.tobytes())
        )

    def __repr__(self) -> str:
        given = f" | {', '.join(self.parents)}" if self.parents else ""
        return f"TableCPD(P({self.node}{given}), shape={self.values.shape})"

    # -- helpers ----------------------------------------------------------------------
    def _configuration_text(self, column: int) -> str:
        if not self.parents:
            return "no parents"
        index = np.unravel_index(column, tuple(len(ps) for ps in self.parent_states))
        return ", ".join(
            f"{p}={ps[i]}" for p, ps, i in zip(self.parents, self.parent_states, index, strict=True)
        )

    def column_index(self, assignment: Mapping[str, str]) -> int:
        """Index of the column for one configuration of the parents.

        Parameters
        ----------
        assignment : Mapping[str, str]
            A state for every parent.

        Returns
        -------
        int
            Column index into :attr:`values`.

        Raises
        ------
        NetworkSpecificationError
            If a parent is missing or its state is unknown.

        Examples
        --------
        >>> cpd = TableCPD("R", ("0", "1"), [[1, 0.5, 0.5, 0.1], [0, 0.5, 0.5, 0.9]],
        ...                parents=("a", "b"), parent_states=(("ok", "faulty"),) * 2)
        >>> cpd.column_index({"a": "faulty", "b": "ok"})
        2
        """
        index = []
        for parent, states in zip(self.parents, self.parent_states, strict=True):
            if parent not in assignment:
                raise NetworkSpecificationError(
                    f"CPD of node '{self.node}': no state given for parent '{parent}'"
                )
            state = str(assignment[parent])
            if state not in states:
                raise NetworkSpecificationError(
                    f"CPD of node '{self.node}': parent '{parent}' has no state '{state}'; "
                    f"expected one of {states}"
                )
            index.append(states.index(state))
        if not index:
            return 0
        return int(np.ravel_multi_index(index, tuple(len(ps) for ps in self.parent_states)))

    def column(self, assignment: Mapping[str, str] | None = None) -> dict[str, float]:
        """Distribution of the node for one configuration of its parents.

        Parameters
        ----------
        assignment : Mapping[str, str], optional
            A state for every parent (omit for a root node).

        Returns
        -------
        dict of str to float
            State name to probability, in state order.

        Raises
        ------
        NetworkSpecificationError
            If a parent is missing or its state is unknown.

        Examples
        --------
        >>> TableCPD("stator", ("ok", "faulty"), [0.9, 0.1]).column()
        {'ok': 0.9, 'faulty': 0.1}
        """
        j = self.column_index(assignment or {})
        return {s: float(p) for s, p in zip(self.states, self.values[:, j], strict=True)}

    def to_frame(self) -> pd.DataFrame:
        """The table in long form.

        Returns
        -------
        pandas.DataFrame
            One row per (parent configuration, state): one column per parent, then
            ``state`` and ``probability``; parent configurations in column order.

        Examples
        --------
        >>> TableCPD("stator", ("ok", "faulty"), [0.9, 0.1]).to_frame()
            state  probability
        0      ok          0.9
        1  faulty          0.1
        """
        rows: list[dict[str, Any]] = []
        shape = tuple(len(ps) for ps in self.parent_states)
        for j in range(self.values.shape[1]):
            index = np.unravel_index(j, shape) if shape else ()
            config = {
                p: ps[i] for p, ps, i in zip(self.parents, self.parent_states, index, strict=True)
            }
            for k, state in enumerate(self.states):
                rows.append({**config, "state": state, "probability": float(self.values[k, j])})
        return pd.DataFrame(rows, columns=[*self.parents, "state", "probability"])


# ---------------------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------------------


def validate_structure(dag: Any) -> nx.DiGraph:
    """Check a layered fault-propagation DAG and fill in default states.

    Parameters
    ----------
    dag : networkx.DiGraph or prognosis.dag.PropagationDAG
        One node per component, variable and residual (a PropagationDAG gives its
        ``digraph``).  Node attributes: ``layer``
        (``"component"``, ``"variable"`` or ``"residual"``, required) and ``states``
        (sequence of state names; defaults to :data:`DEFAULT_STATES` of the layer).

    Returns
    -------
    networkx.DiGraph
        A frozen copy whose nodes carry ``layer`` and ``states`` (a tuple); nodes in
        layer order: components by name, variables in lexicographic topological order,
        residuals by name.

    Raises
    ------
    NetworkSpecificationError
        If the graph is not a simple ``DiGraph``, is empty or cyclic; if a node name or
        state name would not survive a BIF/XMLBIF round trip; if a layer is missing or
        unknown; if a node lacks its layer's nominal state (``ok``, ``normal``, ``0``) or
        has fewer than two states; if a component has a parent, a residual has a
        child, or a variable has no parent.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph()
    >>> g.add_node("stator", layer="component")
    >>> g.add_node("R1", layer="residual")
    >>> g.add_edge("stator", "R1")
    >>> validate_structure(g).nodes["R1"]["states"]
    ('0', '1')

    References
    ----------
    .. [1] the bond-graph-to-Bayesian-network mapping of this toolkit (its own design, not one
       paper: component-health roots, deviation nodes on the causal paths of the
       diagnostic bond graph, residual evidence nodes, FSM marks as parent sets),
       after Wu, Jiang, Lu, Zhou, *Mathematical Problems in Engineering*, 2015, and
       Samantaray et al., *Simulation Modelling Practice and Theory* 14 (2006) 237-262.
    """
    if not isinstance(dag, nx.DiGraph) and isinstance(getattr(dag, "digraph", None), nx.DiGraph):
        dag = dag.digraph  # a prognosis.dag.PropagationDAG (a higher layer: not imported)
    if not isinstance(dag, nx.DiGraph) or isinstance(dag, nx.MultiDiGraph):
        raise NetworkSpecificationError(
            f"network structure: expected a networkx.DiGraph, found {type(dag).__name__}"
        )
    if dag.number_of_nodes() == 0:
        raise NetworkSpecificationError("network structure: the graph has no nodes")
    for node in dag.nodes:
        if not isinstance(node, str) or not NODE_NAME.fullmatch(node):
            raise NetworkSpecificationError(
                f"node {node!r}: name must be a string of letters, digits, '_', '.' or '-' "
                "(not starting with '.' or '-')"
            )
    if not nx.is_directed_acyclic_graph(dag):
        cycle = nx.find_cycle(dag)
        text = " -> ".join([str(u) for u, _ in cycle] + [str(cycle[0][0])])
        raise NetworkSpecificationError(f"network structure has a cycle: {text}; expected a DAG")

    checked: dict[str, tuple[str, tuple[str, ...]]] = {}
    for node in nx.lexicographical_topological_sort(dag):
        attrs = dag.nodes[node]
        layer = attrs.get("layer")
        if layer is None:
            raise NetworkSpecificationError(
                f"node '{node}': no 'layer' attribute; expected one of {LAYERS}"
            )
        if layer not in LAYERS:
            raise NetworkSpecificationError(
                f"node '{node}': layer {layer!r} is unknown; expected one of {LAYERS}"
            )
        states = _check_states(node, attrs.get("states", DEFAULT_STATES[layer]))
        nominal = NOMINAL_STATES[layer]
        if nominal not in states:
            raise NetworkSpecificationError(
                f"{layer} '{node}': states {states} lack the nominal state '{nominal}'"
            )
        checked[node] = (layer, states)
    out = nx.DiGraph()
    for node in node_order(dag, {n: layer for n, (layer, _) in checked.items()}):
        out.add_node(node, layer=checked[node][0], states=checked[node][1])
    for u, v in sorted(dag.edges):
        out.add_edge(u, v)
    for node in out.nodes:
        layer = out.nodes[node]["layer"]
        preds = sorted(out.predecessors(node))
        succs = sorted(out.successors(node))
        if layer == "component" and preds:
            raise NetworkSpecificationError(
                f"component '{node}' has parent '{preds[0]}'; components must be roots"
            )
        if layer == "residual" and succs:
            raise NetworkSpecificationError(
                f"residual '{node}' has child '{succs[0]}'; residuals must be leaves"
            )
        if layer == "variable" and not preds:
            raise NetworkSpecificationError(
                f"variable '{node}' has no parent; expected a component or variable parent"
            )
    return nx.freeze(out)


_LAYER_RANK = {"component": 0, "variable": 1, "residual": 2}


def node_order(graph: nx.DiGraph, layers: Mapping[str, str | None]) -> list[str]:
    """The canonical node order of a network: topological, layer by layer.

    Parameters
    ----------
    graph : networkx.DiGraph
        The network's graph (acyclic).
    layers : Mapping[str, str or None]
        Layer of each node; ``None`` when the network records no layers.

    Returns
    -------
    list of str
        With every layer known: components by name, variables in lexicographic
        topological order, residuals by name; otherwise the lexicographic topological
        order.

    Examples
    --------
    >>> g = nx.DiGraph([("b", "R"), ("a", "v"), ("v", "R")])
    >>> node_order(g, {"a": "component", "b": "component", "v": "variable", "R": "residual"})
    ['a', 'b', 'v', 'R']
    """
    topological = list(nx.lexicographical_topological_sort(graph))
    if any(layers.get(n) is None for n in topological):
        return topological
    position = {n: i for i, n in enumerate(topological)}

    def key(node: str) -> tuple[int, Any]:
        layer = str(layers[node])
        # Components are roots and residuals leaves, so this is still topological.
        return (_LAYER_RANK[layer], position[node] if layer == "variable" else node)

    return sorted(topological, key=key)


def _check_states(node: str, states: Any) -> tuple[str, ...]:
    if isinstance(states, str) or not isinstance(states, Iterable):
        raise NetworkSpecificationError(
            f"node '{node}': states must be a sequence of state names, found {states!r}"
        )
    states = tuple(states)
    if len(states) < 2:
        raise NetworkSpecificationError(
            f"node '{node}': {len(states)} state(s) {states}; expected at least two"
        )
    for state in states:
        if not isinstance(state, str) or not _STATE_NAME.fullmatch(state):
            raise NetworkSpecificationError(
                f"node '{node}': state {state!r} must be a string of letters, digits or '_'"
            )
    if len(set(states)) != len(states):
        raise NetworkSpecificationError(f"node '{node}': states {states} are not unique")
    return states


def check_campaign_data(
    structure: nx.DiGraph, data: pd.DataFrame, *, nodes: Iterable[str] | None = None
) -> pd.DataFrame:
    """Check a tidy campaign table against a structure and normalise its columns.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`validate_structure`.
    data : pandas.DataFrame
        One row per simulated scenario, one column per node (other columns are
        ignored), values being state names.  Integer columns (for example residual
        flags 0/1) are read as their decimal text.
    nodes : iterable of str, optional
        Check and return only these nodes' columns (default: every node).

    Returns
    -------
    pandas.DataFrame
        The node columns only, in node order, with a fresh ``RangeIndex``; each column
        is categorical with the node's states as its categories, in state order (so a
        checked table passes this check again at almost no cost).

    Raises
    ------
    NetworkSpecificationError
        If the table is empty, a node has no column, a cell is missing, or a value is
        not one of the node's states.

    Examples
    --------
    >>> import networkx as nx, pandas as pd
    >>> g = nx.DiGraph([("c", "R")])
    >>> nx.set_node_attributes(g, {"c": "component", "R": "residual"}, "layer")
    >>> checked = check_campaign_data(g, pd.DataFrame({"c": ["ok"], "R": [1]}))
    >>> checked["R"].tolist(), list(checked["R"].cat.categories)
    (['1'], ['0', '1'])

    References
    ----------
    .. [1] Wickham, H., "Tidy data", *Journal of Statistical Software* 59(10), 2014.
    """
    structure = validate_structure(structure)
    if not isinstance(data, pd.DataFrame):
        raise NetworkSpecificationError(
            f"campaign data: expected a pandas.DataFrame, found {type(data).__name__}"
        )
    if len(data) == 0:
        raise NetworkSpecificationError("campaign data: the table has no rows")
    wanted = set(structure.nodes) if nodes is None else {str(n) for n in nodes}
    unknown_nodes = sorted(wanted - set(structure.nodes))
    if unknown_nodes:
        raise NetworkSpecificationError(
            f"campaign data: '{unknown_nodes[0]}' is not a node of the structure"
        )
    columns: dict[str, Any] = {}
    for node in (n for n in structure.nodes if n in wanted):
        if node not in data.columns:
            raise NetworkSpecificationError(
                f"campaign data: no column for node '{node}'; expected one column per node"
            )
        states = structure.nodes[node]["states"]
        column = data[node]
        if column.isna().any():
            row = int(np.flatnonzero(column.isna().to_numpy())[0])
            raise NetworkSpecificationError(
                f"campaign data, column '{node}': missing value in row {row}; "
                "expected a state name in every row"
            )
        if isinstance(column.dtype, pd.CategoricalDtype) and tuple(column.cat.categories) == states:
            columns[node] = column.array  # already checked: no copy, no recoding
            continue
        if pd.api.types.is_bool_dtype(column) or not (
            pd.api.types.is_integer_dtype(column)
            or pd.api.types.is_object_dtype(column)
            or pd.api.types.is_string_dtype(column)
            or isinstance(column.dtype, pd.CategoricalDtype)
        ):
            raise NetworkSpecificationError(
                f"campaign data, column '{node}': dtype {column.dtype} cannot hold state "
                f"names; expected strings from {states}"
            )
        values = pd.unique(column.to_numpy(dtype=object))
        text = {v: str(v) for v in values}
        unknown = sorted(set(text.values()) - set(states))
        if unknown:
            raise NetworkSpecificationError(
                f"campaign data, column '{node}': unknown state {unknown[0]!r}; "
                f"expected one of {states}"
            )
        if any(k != t for k, t in text.items()):  # integers (or other objects) to text
            column = column.map(text)
        codes = pd.Index(states).get_indexer(column.to_numpy(dtype=object))
        columns[node] = pd.Categorical.from_codes(codes, categories=list(states))
    return pd.DataFrame(columns)


def resolve_pseudo_counts(node: str, shape: tuple[int, int], spec: Any) -> np.ndarray:
    """The Dirichlet pseudo counts of one node's CPD, from a user's specification.

    Parameters
    ----------
    node : str
        The node (named in messages).
    shape : (int, int)
        States of the node by configurations of its sorted parents.
    spec : float, array_like or Mapping[str, float or array_like]
        One count for every cell, a full array, or either per node (missing nodes get
        1.0); ``None`` is refused.

    Returns
    -------
    numpy.ndarray
        Positive finite counts of shape ``shape``.

    Raises
    ------
    NetworkSpecificationError
        If the counts are missing, of the wrong shape, or not positive and finite.

    Examples
    --------
    >>> resolve_pseudo_counts("R1", (2, 2), {"R1": 0.5}).tolist()
    [[0.5, 0.5], [0.5, 0.5]]
    """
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


def check_cpds(structure: nx.DiGraph, cpds: Mapping[str, TableCPD]) -> None:
    """Check that ``cpds`` holds exactly one CPD per node of ``structure``, agreeing with it.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure already accepted by :func:`validate_structure`.
    cpds : Mapping[str, TableCPD]
        The CPDs by node.

    Raises
    ------
    NetworkSpecificationError
        If a CPD is missing, belongs to no node or to another node, is not a
        :class:`TableCPD`, or disagrees with the structure (states, parents, parent
        states).
    """
    extra = sorted(set(cpds) - set(structure.nodes))
    if extra:
        raise NetworkSpecificationError(
            f"CPD given for node '{extra[0]}', which is not in the structure"
        )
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
