"""Time-varying root priors: P(component faulty within a horizon T) from laws, histories, rates.

The root prior of a component node is the probability that the component is faulty by the
horizon ``T``, ``P(RUL <= T)``, per fault of the catalogue:

- a fault with a degradation law and a health history (estimates ``t, value[, sigma]`` of
  its deviation on the severity scale, ``t`` in the law's unit ``per``): the RUL of
  :func:`prognosis.rul.estimate_rul` on those estimates (without ``sigma``,
  :func:`prognosis.rul.rul_from_estimates` with the law's rate, diffusion and direction),
  counted from the last estimate, which is taken as now;
- a fault with a law and no history: the RUL from the nominal state theta = 0 under the
  law alone, its rate drawn from the law's rate distribution
  (:func:`prognosis.degradation.time_to_threshold`);
- a fault without a law: its constant failure rate, ``1 - exp(-lambda T)`` with ``T`` in
  operating hours (:func:`prognosis.learning.failure_probability`; the faults without a law
  of one component pool their rates, as the learned network's priors do).

A component's faults are taken as independent failure modes: the component is faulty when
any of them has failed, ``1 - prod(1 - p_i)``.  A probability estimated from ``n`` RUL
samples is known to about ``1/n``: a component prior from a law is kept within
``[1/(2n), 1 - 1/(2n)]``, since a prior of exactly 0 or 1 is one no alarm could revise
(the faults' own ``p_fail`` are reported unclipped).  A law replaces its fault's constant rate (it
is that fault's failure model).  Network components the catalogue does not know keep their
prior.

Horizons are ``<number><unit>`` with unit ``h`` (operating hours), ``d`` (calendar days of
the catalogue's ``hours_per_day`` operating hours, 24 unless it says otherwise) or ``km``.
Time and distance convert only through the catalogue's ``average_speed_kmh``: without it a
per-hour law or failure rate cannot be queried in km, nor a per-km law in hours or days.

References
----------
.. [1] A. Birolini, *Reliability Engineering: Theory and Practice*, 8th ed., Springer 2017,
   ch. 2 (series structure of independent failure modes; constant failure rate).
.. [2] J.Z. Sikorska, M. Hodkiewicz, L. Ma, "Prognostic modelling options for remaining
   useful life estimation by industry", Mechanical Systems and Signal Processing 25(5)
   (2011) 1803-1836, doi:10.1016/j.ymssp.2010.11.018.
.. [3] M.S. Jha, G. Dauphin-Tanguy, B. Ould-Bouamama, "Particle filter based hybrid
   prognostics for health monitoring of uncertain systems in bond graph framework",
   Mechanical Systems and Signal Processing 75 (2016) 301-329,
   doi:10.1016/j.ymssp.2016.01.010.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from prognosis.catalogue import FaultCatalogue, FaultMode
from prognosis.catalogue_values import degradation_direction
from prognosis.degradation import time_to_threshold
from prognosis.exceptions import PrognosisError
from prognosis.learning import failure_probability
from prognosis.network import PrognosisNetwork, TableCPD, build_prognosis_network
from prognosis.rul import RULDistribution, estimate_rul, rul_from_estimates

__all__ = [
    "HORIZON_UNITS",
    "HorizonError",
    "Horizon",
    "HealthHistory",
    "FaultPrior",
    "ComponentPrior",
    "parse_horizon",
    "horizon_in",
    "fault_rul",
    "horizon_priors",
    "apply_priors",
]

#: Horizon units: operating hours, calendar days, kilometres.
HORIZON_UNITS = ("h", "d", "km")

_LAW_UNIT = {"hour": "h", "day": "d", "km": "km"}
_HORIZON = re.compile(r"^\s*([-+0-9.eE]+|[-+]?inf|nan)\s*([A-Za-z]+)\s*$")


class HorizonError(PrognosisError, ValueError):
    """A horizon, a health history or a conversion is unusable; one line says which."""


@dataclass(frozen=True, slots=True)
class Horizon:
    """A prediction horizon: a positive amount of operating time or distance.

    Parameters
    ----------
    value : float
        The amount, finite and > 0.
    unit : {"h", "d", "km"}
        Operating hours, calendar days or kilometres.

    Raises
    ------
    HorizonError
        If the value is not a finite positive number or the unit is unknown.

    Examples
    --------
    >>> Horizon(30.0, "d")
    Horizon(value=30.0, unit='d')

    References
    ----------
    .. [1] Saxena, Celaya, Saha, Saha, Goebel, "Metrics for offline evaluation of
       prognostic performance", IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """

    value: float
    unit: Literal["h", "d", "km"]

    def __post_init__(self) -> None:
        if self.unit not in HORIZON_UNITS:
            raise HorizonError(f"horizon unit {self.unit!r}: expected one of "
                               f"{', '.join(HORIZON_UNITS)}")
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or v <= 0:
            raise HorizonError(f"horizon {v!r}{self.unit}: expected a finite number > 0")

    def __str__(self) -> str:
        return f"{self.value:g}{self.unit}"


@dataclass(frozen=True, slots=True, eq=False)
class HealthHistory:
    """Health estimates of one fault's deviation: ``t`` (law's unit), ``value``, ``sigma``.

    Parameters
    ----------
    fault : str
        The fault of the catalogue.
    t, value : numpy.ndarray
        Times (in the unit of the fault's law) and estimates of the deviation on the
        severity scale.
    sigma : numpy.ndarray or None
        Standard deviations of the estimates, or None.
    source : str
        Where the estimates come from (a file), for messages.

    Examples
    --------
    >>> HealthHistory("wheel_wear", np.array([0.0, 1e4]), np.array([-0.05, -0.051]), None).fault
    'wheel_wear'

    References
    ----------
    .. [1] Orchard, Vachtsevanos, "A particle-filtering approach for on-line fault
       diagnosis and failure prognosis", Trans. Inst. Meas. Control 31 (2009),
       doi:10.1177/0142331208092026.
    """

    fault: str
    t: np.ndarray
    value: np.ndarray
    sigma: np.ndarray | None = None
    source: str = ""


@dataclass(frozen=True, slots=True)
class FaultPrior:
    """One fault's probability of failure within the horizon, and how it was obtained.

    Parameters
    ----------
    fault : str
        Fault name.
    p_fail : float
        P(failed within the horizon).
    method : {"rate", "law", "history"}
        Constant failure rate, law from the nominal state, or health history.
    horizon : float
        The horizon in ``unit``.
    unit : str
        ``"h"`` for a rate, the law's unit otherwise.
    rul_median : float or None
        Median RUL in ``unit`` (``inf`` if most samples never fail); None for a rate.

    References
    ----------
    .. [1] Birolini, *Reliability Engineering*, 8th ed., Springer 2017, ch. 2.
    """

    fault: str
    p_fail: float
    method: str
    horizon: float
    unit: str
    rul_median: float | None = None


@dataclass(frozen=True, slots=True)
class ComponentPrior:
    """The new root prior of one component: P(faulty within the horizon), per fault.

    Parameters
    ----------
    component : str
        The component node.
    p_faulty : float
        ``1 - prod(1 - p_i)`` over its faults (independent failure modes); within
        ``[1/(2n), 1 - 1/(2n)]`` when a law with ``n`` samples contributes.
    faults : tuple of FaultPrior
        The faults' contributions (the faults without a law pooled in one ``rate``
        entry named by their names joined with ``+``).

    References
    ----------
    .. [1] Birolini, *Reliability Engineering*, 8th ed., Springer 2017, ch. 2.
    """

    component: str
    p_faulty: float
    faults: tuple[FaultPrior, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON: ``{"p_faulty", "faults": {name: {...}}}`` (inf as None)."""
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)
        return {"p_faulty": self.p_faulty, "faults": {
            f.fault: {"p_fail": f.p_fail, "method": f.method, "horizon": f.horizon,
                      "unit": f.unit, "rul_median": num(f.rul_median)}
            for f in self.faults}}


def parse_horizon(text: str) -> Horizon:
    """Parse ``"30d"``, ``"720h"`` or ``"5000km"``.

    Parameters
    ----------
    text : str
        A number followed by a unit of :data:`HORIZON_UNITS`.

    Returns
    -------
    Horizon
        The horizon.

    Raises
    ------
    HorizonError
        One line naming the text and what was expected.

    Examples
    --------
    >>> parse_horizon("30d"), str(parse_horizon("5e3km"))
    (Horizon(value=30.0, unit='d'), '5000km')

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    m = _HORIZON.match(str(text))
    expected = "a number > 0 and a unit h, d or km, e.g. 30d, 720h or 5000km"
    if m is None:
        raise HorizonError(f"--horizon {text!r}: expected {expected}")
    try:
        value = float(m.group(1))
    except ValueError:
        raise HorizonError(f"--horizon {text!r}: expected {expected}") from None
    unit = m.group(2)
    if unit not in HORIZON_UNITS:
        raise HorizonError(f"--horizon {text!r}: unknown unit {unit!r}; expected h "
                           f"(operating hours), d (days) or km")
    if not math.isfinite(value) or value <= 0:
        raise HorizonError(f"--horizon {text!r}: expected a finite number > 0, found {value:g}")
    return Horizon(value, unit)  # type: ignore[arg-type]


def horizon_in(horizon: Horizon, unit: str, catalogue: FaultCatalogue, what: str) -> float:
    """The horizon in another unit, through the catalogue's day length and speed.

    Parameters
    ----------
    horizon : Horizon
        The horizon.
    unit : {"h", "d", "km", "hour", "day"}
        The unit wanted (a law's ``per`` is accepted).
    catalogue : FaultCatalogue
        Gives ``hours_per_day`` (default 24) and ``average_speed_kmh``.
    what : str
        What needs the conversion, for the message (``"the law of fault 'x' (per hour)"``).

    Returns
    -------
    float
        The horizon in ``unit``.

    Raises
    ------
    HorizonError
        If time and distance must be mixed and the catalogue gives no average speed.

    Examples
    --------
    >>> from prognosis.catalogue import FaultMode
    >>> cat = FaultCatalogue((FaultMode("w", "wheel", "additive", (0.1, 1.0), 1.0,
    ...                                 parameter="r"),), hours_per_day=18.0)
    >>> horizon_in(Horizon(30.0, "d"), "h", cat, "x")
    540.0

    References
    ----------
    .. [1] EN 50126-1:2017, RAMS of railway applications (operating time as the
       reliability variable).
    """
    target = _LAW_UNIT.get(unit, unit)
    if target not in HORIZON_UNITS:
        raise HorizonError(f"unit {unit!r}: expected one of h, d, km")
    if target == horizon.unit:
        return float(horizon.value)
    per_day = catalogue.hours_per_day or 24.0
    if (horizon.unit == "km") != (target == "km"):
        speed = catalogue.average_speed_kmh
        if speed is None:
            side = "a distance into operating time" if horizon.unit == "km" else \
                "operating time into a distance"
            raise HorizonError(f"--horizon {horizon}: {what} needs the catalogue's "
                               f"[catalogue] average_speed_kmh to turn {side}, and "
                               f"{catalogue.source} gives none")
        hours = horizon.value / speed if horizon.unit == "km" else (
            horizon.value * (per_day if horizon.unit == "d" else 1.0))
        return hours * speed if target == "km" else (hours / per_day if target == "d"
                                                     else hours)
    # hours <-> days
    return horizon.value * per_day if target == "h" else horizon.value / per_day


def fault_rul(fault: FaultMode, history: HealthHistory | None = None, *,
              n_samples: int = 4000, seed: int = 0) -> RULDistribution:
    """The RUL distribution of a fault with a law, in the law's unit.

    Parameters
    ----------
    fault : FaultMode
        A fault with a degradation law.
    history : HealthHistory or None
        Health estimates of its deviation; None: from the nominal state under the law.
    n_samples : int
        Samples (particles) of the distribution.
    seed : int
        Randomness (the same seed gives the same samples for every horizon).

    Returns
    -------
    RULDistribution
        Counted from now: 0 without a history, the last estimate's time with one.

    Raises
    ------
    HorizonError
        If the fault has no law.
    RULInputError
        If the estimates are unusable.

    Examples
    --------
    >>> from prognosis.degradation import parse_degradation
    >>> law = parse_degradation({"law": "linear", "rate": 1e-3, "per": "hour",
    ...                          "threshold": 1.0, "source": "assumption"}, "d")
    >>> f = FaultMode("b", "bearing", "additive", (0.1, 1.0), 1.0, parameter="b",
    ...               degradation=law)
    >>> fault_rul(f).median()
    1000.0

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    law = fault.degradation
    if law is None:
        raise HorizonError(f"fault {fault.name!r}: has no degradation law")
    direction = degradation_direction(fault) or "rising"
    law = dataclasses.replace(law, direction=direction)  # type: ignore[arg-type]
    if history is not None:
        if history.sigma is not None:
            return estimate_rul(history.t, history.value, history.sigma, law,
                                n_particles=n_samples, seed=seed)
        return rul_from_estimates(
            history.t, history.value, None, law.law, law.threshold, rate=law.rate,
            diffusion=law.diffusion if law.law == "random-walk" else None,
            direction=direction, n_particles=n_samples, seed=seed)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    rate = np.asarray(law.rate.sample(n_samples, rng), dtype=float)
    rul = time_to_threshold(law, np.zeros_like(rate), rate, direction, rng)
    return RULDistribution(rul, 0.0, "law")


def horizon_priors(net: PrognosisNetwork, catalogue: FaultCatalogue, horizon: Horizon,
                   health: Mapping[str, HealthHistory] | None = None, *,
                   n_samples: int = 4000, seed: int = 0) -> dict[str, ComponentPrior]:
    """The root priors of a network's components for a horizon.

    Parameters
    ----------
    net : PrognosisNetwork
        The network; its components the catalogue knows get a new prior.
    catalogue : FaultCatalogue
        Failure rates and degradation laws.
    horizon : Horizon
        The horizon, counted from now.
    health : mapping of str to HealthHistory, optional
        Health histories by fault name (faults with a law only).
    n_samples, seed : int
        Samples of each RUL distribution (at least 100); randomness.

    Returns
    -------
    dict of str to ComponentPrior
        By component, in network order.

    Raises
    ------
    HorizonError
        A history for an unknown fault or one without a law, a component node with
        other than two states, or a unit conversion the catalogue cannot make.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> from prognosis.catalogue import FaultMode
    >>> cat = FaultCatalogue((FaultMode("w", "stator", "multiplicative", (0.1, 1.0), 2.0,
    ...                                 parameter="Rs"),))
    >>> p = horizon_priors(_demo_network(), cat, Horizon(8760.0, "h"))
    >>> round(p["stator"].p_faulty, 8)
    0.01736742

    References
    ----------
    .. [1] Birolini, *Reliability Engineering*, 8th ed., Springer 2017, ch. 2.
    .. [2] Sikorska, Hodkiewicz, Ma, MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 100:
        raise HorizonError(f"n_samples: expected an integer >= 100, found {n_samples!r}")
    health = dict(health or {})
    names = {f.name for f in catalogue.faults}
    for name, hist in health.items():
        where = f"--health {name}={hist.source}" if hist.source else f"health {name!r}"
        if name not in names:
            raise HorizonError(f"{where}: {catalogue.source} has no fault {name!r}; expected "
                               f"one of {', '.join(sorted(names))}")
        if catalogue.fault(name).degradation is None:
            raise HorizonError(f"{where}: fault {name!r} has no degradation law in "
                               f"{catalogue.source}; a health history needs one")
    known = set(catalogue.components)
    out: dict[str, ComponentPrior] = {}
    for component in (net.components or net.nodes):
        if component not in known or net.parents[component]:
            continue
        if len(net.states[component]) != 2:
            raise HorizonError(f"component {component!r}: a horizon prior needs two states "
                               f"(ok and a fault state), found {net.states[component]}")
        faults = catalogue.faults_of(component)
        parts: list[FaultPrior] = []
        plain = [f for f in faults if f.degradation is None]
        if plain:
            hours = horizon_in(horizon, "h", catalogue,
                               f"the failure rate of component {component!r} (per hour)")
            rate = float(sum(f.failure_rate for f in plain))
            parts.append(FaultPrior("+".join(f.name for f in plain),
                                    failure_probability(rate, hours), "rate", hours, "h"))
        for f in faults:
            if f.degradation is None:
                continue
            law = f.degradation
            t = horizon_in(horizon, law.per, catalogue,
                           f"the law of fault {f.name!r} (per {law.per})")
            rul = fault_rul(f, health.get(f.name), n_samples=n_samples, seed=seed)
            parts.append(FaultPrior(f.name, float(rul.p_fail(t)),
                                    "history" if f.name in health else "law", t,
                                    _LAW_UNIT[law.per], float(rul.median())))
        # independent failure modes: faulty when any has failed
        p = parts[0].p_fail if len(parts) == 1 else 1.0 - math.prod(
            1.0 - x.p_fail for x in parts)
        if any(x.method != "rate" for x in parts):
            floor = 0.5 / n_samples
            p = min(max(p, floor), 1.0 - floor)
        out[component] = ComponentPrior(component, float(p), tuple(parts))
    return out


def apply_priors(net: PrognosisNetwork,
                 priors: Mapping[str, float | ComponentPrior]) -> PrognosisNetwork:
    """A new network with the given components' root CPDs replaced.

    Parameters
    ----------
    net : PrognosisNetwork
        The network (with layers); it is not changed.
    priors : mapping of str to float or ComponentPrior
        P(faulty) by root component.

    Returns
    -------
    PrognosisNetwork
        The same structure and other CPDs, same name, the new root priors; ``net``
        itself when every given prior equals the network's own (nothing to replace, so
        queries give exactly today's answers).

    Raises
    ------
    HorizonError
        If a name is not a root of the network, has not two states, or a probability is
        not in [0, 1].

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> apply_priors(_demo_network(), {"stator": 0.2}).cpd("stator").column()["faulty"]
    0.2

    References
    ----------
    .. [1] Ankan, Textor, "pgmpy: A Python toolkit for Bayesian networks", JMLR 25(265)
       (2024).
    """
    cpds = {n: net.cpd(n) for n in net.nodes}
    changed = False
    for node, prior in priors.items():
        p = prior.p_faulty if isinstance(prior, ComponentPrior) else float(prior)
        if node not in net.states or net.parents[node]:
            raise HorizonError(f"prior for {node!r}: not a root node of network {net.name!r}")
        states = net.states[node]
        nominal = net.nominal_state(node) or states[0]
        if len(states) != 2 or nominal not in states:
            raise HorizonError(f"prior for {node!r}: expected two states (ok and a fault "
                               f"state), found {states}")
        if not 0.0 <= p <= 1.0:
            raise HorizonError(f"prior for {node!r}: expected a probability in [0, 1], "
                               f"found {p!r}")
        new = TableCPD(node, states,
                       np.array([1.0 - p if s == nominal else p for s in states]))
        changed = changed or not np.array_equal(new.values, cpds[node].values)
        cpds[node] = new
    if not changed:
        return net
    return build_prognosis_network(net.to_digraph(), cpds, name=net.name)
