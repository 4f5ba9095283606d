"""Network file checks without pgmpy: format, size limits, declarations, BIF grammar, layers.

:func:`prognosis.network.load_network` reads BIF and XMLBIF through pgmpy's readers;
everything it does to a file's text before and after the reader, and that needs no
pgmpy, is here:

- the format from the suffix (:func:`network_file_format`);
- the limits checked before parsing, so that a huge file is refused at once instead of
  keeping ``prognosis query`` busy for minutes (pgmpy's BIF reader spends about 10 ms
  per declared variable, so a 10 MB file of small tables would take over ten minutes),
  and the refusal of a BIF that declares a variable twice
  (:func:`check_network_text`);
- the BIF grammar handed to pgmpy's reader (:func:`bif_grammar`);
- the cleaning of foreign XMLBIF properties (:func:`strip_foreign_xml_properties`);
- the layers of a graph read from a file (:func:`infer_layers`,
  :func:`check_loaded_layers`).
"""

from __future__ import annotations

import functools
import logging
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pyparsing as pp

from prognosis.exceptions import NetworkSpecificationError
from prognosis.structure import LOAD_SUM_TOLERANCE, SUM_TOLERANCE, validate_structure

__all__ = [
    "MAX_NETWORK_FILE_BYTES",
    "MAX_NETWORK_VARIABLES",
    "network_file_format",
    "check_network_size",
    "check_network_text",
    "bif_grammar",
    "strip_foreign_xml_properties",
    "infer_layers",
    "check_loaded_layers",
    "renormalise_loaded_cpds",
]

#: Largest network file read, in bytes (4 MiB; the EMU traction network is 0.1 MB).
MAX_NETWORK_FILE_BYTES: int = 4 * 1024 * 1024
#: Most variables a network file may declare: pgmpy's reader takes about 10 ms each
#: (20 ms on a loaded machine), and ``prognosis query`` on a file of 1,000 variables
#: takes about 20 s in all; the EMU traction network has 28, the 16-drive benchmark
#: train 233.
MAX_NETWORK_VARIABLES: int = 1000

_SUFFIXES = {".bif": "bif", ".xml": "xmlbif", ".xmlbif": "xmlbif"}
_BIF_VARIABLE = re.compile(r"(?m)^[ \t]*variable\s+([^\s{]+)\s*\{")
logger = logging.getLogger("prognosis.network")

_XML_VARIABLE = re.compile(r"<VARIABLE\b", re.IGNORECASE)
_XML_PROPERTY = re.compile(r"<PROPERTY>(.*?)</PROPERTY>", re.DOTALL | re.IGNORECASE)
_CPD_ROW = re.compile(r"(?:\(([^)]+)\)|table|default)\s*((?:[-+0-9eE.]+\s*,?\s*)+)")
_NUMBER = re.compile(r"[-+0-9eE.]+")


def _cpd_row_tokens(text: str, location: int, tokens: Any) -> list[str]:
    """Parse action of a table row: its parent states, then its numbers, as pgmpy's."""
    match = _CPD_ROW.match(tokens[0])
    assert match is not None  # the same expression matched the same text
    states = [s.strip() for s in match.group(1).split(",")] if match.group(1) else []
    return [*states, *_NUMBER.findall(match.group(2))]


def network_file_format(path: Path, fmt: str | None) -> str:
    """The format of a network file: the one given, or the one its suffix names.

    Parameters
    ----------
    path : pathlib.Path
        The file (named in messages).
    fmt : {"bif", "xmlbif"} or None
        Forced format; ``None`` reads the suffix (``.bif``; ``.xml`` or ``.xmlbif``).

    Returns
    -------
    str
        ``"bif"`` or ``"xmlbif"``.

    Raises
    ------
    NetworkSpecificationError
        If ``fmt`` is unknown, or it is ``None`` and the suffix names no format.

    Examples
    --------
    >>> network_file_format(Path("drive.XML"), None)
    'xmlbif'
    """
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


def check_network_size(path: Path, max_bytes: int = MAX_NETWORK_FILE_BYTES) -> None:
    """Refuse a network file larger than ``max_bytes`` before reading it.

    Parameters
    ----------
    path : pathlib.Path
        An existing file.
    max_bytes : int
        The limit.

    Raises
    ------
    NetworkSpecificationError
        If the file is larger; the message names the file, its size and the limit.
    """
    size = path.stat().st_size
    if size > max_bytes:
        raise NetworkSpecificationError(
            f"network file '{path}' is {size / 1e6:.1f} MB; the limit is "
            f"{max_bytes / 1e6:.1f} MB (max_bytes; prognosis.network_files."
            "MAX_NETWORK_FILE_BYTES)"
        )


def check_network_text(
    path: Path, text: str, fmt: str, *, max_variables: int = MAX_NETWORK_VARIABLES
) -> None:
    r"""Check a network file's text before it is parsed: variable count, duplicates.

    Parameters
    ----------
    path : pathlib.Path
        The file (named in messages).
    text : str
        Its content.
    fmt : {"bif", "xmlbif"}
        Its format.
    max_variables : int
        Most variables it may declare.

    Raises
    ------
    NetworkSpecificationError
        If the file declares more than ``max_variables`` variables (the message names
        the limit), or a BIF file declares a variable twice (the message names it).

    Examples
    --------
    >>> check_network_text(Path("x.bif"), "variable a {\n}\nvariable a {\n}\n", "bif")
    Traceback (most recent call last):
    ...
    prognosis.exceptions.NetworkSpecificationError: network file 'x.bif' declares variable 'a' twice
    """
    if fmt == "bif":
        names = _BIF_VARIABLE.findall(text)
        count = len(names)
    else:
        names = []
        count = len(_XML_VARIABLE.findall(text))
    if count > max_variables:
        raise NetworkSpecificationError(
            f"network file '{path}' declares {count} variables; the limit is "
            f"{max_variables} (max_variables; prognosis.network_files.MAX_NETWORK_VARIABLES)"
        )
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise NetworkSpecificationError(
                f"network file '{path}' declares variable '{name}' twice"
            )
        seen.add(name)


@functools.cache
def bif_grammar() -> tuple[tuple[Any, Any, Any], tuple[Any, Any]]:
    r"""The BIF grammar for pgmpy's ``BIFReader``, built once per process.

    It is the grammar of pgmpy 1.1.2's ``BIFReader.get_variable_grammar`` and
    ``get_probability_grammar`` with two changes: their two words built from
    ``pyparsing.unicode.alphanums`` (a set of about 130,000 characters that pyparsing
    collapses into ranges every time a reader is made, about 2 s per file read) are
    the equivalent regular expression ``[\w.-]+`` here; and a row of a probability
    table is one regular expression instead of a token per number (same tokens, about
    fifty times faster on large tables).

    Returns
    -------
    tuple
        ``((name_expr, variable_state_expr, property_expr),
        (probability_expr, cpd_expr))``, as the two pgmpy methods return them.

    References
    ----------
    .. [1] Cozman, F. G., "The Interchange Format for Bayesian Networks" (BIF 0.15),
       1998.
    """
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
    probability_expr = (
        pp.Suppress("probability") + pp.Suppress("(") + pp.OneOrMore(word_expr) + pp.Suppress(")")
    )
    # One table row -- "(state, ...) p, p, ...;", "table p, ...;" or "default p, ...;" --
    # as a single regular expression, split into the tokens pgmpy's grammar gives (the
    # parent states, then the numbers): pgmpy's token-by-token grammar takes about 20 us
    # per number, half a minute for a table of 16,000 rows.
    cpd_expr = pp.Regex(_CPD_ROW.pattern).set_parse_action(_cpd_row_tokens)
    return (name_expr, variable_state_expr, property_expr), (probability_expr, cpd_expr)


def strip_foreign_xml_properties(text: str) -> str:
    """Drop the XMLBIF ``PROPERTY`` elements that are not ours (``layer = x``).

    pgmpy's XMLBIF reader splits every property on ``=`` and fails on any other form;
    ours it reads back as a node attribute.

    Parameters
    ----------
    text : str
        XMLBIF text.

    Returns
    -------
    str
        The text without foreign properties.

    Examples
    --------
    >>> strip_foreign_xml_properties("<PROPERTY>layer = residual</PROPERTY><PROPERTY>x</PROPERTY>")
    '<PROPERTY>layer = residual</PROPERTY>'
    """

    def keep(match: re.Match[str]) -> str:
        body = match.group(1).strip()
        return match.group(0) if re.fullmatch(r"layer\s*=\s*\w+", body) else ""

    return _XML_PROPERTY.sub(keep, text)


def infer_layers(graph: nx.DiGraph) -> dict[str, str]:
    """Layers from the shape of a graph: roots components, leaves residuals.

    Parameters
    ----------
    graph : networkx.DiGraph
        A network's graph.

    Returns
    -------
    dict of str to str
        ``"component"`` for nodes without parents, ``"residual"`` for nodes without
        children, ``"variable"`` for the others.

    Examples
    --------
    >>> infer_layers(nx.DiGraph([("a", "v"), ("v", "R")]))
    {'a': 'component', 'v': 'variable', 'R': 'residual'}
    """
    layers = {}
    for node in graph.nodes:
        if not list(graph.predecessors(node)):
            layers[node] = "component"
        elif not list(graph.successors(node)):
            layers[node] = "residual"
        else:
            layers[node] = "variable"
    return layers


def check_loaded_layers(
    edges: Iterable[tuple[str, str]],
    states: Mapping[str, tuple[str, ...]],
    layers: Mapping[str, str],
    path: Path,
) -> None:
    """Check the layers recorded in a network file against the layering rules.

    Parameters
    ----------
    edges : iterable of (str, str)
        The network's arcs.
    states : Mapping[str, tuple of str]
        States of every node.
    layers : Mapping[str, str]
        Recorded layer of every node.
    path : pathlib.Path
        The file (named in messages).

    Raises
    ------
    NetworkSpecificationError
        What :func:`prognosis.structure.validate_structure` raises, prefixed with the
        file.
    """
    graph = nx.DiGraph()
    for node, node_states in states.items():
        graph.add_node(node, layer=layers[node], states=tuple(node_states))
    graph.add_edges_from(edges)
    try:
        validate_structure(graph)
    except NetworkSpecificationError as err:
        raise NetworkSpecificationError(f"network file '{path}': {err}") from err


def renormalise_loaded_cpds(model: Any, path: Path) -> None:
    """Check the CPDs of a model read from a file and renormalise near-stochastic columns.

    Parameters
    ----------
    model : pgmpy.models.DiscreteBayesianNetwork
        The model the reader returned (changed in place).
    path : pathlib.Path
        The file (named in messages).

    Raises
    ------
    NetworkSpecificationError
        If a probability is negative or not finite, or a column sums to more than
        :data:`~prognosis.structure.LOAD_SUM_TOLERANCE` away from 1.
    """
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
