"""Noisy-OR with leak for residual CPDs: the EM fit and its expansion to a full table.

``P(R = 1 | pa) = 1 - (1 - leak) * prod_{abnormal parents} (1 - p_parent,state)``, fitted
by EM over all rows of a campaign table (:func:`fit_noisy_or`) and expanded to a full
table (:func:`noisy_or_cpd`).  :mod:`prognosis.learning` uses both and re-exports the
public names.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass

import networkx as nx
import numpy as np
import pandas as pd

from prognosis.exceptions import NetworkSpecificationError
from prognosis.structure import NOMINAL_STATES, TableCPD, check_campaign_data, validate_structure

__all__ = [
    "EM_MAX_ITER",
    "EM_TOL",
    "NoisyOrFit",
    "fit_noisy_or",
    "fit_noisy_or_checked",
    "noisy_or_cpd",
    "expand_noisy_or",
]

logger = logging.getLogger("prognosis.learning")  # the learning log, where users look

#: Most EM iterations of a noisy-OR fit.
EM_MAX_ITER = 500


#: EM stops when the log-likelihood gains less than this.
EM_TOL = 1e-10


@dataclass(frozen=True, slots=True)
class NoisyOrFit:
    """Parameters of a noisy-OR-with-leak residual, fitted by :func:`fit_noisy_or`.

    Attributes
    ----------
    residual : str
        The residual node.
    alarm_state : str
        The residual's alarm state (its one non-nominal state).
    parents : tuple of str
        Parents, sorted by name.
    leak : float
        ``P(alarm | every parent nominal)``: the false-alarm rate.
    links : tuple of ((str, str), float)
        ``((parent, abnormal state), p)``: probability that this parent state alone
        raises the alarm (the detection rate net of the leak), in parent order then
        state order.
    n_rows : int
        Rows of campaign data used.
    iterations : int
        EM iterations run.
    converged : bool
        Whether the largest parameter change fell below the tolerance.

    Examples
    --------
    >>> fit = NoisyOrFit("R1", "1", ("stator",), 0.01, ((("stator", "faulty"), 0.9),),
    ...                  100, 1, True)
    >>> fit.link("stator", "faulty")
    0.9
    """

    residual: str
    alarm_state: str
    parents: tuple[str, ...]
    leak: float
    links: tuple[tuple[tuple[str, str], float], ...]
    n_rows: int
    iterations: int
    converged: bool

    def link(self, parent: str, state: str) -> float:
        """Link probability of one abnormal parent state.

        Parameters
        ----------
        parent : str
            A parent of the residual.
        state : str
            One of its abnormal states.

        Returns
        -------
        float
            ``p_parent,state``.

        Raises
        ------
        NetworkSpecificationError
            If there is no link for this parent state.

        Examples
        --------
        >>> NoisyOrFit("R", "1", ("a",), 0.0, ((("a", "faulty"), 0.5),), 1, 1, True).link(
        ...     "a", "faulty")
        0.5
        """
        for key, value in self.links:
            if key == (parent, state):
                return value
        raise NetworkSpecificationError(
            f"noisy-OR of residual '{self.residual}': no link for parent '{parent}' in "
            f"state '{state}'; expected one of {tuple(k for k, _ in self.links)}"
        )


def _noisy_or_setup(
    structure: nx.DiGraph, residual: str
) -> tuple[tuple[str, ...], str, str, list[tuple[str, str]]]:
    if residual not in structure.nodes or structure.nodes[residual]["layer"] != "residual":
        raise NetworkSpecificationError(
            f"noisy-OR: '{residual}' is not a residual of the structure"
        )
    states = structure.nodes[residual]["states"]
    nominal = NOMINAL_STATES["residual"]
    if len(states) != 2:
        raise NetworkSpecificationError(
            f"noisy-OR of residual '{residual}': needs two states (nominal '0' and an alarm), "
            f"found {states}"
        )
    alarm = next(s for s in states if s != nominal)
    parents = tuple(sorted(structure.predecessors(residual)))
    causes: list[tuple[str, str]] = []
    for parent in parents:
        layer = structure.nodes[parent]["layer"]
        for state in structure.nodes[parent]["states"]:
            if state != NOMINAL_STATES[layer]:
                causes.append((parent, state))
    return parents, nominal, alarm, causes


def fit_noisy_or(
    structure: nx.DiGraph,
    data: pd.DataFrame,
    residual: str,
    *,
    pseudo_counts: tuple[float, float] = (1.0, 1.0),
    max_iter: int = EM_MAX_ITER,
    tol: float = EM_TOL,
) -> NoisyOrFit:
    """Fit a noisy-OR-with-leak model of one residual by expectation-maximisation.

    Model: every abnormal parent state ``(c, s)`` present in a row raises the alarm
    independently with probability ``p_cs``, and a leak raises it with probability
    ``leak`` in every row; the alarm is the OR of these hidden causes.  EM treats the
    causes as latent: given an alarm, cause ``i`` is credited ``q_i / P(alarm)``; the
    M-step adds the pseudo counts ``(a, b)`` (alarm, no alarm) to the expected counts,
    i.e. a MAP estimate under a ``Beta(a + 1, b + 1)`` prior, which keeps every
    parameter strictly inside (0, 1).  Single-fault rows identify each link
    directly; multiple-fault rows are used too.  Rows are grouped into distinct
    patterns first, so the cost is per pattern, not per row.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`prognosis.network.validate_structure`.
    data : pandas.DataFrame
        Campaign table, see :func:`prognosis.network.check_campaign_data`.
    residual : str
        A residual node with two states.
    pseudo_counts : tuple of float, optional
        ``(a, b)`` >= 0: pseudo alarms and pseudo non-alarms added to every parameter.
    max_iter : int, optional
        EM iteration limit.
    tol : float, optional
        Stop when no parameter moves by more than this.

    Returns
    -------
    NoisyOrFit
        Leak and link probabilities.

    Raises
    ------
    NetworkSpecificationError
        If ``residual`` is not a two-state residual, the data are invalid, or the pseudo
        counts are negative or not finite.

    Examples
    --------
    >>> import networkx as nx, pandas as pd
    >>> g = nx.DiGraph([("a", "R"), ("b", "R")])
    >>> nx.set_node_attributes(g, {"a": "component", "b": "component", "R": "residual"},
    ...                        "layer")
    >>> rows = ([("ok", "ok", "0")] * 95 + [("ok", "ok", "1")] * 5
    ...         + [("faulty", "ok", "1")] * 80 + [("faulty", "ok", "0")] * 20
    ...         + [("ok", "faulty", "1")] * 50 + [("ok", "faulty", "0")] * 50)
    >>> fit = fit_noisy_or(g, pd.DataFrame(rows, columns=["a", "b", "R"]), "R",
    ...                    pseudo_counts=(0.0, 0.0))
    >>> round(fit.leak, 4), round(fit.link("a", "faulty"), 4), round(fit.link("b", "faulty"), 4)
    (0.05, 0.7895, 0.4737)

    References
    ----------
    .. [1] Pearl, J., *Probabilistic Reasoning in Intelligent Systems*, Morgan
       Kaufmann, 1988, section 4.3.2 (noisy-OR).
    .. [2] Henrion, M., "Some practical issues in constructing belief networks",
       *Uncertainty in Artificial Intelligence* 3, 1989 (the leak).
    .. [3] Vomlel, J., "Noisy-or classifier", *International Journal of Intelligent
       Systems* 21, 2006 (EM for noisy-OR parameters).
    """
    structure = validate_structure(structure)
    parents, _, _, _ = _noisy_or_setup(structure, residual)
    a, b = (float(x) for x in pseudo_counts)
    if not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b < 0:
        raise NetworkSpecificationError(
            f"noisy-OR of residual '{residual}': pseudo_counts {pseudo_counts!r}; expected two "
            "finite numbers >= 0"
        )
    table = check_campaign_data(structure, data, nodes=(residual, *parents))
    return fit_noisy_or_checked(structure, table, residual, a, b, max_iter, tol)


def fit_noisy_or_checked(
    structure: nx.DiGraph,
    table: pd.DataFrame,
    residual: str,
    a: float,
    b: float,
    max_iter: int,
    tol: float,
) -> NoisyOrFit:
    """EM of :func:`fit_noisy_or` on a validated structure and a checked table.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure already returned by
        :func:`~prognosis.structure.validate_structure`.
    table : pandas.DataFrame
        A table already returned by :func:`~prognosis.structure.check_campaign_data`.
    residual : str
        The residual node.
    a, b : float
        Beta prior pseudo counts (alarm, quiet) of every link and of the leak.
    max_iter : int
        Most EM iterations.
    tol : float
        Stop when the log-likelihood gains less.

    Returns
    -------
    NoisyOrFit
        The fit.
    """
    parents, _, alarm, causes = _noisy_or_setup(structure, residual)
    # Distinct patterns: which causes are active, and whether the alarm fired.  The
    # checked table's columns are categorical over the node's states, so codes index
    # states.
    cause_index = {cause: i for i, cause in enumerate(causes)}
    active = np.zeros((len(table), len(causes)), dtype=bool)
    for parent in parents:
        codes = table[parent].cat.codes.to_numpy()
        for k, state in enumerate(structure.nodes[parent]["states"]):
            if (parent, state) in cause_index:
                active[:, cause_index[(parent, state)]] = codes == k
    alarm_code = structure.nodes[residual]["states"].index(alarm)
    fired = (table[residual].cat.codes.to_numpy() == alarm_code).astype(np.int64)
    bits = np.column_stack([active.astype(np.int64), fired])
    if bits.shape[1] < 63:  # one integer per row: a 1-D unique is much faster
        weights_of_bits = 1 << np.arange(bits.shape[1], dtype=np.int64)
        keys, inverse = np.unique(bits @ weights_of_bits, return_inverse=True)
        patterns = (keys[:, None] >> np.arange(bits.shape[1])) & 1
    else:
        patterns, inverse = np.unique(bits, axis=0, return_inverse=True)
    weights = np.bincount(inverse.ravel(), minlength=len(patterns)).astype(float)
    pattern_active = patterns[:, :-1].astype(bool)
    pattern_fired = patterns[:, -1].astype(bool)
    # Column 0 is the leak, always active.
    causes_on = np.column_stack([np.ones(len(patterns), dtype=bool), pattern_active])
    exposure = (causes_on * weights[:, None]).sum(axis=0)

    # Start from the detection rate of the rows where each cause is active.
    theta = np.empty(causes_on.shape[1])
    for j in range(causes_on.shape[1]):
        on = causes_on[:, j]
        theta[j] = ((weights * pattern_fired)[on].sum() + a + 0.5) / (
            weights[on].sum() + a + b + 1.0
        )
    theta = np.clip(theta, 1e-6, 1 - 1e-6)
    theta[0] = min(theta[0], 0.5)

    converged = False
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 - reported after the loop
        q = np.where(causes_on, theta[None, :], 0.0)
        p_alarm = 1.0 - np.prod(1.0 - q, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            credit = np.where(
                pattern_fired[:, None] & (p_alarm[:, None] > 0), q / p_alarm[:, None], 0.0
            )
        expected = (credit * weights[:, None]).sum(axis=0)
        denominator = exposure + a + b
        new = np.where(
            denominator > 0, (expected + a) / np.where(denominator > 0, denominator, 1.0), theta
        )
        new = np.clip(new, 0.0, 1.0)
        change = float(np.max(np.abs(new - theta)))
        theta = new
        if change < tol:
            converged = True
            break
    if not converged:
        logger.info(
            "noisy-OR of residual '%s': EM stopped after %d iterations", residual, iterations
        )
    unseen = [causes[j - 1] for j in range(1, len(theta)) if exposure[j] == 0]
    if unseen:
        logger.info(
            "noisy-OR of residual '%s': no campaign row with %s; their links are the prior "
            "mean a / (a + b)",
            residual,
            ", ".join(f"{c}={s}" for c, s in unseen),
        )
    return NoisyOrFit(
        residual=residual,
        alarm_state=alarm,
        parents=parents,
        leak=float(theta[0]),
        links=tuple((cause, float(theta[i + 1])) for i, cause in enumerate(causes)),
        n_rows=len(table),
        iterations=iterations,
        converged=converged,
    )


def noisy_or_cpd(structure: nx.DiGraph, fit: NoisyOrFit) -> TableCPD:
    """Expand a noisy-OR-with-leak fit into a full table.

    ``P(alarm | pa) = 1 - (1 - leak) * prod(1 - p_cs)`` over the abnormal parent states
    ``(c, s)`` present in ``pa``; ``P(nominal | pa)`` is the rest.

    Parameters
    ----------
    structure : networkx.DiGraph
        The structure the fit was made on.
    fit : NoisyOrFit
        Output of :func:`fit_noisy_or`.

    Returns
    -------
    TableCPD
        CPD of the residual, parents sorted by name.

    Raises
    ------
    NetworkSpecificationError
        If the fit does not match the structure.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph([("a", "R")])
    >>> nx.set_node_attributes(g, {"a": "component", "R": "residual"}, "layer")
    >>> fit = NoisyOrFit("R", "1", ("a",), 0.1, ((("a", "faulty"), 0.5),), 0, 0, True)
    >>> noisy_or_cpd(g, fit).column({"a": "faulty"})  # 1 - 0.9 * 0.5
    {'0': 0.45, '1': 0.55}

    References
    ----------
    .. [1] Pearl, J., *Probabilistic Reasoning in Intelligent Systems*, Morgan
       Kaufmann, 1988, section 4.3.2 (noisy-OR).
    """
    return expand_noisy_or(validate_structure(structure), fit)


def expand_noisy_or(structure: nx.DiGraph, fit: NoisyOrFit) -> TableCPD:
    """:func:`noisy_or_cpd` on a validated structure.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure already returned by
        :func:`~prognosis.structure.validate_structure`.
    fit : NoisyOrFit
        A fit of one of its residuals.

    Returns
    -------
    TableCPD
        The full table.

    Raises
    ------
    NetworkSpecificationError
        If the fit's parents or alarm state disagree with the structure.
    """
    parents, nominal, alarm, causes = _noisy_or_setup(structure, fit.residual)
    if parents != fit.parents or alarm != fit.alarm_state or [c for c, _ in fit.links] != causes:
        raise NetworkSpecificationError(
            f"noisy-OR of residual '{fit.residual}': fit has parents {fit.parents}; "
            f"expected {parents} from the structure"
        )
    link = dict(fit.links)
    parent_states = tuple(structure.nodes[p]["states"] for p in parents)
    states = structure.nodes[fit.residual]["states"]
    n_columns = math.prod(len(s) for s in parent_states)
    p_quiet = np.empty(n_columns)
    for j, config in enumerate(itertools.product(*parent_states)):
        survive = 1.0 - fit.leak
        for parent, state in zip(parents, config, strict=True):
            survive *= 1.0 - link.get((parent, state), 0.0)
        p_quiet[j] = survive
    values = np.vstack([p_quiet if s == nominal else 1.0 - p_quiet for s in states])
    return TableCPD(fit.residual, states, values, parents=parents, parent_states=parent_states)
