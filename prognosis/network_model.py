"""PrognosisNetwork: the validated network container (layers, states, CPD copies, engine cache).

The container is pgmpy-free in its code: it holds the pgmpy ``DiscreteBayesianNetwork``
that :mod:`prognosis.network` (the only module that imports pgmpy) builds or reads, and
reads it through its methods only.  Build a network with
:func:`prognosis.network.build_prognosis_network`,
:func:`prognosis.learning.learn_network` or :func:`prognosis.network.load_network`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, TypeVar

import networkx as nx
import numpy as np

from prognosis.exceptions import NetworkSpecificationError
from prognosis.structure import NOMINAL_STATES, TableCPD, node_order

__all__ = ["PrognosisNetwork", "BUILDER_TOKEN"]

_T = TypeVar("_T")

#: Passed to the :class:`PrognosisNetwork` constructor by the builders of
#: :mod:`prognosis.network`, the only code that makes a network from a pgmpy model; any
#: other call of the constructor is refused with a ``TypeError``.
BUILDER_TOKEN = object()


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
    >>> from prognosis.network import build_prognosis_network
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
        model: Any,  # a pgmpy DiscreteBayesianNetwork, checked by the builder
        layers: Mapping[str, str | None],
        *,
        _token: object = None,
    ) -> None:
        if _token is not BUILDER_TOKEN:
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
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
        >>> from prognosis.network import _demo_network
        >>> net = _demo_network()
        >>> first = net.cached_engine("demo", dict)
        >>> net.drop_engine("demo")
        >>> net.cached_engine("demo", dict) is first
        False
        """
        self._engines.pop(key, None)
