"""PropagationDAG: the typed fault-propagation graph, validated once when it is made.

A :class:`PropagationDAG` holds a frozen networkx graph of three layers (component
health -> physical variables -> residuals) that passed
:func:`prognosis.structure.validate_structure` (acyclic; every node a component,
variable or residual with its states; components roots, residuals leaves) and, when an
expected signature is given (the component-level fault signature matrix), whose
component -> residual ancestor relation equals it.  Code that needs graph algorithms
or drawing takes :attr:`PropagationDAG.digraph` (frozen) or
:meth:`PropagationDAG.to_networkx` (a mutable copy); the functions of this package
that take a structure accept a PropagationDAG or a networkx graph.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import networkx as nx
import numpy as np

from prognosis.exceptions import NetworkSpecificationError
from prognosis.structure import validate_structure

__all__ = ["PropagationDAG", "as_digraph", "component_signatures"]


def as_digraph(dag: Any) -> Any:
    """The networkx graph of a PropagationDAG; anything else unchanged.

    Parameters
    ----------
    dag : PropagationDAG or networkx.DiGraph or object
        A propagation DAG in either form.

    Returns
    -------
    networkx.DiGraph or object
        ``dag.digraph`` for a :class:`PropagationDAG`, ``dag`` itself otherwise (so that
        the caller's own type check reports what it was given).

    Examples
    --------
    >>> g = nx.DiGraph([("stator", "R1")])
    >>> as_digraph(g) is g
    True
    """
    return dag.digraph if isinstance(dag, PropagationDAG) else dag


def component_signatures(dag: Any) -> dict[str, frozenset[str]]:
    """The residuals each component node is an ancestor of (its signature in the DAG).

    Parameters
    ----------
    dag : PropagationDAG or networkx.DiGraph
        A propagation DAG, or any graph with ``layer`` node attributes.

    Returns
    -------
    dict of str to frozenset of str
        Component to the residual nodes reachable from it.

    Examples
    --------
    >>> g = nx.DiGraph([("stator", "v"), ("v", "R1"), ("rotor", "R2")])
    >>> nx.set_node_attributes(g, {"stator": "component", "rotor": "component",
    ...                            "v": "variable", "R1": "residual", "R2": "residual"}, "layer")
    >>> sorted(component_signatures(g)["stator"])
    ['R1']
    """
    graph = as_digraph(dag)
    layer = dict(graph.nodes(data="layer"))
    return {c: frozenset(n for n in nx.descendants(graph, c) if layer[n] == "residual")
            for c in graph.nodes if layer[c] == "component"}


def _expected_signature(expected: Any) -> dict[str, frozenset[str]]:
    """Component -> residuals from a component-level FSM or a mapping."""
    if hasattr(expected, "matrix") and hasattr(expected, "faults"):
        if getattr(expected, "level", "component") != "component":
            raise NetworkSpecificationError(
                "propagation DAG: the expected signature must be a component-level fault "
                f"signature matrix (by='component'), found level {expected.level!r}"
            )
        matrix = np.asarray(expected.matrix, dtype=bool)
        return {c: frozenset(r for j, r in enumerate(expected.residuals) if matrix[i, j])
                for i, c in enumerate(expected.faults)}
    if isinstance(expected, Mapping):
        return {str(c): frozenset(map(str, rs)) for c, rs in expected.items()}
    raise NetworkSpecificationError(
        "propagation DAG: the expected signature must be a component-level "
        f"FaultSignatureMatrix or a mapping, found {type(expected).__name__}"
    )


@dataclass(frozen=True, eq=False)
class PropagationDAG:
    """A validated, immutable fault-propagation DAG.

    Parameters
    ----------
    graph : networkx.DiGraph
        The layered graph (node attribute ``layer``; ``states`` optional, defaulted
        per layer); provenance attributes on nodes, edges and the graph are kept.
    expected_signature : FaultSignatureMatrix or Mapping[str, iterable of str], optional
        The component-level fault signature matrix (or component -> residuals) the
        ancestor relation must equal.  Components it names that are not in the graph,
        or that reach a residual it does not mark, are refused.

    Attributes
    ----------
    digraph : networkx.DiGraph
        The frozen, validated graph (nodes and edges in the given order, every
        attribute kept, ``states`` filled in).
    components, variables, residuals : tuple of str
        Nodes of each layer, in node order.
    signature : Mapping[str, frozenset of str]
        Component to the residuals it is an ancestor of.

    Raises
    ------
    NetworkSpecificationError
        If the graph fails :func:`~prognosis.structure.validate_structure` (cyclic, a
        node without a known layer, ...) or its ancestor relation differs from the
        expected signature; the message names the first component that differs.

    Examples
    --------
    >>> g = nx.DiGraph([("stator", "R1")])
    >>> nx.set_node_attributes(g, {"stator": "component", "R1": "residual"}, "layer")
    >>> dag = PropagationDAG(g, expected_signature={"stator": ["R1"]})
    >>> dag.components, dag.residuals, sorted(dag.signature["stator"])
    (('stator',), ('R1',), ['R1'])
    >>> PropagationDAG(g, expected_signature={"stator": []})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    prognosis.exceptions.NetworkSpecificationError: ... 'stator' reaches ['R1'], but ... []
    """

    graph: nx.DiGraph = field(repr=False)
    expected_signature: Any = field(default=None, repr=False)
    digraph: nx.DiGraph = field(init=False, repr=False)
    components: tuple[str, ...] = field(init=False)
    variables: tuple[str, ...] = field(init=False)
    residuals: tuple[str, ...] = field(init=False)
    signature: Mapping[str, frozenset[str]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        graph = as_digraph(self.graph)
        checked = validate_structure(graph)  # layers and states only
        full = nx.DiGraph()
        full.graph.update(graph.graph)
        for node, attrs in graph.nodes(data=True):  # the given order
            full.add_node(node, **{**attrs, **checked.nodes[node]})
        for u, v, attrs in graph.edges(data=True):
            full.add_edge(u, v, **attrs)
        checked = nx.freeze(full)
        layers = dict(checked.nodes(data="layer"))
        signature = component_signatures(checked)
        if self.expected_signature is not None:
            expected = _expected_signature(self.expected_signature)
            for c in sorted(set(signature) | set(expected)):
                got, want = signature.get(c), expected.get(c, frozenset())
                if got is None:
                    raise NetworkSpecificationError(
                        f"propagation DAG: the signature names component {c!r}, which is not "
                        "a component node of the graph"
                    )
                if got != want:
                    raise NetworkSpecificationError(
                        f"propagation DAG: component {c!r} reaches {sorted(got)}, but the "
                        f"signature marks {sorted(want)}"
                    )
        object.__setattr__(self, "graph", checked)
        object.__setattr__(self, "digraph", checked)
        for layer, name in (("component", "components"), ("variable", "variables"),
                            ("residual", "residuals")):
            object.__setattr__(self, name, tuple(n for n in checked.nodes if layers[n] == layer))
        object.__setattr__(self, "signature", MappingProxyType(signature))

    def __repr__(self) -> str:
        return (f"PropagationDAG(components={len(self.components)}, "
                f"variables={len(self.variables)}, residuals={len(self.residuals)}, "
                f"edges={self.digraph.number_of_edges()})")

    @property
    def attributes(self) -> Mapping[str, Any]:
        """Graph-level provenance (``model``, ``cut_edges``, ...), read-only.

        Returns
        -------
        Mapping[str, Any]
            The graph's attribute dict.
        """
        return MappingProxyType(self.digraph.graph)

    def layer(self, node: str) -> str:
        """The layer of a node.

        Parameters
        ----------
        node : str
            A node of the DAG.

        Returns
        -------
        str
            ``"component"``, ``"variable"`` or ``"residual"``.

        Raises
        ------
        NetworkSpecificationError
            If the node is not in the DAG.
        """
        if node not in self.digraph:
            raise NetworkSpecificationError(f"propagation DAG: unknown node {node!r}")
        return str(self.digraph.nodes[node]["layer"])

    def edges(self) -> Iterable[tuple[str, str]]:
        """The arcs, in the graph's order.

        Returns
        -------
        iterable of (str, str)
            Each arc as (parent, child).
        """
        return tuple(self.digraph.edges)

    def to_networkx(self) -> nx.DiGraph:
        """A mutable copy of the graph, with every attribute, for drawing or editing.

        Returns
        -------
        networkx.DiGraph
            A new graph; changing it does not change the DAG.
        """
        return nx.DiGraph(self.digraph)
