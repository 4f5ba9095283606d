"""Campaign building: the scenarios of a spec (:func:`build_campaign`, :func:`campaign_from_spec`).

Re-exported by :mod:`prognosis.campaign`, whose docstring describes how scenario seeds
derive from the campaign seed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from prognosis._campaign_store import SPEC_FORMAT, SPEC_VERSION
from prognosis._campaign_values import (
    Campaign,
    FaultInjection,
    FaultScenario,
    FrozenMapping,
    OperatingPoint,
    ParameterDraws,
    freeze,
    thaw,
)
from prognosis.catalogue import (
    FaultCatalogue,
    catalogue_from_dict,
    catalogue_to_dict,
    validate_catalogue,
)
from prognosis.exceptions import CampaignError

if TYPE_CHECKING:
    from bg_core.types import Parameter

__all__ = ["build_campaign", "campaign_from_spec"]


def _positive_int(value: object, key: str) -> int:
    if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 1:
        raise CampaignError(f"build_campaign: {key} must be a positive integer, found {value!r}")
    return int(value)


def _finite(value: object, key: str, *, minimum: float | None = None) -> float:
    number = (
        float(value)
        if isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
        else math.nan
    )
    if not math.isfinite(number) or (minimum is not None and number < minimum):
        bound = "" if minimum is None else f" >= {minimum:g}"
        raise CampaignError(
            f"build_campaign: {key} must be a finite number{bound}, found {value!r}"
        )
    return number


def _severity_levels(lo: float, hi: float, n: int) -> list[float]:
    if n == 1:
        return [0.5 * (lo + hi)]
    return [float(v) for v in np.linspace(lo, hi, n)]


def _double_pairs(
    catalogue: FaultCatalogue, double_faults: bool | Sequence[Sequence[str]]
) -> list[list[str]]:
    if double_faults is False:
        return []
    if double_faults is True:
        return [
            [a.name, b.name]
            for a, b in itertools.combinations(catalogue.faults, 2)
            if a.component != b.component
        ]
    names = {f.name for f in catalogue.faults}
    pairs: list[list[str]] = []
    for pair in double_faults:
        if isinstance(pair, str) or len(pair) != 2 or pair[0] == pair[1]:
            raise CampaignError(
                f"build_campaign: double_faults item {pair!r}: expected two different fault names"
            )
        for name in pair:
            if name not in names:
                raise CampaignError(
                    f"build_campaign: double_faults item {list(pair)!r}: the catalogue has no "
                    f"fault {name!r}"
                )
        ordered = sorted(pair)
        if ordered in pairs:
            raise CampaignError(f"build_campaign: double_faults item {list(pair)!r} is repeated")
        pairs.append(ordered)
    return sorted(pairs)


def build_campaign(
    parameters: Mapping[str, Parameter],
    sensors: Iterable[str],
    catalogue: FaultCatalogue,
    *,
    n_monte_carlo: int,
    severities_per_fault: int,
    seed: int,
    double_faults: bool | Sequence[Sequence[str]] = False,
    onset: float | Sequence[float] = 0.0,
    operating_points: Sequence[OperatingPoint] = (OperatingPoint(),),
    sensor_noise: Mapping[str, float] | None = None,
    include_nominal: bool = True,
    nominal_monte_carlo: int | None = None,
) -> Campaign:
    """Build the scenarios of a simulation campaign.

    For every operating point, in this order: ``n_monte_carlo`` nominal scenarios; then
    for every fault (by name), severity level, onset and Monte Carlo replicate, one
    single-fault scenario; then the double faults, both faults at the same severity
    level (the ``k``-th level of each range) and the same onset.  Severity levels are
    ``severities_per_fault`` evenly spaced values from ``lo`` to ``hi`` inclusive (the
    midpoint when there is one).

    Parameters
    ----------
    parameters : mapping of str to Parameter
        The model's parameters (``BondGraph.parameters``); those with a tolerance are
        drawn uniformly in ``nominal * (1 + U(-tol, tol))`` for every scenario.
    sensors : iterable of str
        The model's sensor names (``BondGraph.sensors`` will do).
    catalogue : FaultCatalogue
        The faults; checked against ``parameters`` and ``sensors``.
    n_monte_carlo : int
        Monte Carlo replicates per (fault, severity, onset, operating point), and nominal
        scenarios per operating point.
    severities_per_fault : int
        Severity levels per fault.
    seed : int
        The campaign seed (>= 0); see the module docstring for how scenario seeds derive.
    double_faults : bool or sequence of pairs of str
        False: none; True: every pair of faults on different components; or the pairs.
    onset : float or sequence of float
        Fault onset time(s) in seconds of model time, >= 0.
    operating_points : sequence of OperatingPoint
        Operating points, names unique.
    sensor_noise : mapping of str to float or None
        Measurement noise standard deviation per sensor (0 for sensors not named).
    include_nominal : bool
        Whether to include the nominal (fault-free) scenarios.
    nominal_monte_carlo : int or None
        Nominal scenarios per operating point (default ``n_monte_carlo``).  A network
        learns its false-alarm rates from the nominal rows, so a campaign usually wants
        more of them than of any single fault cell.

    Returns
    -------
    Campaign
        Scenarios with ids ``0 .. n-1`` and the spec.

    Raises
    ------
    CatalogueError
        If the catalogue names an unknown parameter or sensor.
    CampaignError
        If an option is out of range, or a parameter's tolerance is not in [0, 1).

    Examples
    --------
    >>> from bg_core.types import Parameter
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("rb", "rotor", "multiplicative", (0.25, 0.75), 1.0,
    ...                                 parameter="Rr"),))
    >>> c = build_campaign({"Rr": Parameter("Rr", 0.2, tolerance=0.05)}, ["w"], cat,
    ...                    n_monte_carlo=1, severities_per_fault=3, seed=7)
    >>> [(s.fault, s.severity) for s in c.scenarios]
    [(None, None), ('rb', 0.25), ('rb', 0.5), ('rb', 0.75)]
    """
    sensor_names = sorted(sensors)
    validate_catalogue(catalogue, parameters, sensor_names)
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise CampaignError(f"build_campaign: seed must be an integer >= 0, found {seed!r}")
    onsets = [onset] if not isinstance(onset, Sequence) else list(onset)
    if not onsets:
        raise CampaignError("build_campaign: onset must hold at least one time, found []")
    ops = list(operating_points)
    if not ops or not all(isinstance(op, OperatingPoint) for op in ops):
        raise CampaignError(
            f"build_campaign: operating_points must be a non-empty sequence of "
            f"OperatingPoint, found {operating_points!r}"
        )
    if len({op.name for op in ops}) != len(ops):
        raise CampaignError(
            f"build_campaign: operating point names must be unique, found {[op.name for op in ops]}"
        )
    noise = dict.fromkeys(sensor_names, 0.0)
    for name, std in (sensor_noise or {}).items():
        if name not in noise:
            raise CampaignError(f"build_campaign: sensor_noise names unknown sensor {name!r}")
        noise[name] = _finite(std, f"sensor_noise[{name!r}]", minimum=0.0)
    params: dict[str, dict[str, Any]] = {}
    for name in sorted(parameters):
        p = parameters[name]
        tol = p.tolerance
        if tol is not None and not (
            isinstance(tol, int | float) and math.isfinite(tol) and 0.0 <= tol < 1.0
        ):
            raise CampaignError(
                f"build_campaign: parameter {name!r}: tolerance must be in [0, 1), found {tol!r}"
            )
        params[name] = {
            "value": _finite(p.value, f"parameter {name!r} value"),
            "tolerance": None if tol is None else float(tol),
            "unit": p.unit,
            "component": p.component,
        }
    spec = {
        "format": SPEC_FORMAT,
        "format_version": SPEC_VERSION,
        "seed": int(seed),
        "n_monte_carlo": _positive_int(n_monte_carlo, "n_monte_carlo"),
        "severities_per_fault": _positive_int(severities_per_fault, "severities_per_fault"),
        "include_nominal": bool(include_nominal),
        "nominal_monte_carlo": _positive_int(
            n_monte_carlo if nominal_monte_carlo is None else nominal_monte_carlo,
            "nominal_monte_carlo"),
        "double_faults": _double_pairs(catalogue, double_faults),
        "onsets": [_finite(t, "onset", minimum=0.0) for t in onsets],
        "operating_points": [
            {"name": op.name, "load_factor": float(op.load_factor), "profile": op.profile}
            for op in ops
        ],
        "tolerance_draw": "uniform",
        "sensor_noise": noise,
        "parameters": params,
        "sensors": sensor_names,
        "catalogue": catalogue_to_dict(catalogue),
    }
    return campaign_from_spec(spec)


def _scenario_streams(
    seed: int, index: int, nominal: np.ndarray, tolerance: np.ndarray
) -> tuple[np.ndarray, int]:
    """Draws ``nominal * (1 + U(-1, 1) * tol)`` from stream (index, 0); seed from (index, 1)."""
    draws_ss = np.random.SeedSequence(seed, spawn_key=(index, 0))
    sim_ss = np.random.SeedSequence(seed, spawn_key=(index, 1))
    u = np.random.default_rng(draws_ss).uniform(-1.0, 1.0, size=len(nominal))
    sim_seed = int(sim_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
    return nominal * (1.0 + u * tolerance), sim_seed


def campaign_from_spec(spec: Mapping[str, Any]) -> Campaign:
    """Rebuild a campaign from its spec (as stored in ``campaign.json``).

    Parameters
    ----------
    spec : mapping
        A spec produced by :func:`build_campaign` (``Campaign.spec``, or its JSON parsed).

    Returns
    -------
    Campaign
        The same scenarios as the campaign the spec came from.

    Raises
    ------
    CampaignError
        If the spec is not a campaign spec of a known format version.

    Examples
    --------
    >>> from bg_core.types import Parameter
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("rb", "rotor", "additive", (0.1, 0.5), 1.0,
    ...                                 parameter="Rr"),))
    >>> c = build_campaign({"Rr": Parameter("Rr", 0.2, tolerance=0.05)}, [], cat,
    ...                    n_monte_carlo=2, severities_per_fault=2, seed=3)
    >>> import json
    >>> campaign_from_spec(json.loads(c.spec_json())) == c
    True
    """
    if spec.get("format") != SPEC_FORMAT or spec.get("format_version") != SPEC_VERSION:
        raise CampaignError(
            f"campaign spec: expected format {SPEC_FORMAT!r} version {SPEC_VERSION}, found "
            f"{spec.get('format')!r} version {spec.get('format_version')!r}"
        )
    try:
        catalogue = catalogue_from_dict(thaw(spec["catalogue"]), source="campaign spec")
        seed = int(spec["seed"])
        n_mc = int(spec["n_monte_carlo"])
        n_sev = int(spec["severities_per_fault"])
        params = spec["parameters"]
        onsets = [float(t) for t in spec["onsets"]]
        ops = [
            OperatingPoint(o["name"], float(o["load_factor"]), o["profile"])
            for o in spec["operating_points"]
        ]
        pairs = [tuple(p) for p in spec["double_faults"]]
        noise = FrozenMapping(sorted((k, float(v)) for k, v in spec["sensor_noise"].items()))
        include_nominal = bool(spec["include_nominal"])
        n_nominal = int(spec.get("nominal_monte_carlo", n_mc))
    except (KeyError, TypeError, ValueError) as err:
        raise CampaignError(f"campaign spec: malformed or missing entry ({err!r})") from err
    drawn = tuple(n for n in sorted(params) if params[n]["tolerance"])
    nominal = np.array([float(params[n]["value"]) for n in drawn], dtype=np.float64)
    tolerance = np.array([float(params[n]["tolerance"]) for n in drawn], dtype=np.float64)

    def injections(names: Sequence[str], level: int, t0: float) -> tuple[FaultInjection, ...]:
        out = []
        for name in names:
            f = catalogue.fault(name)
            out.append(
                FaultInjection(
                    fault=f.name,
                    component=f.component,
                    kind=f.kind,
                    severity=_severity_levels(*f.severity, n_sev)[level],
                    onset=t0,
                    parameter=f.parameter,
                    sensor=f.sensor,
                )
            )
        return tuple(out)

    cells: list[tuple[tuple[FaultInjection, ...], OperatingPoint, int]] = []
    for op in ops:
        if include_nominal:
            cells.append(((), op, n_nominal))
        fault_sets = [(f.name,) for f in catalogue.faults] + pairs
        for names in fault_sets:
            for level in range(n_sev):
                for t0 in onsets:
                    cells.append((injections(names, level, t0), op, n_mc))
    scenarios: list[FaultScenario] = []
    for faults, op, replicates in cells:
        for k in range(replicates):
            i = len(scenarios)
            values, sim_seed = _scenario_streams(seed, i, nominal, tolerance)
            scenarios.append(
                FaultScenario(
                    id=i,
                    faults=faults,
                    overrides=ParameterDraws(drawn, values),
                    sensor_noise=noise,
                    operating_point=op,
                    monte_carlo=k,
                    seed=sim_seed,
                )
            )
    full_spec = dict(thaw(spec))
    full_spec["n_scenarios"] = len(scenarios)
    return Campaign(scenarios=tuple(scenarios), spec=freeze(full_spec))
