"""The pgmpy adapter of :mod:`prognosis`: build, fit, read, write and query networks.

This is the only module of the project that imports pgmpy (the product rule that imports
go one way, and the house layer order that keeps every pgmpy call in one adapter).  It holds

- :func:`build_prognosis_network`, which assembles a validated
  :class:`~prognosis.network_model.PrognosisNetwork` (the container, re-exported here)
  from a layered structure (:mod:`prognosis.structure`) and one :class:`TableCPD` per
  node;
- CPD estimation with pgmpy's Bayesian estimators (BDeu or Dirichlet priors, never
  maximum likelihood, whose unseen parent configurations get a silent uniform column);
- reading and writing BIF and XMLBIF through pgmpy's readers and writers, with the
  checks of :mod:`prognosis.network_files` before and after;
- the variable-elimination query adapter used by :mod:`prognosis.inference` as the
  reference engine.

Conventions: a CPD's ``values`` has one row per state of the node and one column per
configuration of its parents, parents in C order (the last parent changes fastest),
as in pgmpy and in BIF files.  Networks that this module builds order every CPD's
parents by name (pgmpy's estimators do the same).
"""

from __future__ import annotations

import logging
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import networkx as nx
import numpy as np
import pandas as pd

from bg_core.fileio import temporary_path
from prognosis import network_files
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.network_files import (
    MAX_NETWORK_FILE_BYTES,
    MAX_NETWORK_VARIABLES,
    bif_grammar,
    check_loaded_layers,
    check_network_size,
    check_network_text,
    network_file_format,
    renormalise_loaded_cpds,
    strip_foreign_xml_properties,
)
from prognosis.network_model import BUILDER_TOKEN, PrognosisNetwork
from prognosis.structure import (
    DEFAULT_STATES,
    LAYERS,
    NETWORK_NAME,
    NODE_NAME,
    NOMINAL_STATES,
    WRITABLE_STATE,
    TableCPD,
    check_campaign_data,
    check_cpds,
    one_line,
    resolve_pseudo_counts,
    validate_structure,
)

# pgmpy's `pgmpy.inference` imports the deprecated `pgmpy.estimators`, whose __init__
# emits a FutureWarning at import time: pgmpy's own noise (we never use that package).
# Silence exactly that warning, here only, so `filterwarnings = error` catches the rest.
# (Star imports from `pgmpy.readwrite` and `pgmpy.inference` are broken in 1.1.2.)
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
    check_cpds(structure, cpds)
    model = DiscreteBayesianNetwork()
    model.add_nodes_from(structure.nodes)
    model.add_edges_from(structure.edges)
    model.name = name
    tabular = []
    for node in structure.nodes:
        cpd = cpds[node]
        tabular.append(_to_pgmpy_cpd(cpd))
        model.nodes[node]["layer"] = structure.nodes[node]["layer"]
    model.add_cpds(*tabular)
    _check_pgmpy_model(model, source="network")
    layers = {n: structure.nodes[n]["layer"] for n in structure.nodes}
    return PrognosisNetwork(model, layers, _token=BUILDER_TOKEN)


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
    .. [2] pgmpy 1.1.2: ``DiscreteMLE`` puts a uniform column on unseen parent
       configurations without saying so.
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
            pseudo[node] = resolve_pseudo_counts(node, shape, pseudo_counts)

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


# ---------------------------------------------------------------------------------------
# BIF and XMLBIF
# ---------------------------------------------------------------------------------------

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
    fmt = network_file_format(path, format)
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
    # written under a temporary name and renamed, so a failed write never leaves half a file
    tmp = temporary_path(path)
    try:
        writer.write(str(tmp))
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise NetworkSpecificationError(
            f"network file '{path}': cannot write ({one_line(err)})"
        ) from err
    return path


def load_network(
    path: str | Path,
    *,
    format: Literal["bif", "xmlbif"] | None = None,  # noqa: A002 - mirrors the CLI flag
    infer_layers: bool = False,
    max_bytes: int = MAX_NETWORK_FILE_BYTES,
    max_variables: int = MAX_NETWORK_VARIABLES,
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
    max_bytes : int, optional
        Refuse larger files before reading them (default
        :data:`prognosis.network_files.MAX_NETWORK_FILE_BYTES`, 4 MiB).
    max_variables : int, optional
        Refuse files that declare more variables, before parsing (default
        :data:`prognosis.network_files.MAX_NETWORK_VARIABLES`, 1000): pgmpy's reader
        takes about 10 ms per variable.

    Returns
    -------
    PrognosisNetwork
        The network.

    Raises
    ------
    NetworkSpecificationError
        If the file is missing, unreadable, malformed, over a limit, declares a
        variable twice, its CPDs are inconsistent, or its recorded layers violate the
        layering rules; the message (one line) names the file.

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
    fmt = network_file_format(path, format)
    if not path.is_file():
        raise NetworkSpecificationError(f"network file '{path}' does not exist")
    check_network_size(path, max_bytes)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise NetworkSpecificationError(
            f"network file '{path}': cannot read ({one_line(err)})"
        ) from err
    check_network_text(path, text, fmt, max_variables=max_variables)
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
    renormalise_loaded_cpds(model, path)
    _check_pgmpy_model(model, source=f"network file '{path}'")

    recorded = {n: model.nodes[n].get("layer") for n in model.nodes}
    layers: dict[str, str | None]
    if all(v is not None for v in recorded.values()):
        known = {n: str(v) for n, v in recorded.items()}
        layers = dict(known)
        states = {n: tuple(model.get_cpds(n).state_names[n]) for n in model.nodes}
        check_loaded_layers(model.edges, states, known, path)
    elif infer_layers:
        graph = nx.DiGraph()
        graph.add_nodes_from(model.nodes)
        graph.add_edges_from(model.edges)
        layers = dict(network_files.infer_layers(graph))
    else:
        layers = {n: None for n in model.nodes}
    for node in model.nodes:
        model.nodes[node].clear()
        if layers[node] is not None:
            model.nodes[node]["layer"] = layers[node]
    return PrognosisNetwork(model, layers, _token=BUILDER_TOKEN)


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
        return XMLBIFReader(string=strip_foreign_xml_properties(text)).get_model()
    except NetworkSpecificationError:
        raise
    except Exception as err:  # noqa: BLE001 - third-party parser boundary, see above
        raise NetworkSpecificationError(
            f"network file '{path}' is not a valid {fmt.upper()} file: {one_line(err)}"
        ) from err


class _BIFReader(BIFReader):
    """pgmpy's BIFReader with a grammar built once (see :func:`bif_grammar`)."""

    def get_variable_grammar(self) -> tuple[Any, Any, Any]:
        return bif_grammar()[0]

    def get_probability_grammar(self) -> tuple[Any, Any]:
        return bif_grammar()[1]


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
    handful of nodes only (pgmpy 1.1.2's ``map_query`` materialises the joint over its
    query variables).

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
    cpds = {"stator": TableCPD("stator", ("ok", "faulty"), np.array([0.99, 0.01])),
            "R1": TableCPD("R1", ("0", "1"), np.array([[0.95, 0.1], [0.05, 0.9]]),
                           parents=("stator",), parent_states=(("ok", "faulty"),))}
    return build_prognosis_network(structure, cpds, name="demo")
