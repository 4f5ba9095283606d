"""Learning a :class:`~prognosis.network.PrognosisNetwork` from campaign statistics.

The campaign gives a tidy table: one row per simulated scenario, one column per node
of the fault-propagation structure, values being state names (component ``ok`` /
``faulty``, variable ``low`` / ``normal`` / ``high``, residual ``0`` / ``1``).  From it:

- **component priors** come from failure rates, not from the campaign (whose fault
  frequencies are a design choice): ``P(faulty within T) = 1 - exp(-lambda T)``, with
  ``lambda`` in failures per 1e6 operating hours;
- **variable and residual CPDs** are full tables estimated with a BDeu or Dirichlet
  prior (:func:`prognosis.network.fit_tabular_cpds`), never by raw maximum likelihood;
- for residuals with large parent sets, a **noisy-OR with leak** per residual,
  ``P(R = 1 | pa) = 1 - (1 - leak) * prod_{abnormal parents} (1 - p_parent,state)``,
  fitted by EM over all rows and expanded to a full table (:func:`fit_noisy_or`,
  :func:`noisy_or_cpd`); or a *hybrid*: a Dirichlet table whose prior mean is the
  noisy-OR fit, so parent configurations the campaign never ran fall back to the
  noisy-OR extrapolation instead of a uniform column.

This module does not import pgmpy; the estimator calls live in
:mod:`prognosis.network`.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Mapping
from typing import Literal

import networkx as nx
import numpy as np
import pandas as pd

from prognosis.exceptions import NetworkSpecificationError
from prognosis.network import build_prognosis_network, fit_tabular_cpds
from prognosis.network_model import PrognosisNetwork
from prognosis.noisy_or import (
    EM_MAX_ITER,
    EM_TOL,
    NoisyOrFit,
    expand_noisy_or,
    fit_noisy_or,
    fit_noisy_or_checked,
    noisy_or_cpd,
)
from prognosis.structure import NOMINAL_STATES, TableCPD, check_campaign_data, validate_structure

__all__ = [
    "RATE_UNIT_HOURS",
    "failure_probability",
    "component_prior_cpds",
    "NoisyOrFit",
    "fit_noisy_or",
    "noisy_or_cpd",
    "combine_single_causes",
    "learn_network",
]

logger = logging.getLogger(__name__)

#: Failure rates are given per this many operating hours.
RATE_UNIT_HOURS: float = 1e6

ResidualModel = Literal["table", "noisy-or", "hybrid"]
_RESIDUAL_MODELS = ("table", "noisy-or", "hybrid")


# ---------------------------------------------------------------------------------------
# Component priors from failure rates
# ---------------------------------------------------------------------------------------


def failure_probability(rate: float, horizon_hours: float) -> float:
    """Probability of at least one failure within a horizon, for a constant rate.

    Parameters
    ----------
    rate : float
        Failure rate ``lambda`` in failures per 1e6 operating hours (>= 0).
    horizon_hours : float
        Horizon ``T`` in operating hours (> 0).

    Returns
    -------
    float
        ``1 - exp(-lambda * T / 1e6)``, computed as ``-expm1(...)`` for accuracy at
        small rates.

    Raises
    ------
    NetworkSpecificationError
        If the rate is negative or not finite, or the horizon is not positive.

    Examples
    --------
    >>> round(failure_probability(2.0, 8760.0), 8)
    0.01736742
    >>> failure_probability(1.0, 1e6) == 1 - math.exp(-1)
    True

    References
    ----------
    .. [1] EN 50126-1:2017, *Railway applications - The specification and demonstration
       of reliability, availability, maintainability and safety (RAMS)*, constant
       failure rate model.
    """
    rate = float(rate)
    horizon = float(horizon_hours)
    if not math.isfinite(rate) or rate < 0:
        raise NetworkSpecificationError(
            f"failure rate {rate!r}: expected a finite number >= 0 (failures per 1e6 hours)"
        )
    if not math.isfinite(horizon) or horizon <= 0:
        raise NetworkSpecificationError(
            f"horizon {horizon_hours!r}: expected a positive number of operating hours"
        )
    return float(-math.expm1(-rate * horizon / RATE_UNIT_HOURS))


def component_prior_cpds(
    structure: nx.DiGraph,
    failure_rates: Mapping[str, float],
    horizon_hours: float,
) -> dict[str, TableCPD]:
    """Root CPDs of the components from their failure rates.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`prognosis.network.validate_structure`.
    failure_rates : Mapping[str, float]
        Failure rate of every component, failures per 1e6 operating hours (the sum over
        the component's fault modes).
    horizon_hours : float
        Horizon ``T`` in operating hours.

    Returns
    -------
    dict of str to TableCPD
        Per component, ``P(ok) = exp(-lambda T)`` and ``P(faulty) = 1 - exp(-lambda T)``.

    Raises
    ------
    NetworkSpecificationError
        If a component has no rate, a rate names no component, a component does not have
        exactly two states (``ok`` and one fault state), or a rate or the horizon is
        invalid.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph([("bearing", "R1")])
    >>> nx.set_node_attributes(g, {"bearing": "component", "R1": "residual"}, "layer")
    >>> cpd = component_prior_cpds(g, {"bearing": 1.0}, 1e6)["bearing"]
    >>> round(cpd.column()["faulty"], 6)
    0.632121

    References
    ----------
    .. [1] Priors from failure rates, P(faulty within T) = 1 - exp(-lambda T) (the
       toolkit's bond-graph-to-Bayesian-network mapping); relative rates after the
       IEEE Motor Reliability Working Group survey (1985) and the EPRI motor survey
       (1983): bearings > stator > rotor.
    """
    structure = validate_structure(structure)
    components = [n for n in structure.nodes if structure.nodes[n]["layer"] == "component"]
    unknown = sorted(set(failure_rates) - set(components))
    if unknown:
        raise NetworkSpecificationError(
            f"failure rate given for '{unknown[0]}', which is not a component of the structure"
        )
    cpds: dict[str, TableCPD] = {}
    for component in components:
        if component not in failure_rates:
            raise NetworkSpecificationError(
                f"component '{component}' has no failure rate; expected one per component"
            )
        states = structure.nodes[component]["states"]
        if len(states) != 2:
            raise NetworkSpecificationError(
                f"component '{component}': a failure-rate prior needs two states ('ok' and a "
                f"fault state), found {states}"
            )
        p_fault = failure_probability(failure_rates[component], horizon_hours)
        nominal = NOMINAL_STATES["component"]
        values = [1.0 - p_fault if s == nominal else p_fault for s in states]
        cpds[component] = TableCPD(component, states, np.asarray(values))
    return cpds


# ---------------------------------------------------------------------------------------
# The whole network
# ---------------------------------------------------------------------------------------


def combine_single_causes(cpd: TableCPD, structure: nx.DiGraph) -> np.ndarray:
    """Columns of a deviation variable for several abnormal parents, from the single ones.

    For a parent configuration with the set ``A`` of parents in a non-nominal state, let
    ``b`` be the column with every parent nominal and ``s_a`` the column with only ``a``
    abnormal (in its state of the configuration).  Each cause independently pushes the
    variable out of ``normal`` with probability ``q_a = 1 - s_a[normal] / b[normal]``
    (clipped to [0, 1]), so ``P(normal | A) = b[normal] * prod_a (1 - q_a)`` (a noisy-OR
    on the nominal state, with ``b`` as the leak); the abnormal mass is shared among the
    abnormal states in proportion to the causes' own abnormal masses.  Configurations
    with at most one abnormal parent keep their column.

    Parameters
    ----------
    cpd : TableCPD
        A fitted table of a variable node (columns for every parent configuration).
    structure : networkx.DiGraph
        The validated structure (for the nominal states of the parents).

    Returns
    -------
    numpy.ndarray
        The combined table, shape of ``cpd.values``; columns sum to one.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph([("a", "v"), ("b", "v")])
    >>> nx.set_node_attributes(g, {"a": "component", "b": "component", "v": "variable"},
    ...                        "layer")
    >>> g = validate_structure(g)
    >>> cols = {("ok", "ok"): [0.05, 0.9, 0.05], ("ok", "faulty"): [0.45, 0.45, 0.1],
    ...         ("faulty", "ok"): [0.05, 0.45, 0.5], ("faulty", "faulty"): [1/3] * 3}
    >>> import itertools
    >>> order = list(itertools.product(("ok", "faulty"), repeat=2))
    >>> cpd = TableCPD("v", ("low", "normal", "high"), np.array([cols[c] for c in order]).T,
    ...                parents=("a", "b"), parent_states=(("ok", "faulty"),) * 2)
    >>> both = combine_single_causes(cpd, g)[:, 3]  # a and b faulty
    >>> [round(float(x), 4) for x in both]  # normal: 0.9 * (1 - 0.5) * (1 - 0.5)
    [0.3523, 0.225, 0.4227]
    """
    values = np.asarray(cpd.values, dtype=float).copy()
    if not cpd.parents:
        return values
    nominal_v = NOMINAL_STATES[structure.nodes[cpd.node]["layer"]]
    if nominal_v not in cpd.states:
        return values
    iv = cpd.states.index(nominal_v)
    nominal_p = {p: NOMINAL_STATES[structure.nodes[p]["layer"]] for p in cpd.parents}
    base_assign = dict(nominal_p)
    base = values[:, cpd.column_index(base_assign)]
    for config in itertools.product(*cpd.parent_states):
        assign = dict(zip(cpd.parents, config, strict=True))
        abnormal = [p for p in cpd.parents if assign[p] != nominal_p[p]]
        if len(abnormal) < 2:
            continue
        singles = [values[:, cpd.column_index(base_assign | {p: assign[p]})] for p in abnormal]
        keep = base[iv]
        for col in singles:
            q = 1.0 - col[iv] / base[iv] if base[iv] > 0 else 1.0
            keep *= 1.0 - min(max(q, 0.0), 1.0)
        weights = np.sum([np.delete(col, iv) for col in singles], axis=0)
        total = float(weights.sum())
        share = weights / total if total > 0 else np.full(weights.size, 1.0 / weights.size)
        column = np.insert(share * (1.0 - keep), iv, keep)
        values[:, cpd.column_index(assign)] = column / column.sum()
    return values


def learn_network(
    structure: nx.DiGraph,
    data: pd.DataFrame,
    *,
    failure_rates: Mapping[str, float],
    horizon_hours: float,
    prior_type: Literal["BDeu", "dirichlet"] = "BDeu",
    equivalent_sample_size: float = 5.0,
    pseudo_counts: float | Mapping[str, object] | None = None,
    residual_model: ResidualModel | Mapping[str, ResidualModel] = "table",
    noisy_or_pseudo_counts: tuple[float, float] = (1.0, 1.0),
    variable_model: Literal["table", "hybrid"] = "table",
    name: str = "prognosis",
) -> PrognosisNetwork:
    """Learn every CPD of a fault-propagation network from campaign statistics.

    Components get failure-rate priors (:func:`component_prior_cpds`); the campaign's
    component columns are only used as parents.  Variables get full tables with the
    chosen prior (:func:`prognosis.network.fit_tabular_cpds`).  Each residual gets,
    according to ``residual_model``:

    - ``"table"``: a full table with the chosen prior;
    - ``"noisy-or"``: the expanded noisy-OR-with-leak fit (:func:`fit_noisy_or`), for
      large parent sets (the number of parameters grows linearly, not exponentially);
    - ``"hybrid"``: a full table with a Dirichlet prior whose mean is the noisy-OR fit,
      ``equivalent_sample_size`` pseudo observations per parent configuration, so seen
      configurations follow the counts and unseen ones the noisy-OR extrapolation.

    Parameters
    ----------
    structure : networkx.DiGraph
        A structure accepted by :func:`prognosis.network.validate_structure`.
    data : pandas.DataFrame
        Campaign table, see :func:`prognosis.network.check_campaign_data`.
    failure_rates : Mapping[str, float]
        Failure rate per component, failures per 1e6 operating hours.
    horizon_hours : float
        Prior horizon ``T`` in operating hours.
    prior_type : {"BDeu", "dirichlet"}, optional
        Prior of the full tables.
    equivalent_sample_size : float, optional
        BDeu equivalent sample size per node; for ``"hybrid"`` residuals, the pseudo
        observations per parent configuration.
    pseudo_counts : float or Mapping, optional
        Dirichlet pseudo counts (see :func:`prognosis.network.fit_tabular_cpds`).
    residual_model : {"table", "noisy-or", "hybrid"} or Mapping[str, str], optional
        One model for every residual, or a model per residual (unlisted: ``"table"``).
    noisy_or_pseudo_counts : tuple of float, optional
        ``(a, b)`` for :func:`fit_noisy_or`.
    variable_model : {"table", "hybrid"}, optional
        ``"table"``: full tables with the chosen prior, so a parent configuration the
        campaign never ran (two faulty components, when it only ran single faults) gets
        the prior's uniform column.  ``"hybrid"``: a Dirichlet table whose prior mean
        combines the single-cause columns (:func:`combine_single_causes`), so such a
        column says what the single faults do together; seen configurations follow
        their counts.
    name : str, optional
        Network name.

    Returns
    -------
    PrognosisNetwork
        The learned network, layers recorded.

    Raises
    ------
    NetworkSpecificationError
        If the structure, the data, the rates, the prior or the residual models are
        invalid.

    Examples
    --------
    >>> import networkx as nx, pandas as pd
    >>> g = nx.DiGraph([("stator", "R1")])
    >>> nx.set_node_attributes(g, {"stator": "component", "R1": "residual"}, "layer")
    >>> df = pd.DataFrame({"stator": ["ok"] * 50 + ["faulty"] * 50,
    ...                    "R1": ["0"] * 48 + ["1"] * 2 + ["1"] * 45 + ["0"] * 5})
    >>> net = learn_network(g, df, failure_rates={"stator": 2.0}, horizon_hours=8760.0)
    >>> round(net.cpd("stator").column()["faulty"], 6)  # not the campaign's 0.5
    0.017367
    >>> round(net.cpd("R1").column({"stator": "faulty"})["1"], 4)  # (45 + 1.25) / (50 + 2.5)
    0.881

    References
    ----------
    .. [1] The toolkit's bond-graph-to-Bayesian-network mapping (its own design): CPDs
       counted from simulated fault campaigns, priors from failure rates; cf. Wu, Jiang,
       Lu, Zhou, *Mathematical Problems in Engineering*, 2015.
    .. [2] Heckerman, D., Geiger, D. and Chickering, D. M., "Learning Bayesian
       networks: the combination of knowledge and statistical data", *Machine
       Learning* 20, 1995.
    """
    structure = validate_structure(structure)
    table = check_campaign_data(structure, data)
    residuals = [n for n in structure.nodes if structure.nodes[n]["layer"] == "residual"]
    models = _residual_models(residuals, residual_model)

    a, b = (float(x) for x in noisy_or_pseudo_counts)
    if not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b < 0:
        raise NetworkSpecificationError(
            f"noisy_or_pseudo_counts {noisy_or_pseudo_counts!r}: expected two finite numbers >= 0"
        )
    cpds: dict[str, TableCPD] = dict(component_prior_cpds(structure, failure_rates, horizon_hours))
    tabular = [
        n
        for n in structure.nodes
        if structure.nodes[n]["layer"] == "variable" or models.get(n) == "table"
    ]
    cpds.update(
        fit_tabular_cpds(
            structure,
            table,
            nodes=tabular,
            prior_type=prior_type,
            equivalent_sample_size=equivalent_sample_size,
            pseudo_counts=pseudo_counts,
        )
    )
    if variable_model not in ("table", "hybrid"):
        raise NetworkSpecificationError(
            f"variable_model {variable_model!r} is unknown; expected 'table' or 'hybrid'"
        )
    hybrid_counts: dict[str, np.ndarray] = {}
    if variable_model == "hybrid":
        strength = float(equivalent_sample_size)
        if not (strength > 0 and math.isfinite(strength)):
            raise NetworkSpecificationError(
                f"equivalent_sample_size {equivalent_sample_size!r}: expected a positive number"
            )
        for node in structure.nodes:
            if structure.nodes[node]["layer"] == "variable":
                mean = combine_single_causes(cpds[node], structure)
                hybrid_counts[node] = np.maximum(strength * mean, 1e-12)
    for residual in residuals:
        if models[residual] == "table":
            continue
        fit = fit_noisy_or_checked(structure, table, residual, a, b, EM_MAX_ITER, EM_TOL)
        expanded = expand_noisy_or(structure, fit)
        if models[residual] == "noisy-or":
            cpds[residual] = expanded
        else:
            strength = float(equivalent_sample_size)
            if not (strength > 0 and math.isfinite(strength)):
                raise NetworkSpecificationError(
                    f"equivalent_sample_size {equivalent_sample_size!r}: expected a positive number"
                )
            # Strictly positive pseudo counts: a noisy-OR column is never exactly 0 or 1
            # when the fit's parameters are inside (0, 1), but guard against round-off.
            hybrid_counts[residual] = np.maximum(strength * expanded.values, 1e-12)
    if hybrid_counts:
        cpds.update(
            fit_tabular_cpds(
                structure,
                table,
                nodes=list(hybrid_counts),
                prior_type="dirichlet",
                pseudo_counts=hybrid_counts,
            )
        )
    return build_prognosis_network(structure, cpds, name=name)


def _residual_models(residuals: list[str], spec: str | Mapping[str, str]) -> dict[str, str]:
    if isinstance(spec, str):
        if spec not in _RESIDUAL_MODELS:
            raise NetworkSpecificationError(
                f"residual_model {spec!r} is unknown; expected one of {_RESIDUAL_MODELS}"
            )
        return {r: spec for r in residuals}
    if not isinstance(spec, Mapping):
        raise NetworkSpecificationError(
            f"residual_model: expected a model name or a mapping, found {type(spec).__name__}"
        )
    unknown = sorted(set(spec) - set(residuals))
    if unknown:
        raise NetworkSpecificationError(
            f"residual_model names '{unknown[0]}', which is not a residual of the structure"
        )
    models = {}
    for residual in residuals:
        model = spec.get(residual, "table")
        if model not in _RESIDUAL_MODELS:
            raise NetworkSpecificationError(
                f"residual '{residual}': residual_model {model!r} is unknown; expected one of "
                f"{_RESIDUAL_MODELS}"
            )
        models[residual] = model
    return models
