"""Simulation campaigns: fault scenarios x severities x Monte Carlo, run locally or on Dask.

:func:`build_campaign` turns a model's parameters and sensors and a fault catalogue into a
:class:`Campaign`, a tuple of :class:`FaultScenario` plus a JSON-able spec from which the
same scenarios can be rebuilt (:func:`campaign_from_spec`).  :func:`run_campaign` evaluates
the scenarios in chunks with a simulator-supplied ``evaluate_chunk`` callable, in local
worker processes or on a Dask cluster, and stores one Parquet part per finished chunk;
:func:`load_campaign_results` reads them back as one tidy DataFrame.

Seeds
-----
One integer seed makes a campaign reproducible.  Scenario ``i`` (its ``id``, its index in
the campaign) owns the stream ``SeedSequence(seed, spawn_key=(i,))``, which is the ``i``-th
child of ``SeedSequence(seed).spawn(...)``.  Its child ``(i, 0)`` draws the Monte Carlo
parameter values, in parameter-name order; its child ``(i, 1)`` gives
``FaultScenario.seed``, a 63-bit integer for the simulator's own randomness (sensor
noise): ``numpy.random.default_rng(scenario.seed)``.  A scenario's draws therefore depend
on the campaign seed and its index only, never on chunking, workers or the machine.

On disk
-------
::

    out_dir/
      campaign.json        {"format", "format_version", "spec", "evaluator", "spec_sha256"}
      part-00000.parquet   one finished chunk, one row per scenario: LABEL_COLUMNS,
      part-00001.parquet   status, message, then the evaluator's columns
      ...
      .campaign.lock       while a run is in progress (process id and host)

Every file is written to a hidden temporary name in ``out_dir`` and renamed into place
(``os.replace``) once complete, so a killed campaign never holds half a chunk; stale
temporary files are removed by the next run.  A run in a directory that already holds the
same spec skips the scenarios already stored (resume) and numbers new parts after the
existing ones.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import functools
import hashlib
import itertools
import json
import logging
import math
import multiprocessing
import os
import pickle
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pyarrow as pa
from tqdm import tqdm

from prognosis._campaign_store import (
    SPEC_FORMAT,
    SPEC_VERSION,
    _Lock,
    _part_files,
    _part_number,
    _prepare_directory,
    _read_parts,
    _read_spec_file,
    _write_part,
)
from prognosis.catalogue import (
    FaultCatalogue,
    catalogue_from_dict,
    catalogue_to_dict,
    validate_catalogue,
)
from prognosis.exceptions import CampaignError

if TYPE_CHECKING:
    from distributed import Client

    from bg_core.types import Parameter

__all__ = [
    "STATUS_OK",
    "STATUS_FAILED",
    "LABEL_COLUMNS",
    "PRELOAD_ENV",
    "warm_up_workers",
    "OperatingPoint",
    "FaultInjection",
    "FaultScenario",
    "Campaign",
    "CampaignResult",
    "build_campaign",
    "campaign_from_spec",
    "load_campaign",
    "scenarios_frame",
    "run_campaign",
    "load_campaign_results",
]

logger = logging.getLogger(__name__)

STATUS_OK = "ok"
STATUS_FAILED = "failed"

#: Scenario label columns written in front of the evaluator's columns in every part.
LABEL_COLUMNS: tuple[str, ...] = (
    "scenario_id",
    "fault",
    "component",
    "kind",
    "target",
    "severity",
    "onset",
    "partner_fault",
    "partner_component",
    "partner_kind",
    "partner_target",
    "partner_severity",
    "operating_point",
    "load_factor",
    "profile",
    "monte_carlo",
    "seed",
)
_RESERVED = frozenset(LABEL_COLUMNS) - {"scenario_id"}
_LABEL_TYPES = {
    **dict.fromkeys(LABEL_COLUMNS, pa.string()),
    **dict.fromkeys(("scenario_id", "monte_carlo", "seed"), pa.int64()),
    **dict.fromkeys(("severity", "onset", "partner_severity", "load_factor"), pa.float64()),
}


# --------------------------------------------------------------------------- values


class _FrozenMapping(Mapping[str, Any]):
    """A read-only, hashable mapping (values must be hashable)."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | Iterable[tuple[str, Any]] = ()) -> None:
        self._data = dict(data)

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(frozenset(self._data.items()))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return self._data == dict(other.items())
        return NotImplemented

    def __repr__(self) -> str:
        return repr(self._data)

    def __reduce__(self) -> tuple[type, tuple[dict[str, Any]]]:
        return (type(self), (self._data,))


@functools.lru_cache(maxsize=16)
def _positions(names: tuple[str, ...]) -> dict[str, int]:
    return {n: i for i, n in enumerate(names)}


class _ParameterDraws(Mapping[str, float]):
    """Monte Carlo parameter values: a name tuple shared by every scenario and a read-only
    float array per scenario (a dict of floats per scenario is ten times larger)."""

    __slots__ = ("_names", "_values")

    def __init__(self, names: tuple[str, ...], values: np.ndarray) -> None:
        self._names = names
        self._values = np.array(values, dtype=np.float64)
        self._values.flags.writeable = False
        if self._values.shape != (len(names),):
            raise CampaignError(
                f"parameter draws: {len(names)} names but values of shape {self._values.shape}"
            )

    def __getitem__(self, key: str) -> float:
        return float(self._values[_positions(self._names)[key]])

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __hash__(self) -> int:  # consistent with _FrozenMapping: equal mappings, equal hashes
        return hash(frozenset(self.items()))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, _ParameterDraws) and other._names == self._names:
            return bool(np.array_equal(self._values, other._values))
        if isinstance(other, Mapping):
            return dict(self.items()) == dict(other.items())
        return NotImplemented

    def __repr__(self) -> str:
        return repr(dict(self.items()))

    def __reduce__(self) -> tuple[type, tuple[tuple[str, ...], np.ndarray]]:
        return (type(self), (self._names, self._values))


def _freeze(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return _FrozenMapping((k, _freeze(v)) for k, v in obj.items())
    if isinstance(obj, list | tuple):
        return tuple(_freeze(v) for v in obj)
    return obj


def _thaw(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [_thaw(v) for v in obj]
    return obj


def _canonical_json(obj: Any) -> str:
    return json.dumps(_thaw(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True, slots=True)
class OperatingPoint:
    """The operating condition of a scenario.

    Parameters
    ----------
    name : str
        Label of the operating point.
    load_factor : float
        Load relative to the rated load (1.0 = rated).
    profile : str
        Name of the speed or set-point profile the simulator applies.

    Raises
    ------
    CampaignError
        If ``name`` or ``profile`` is empty or ``load_factor`` is not finite.

    Examples
    --------
    >>> OperatingPoint("half_load", 0.5, "ramp_to_80kmh").load_factor
    0.5
    """

    name: str = "nominal"
    load_factor: float = 1.0
    profile: str = "nominal"

    def __post_init__(self) -> None:
        for key in ("name", "profile"):
            if not isinstance(getattr(self, key), str) or not getattr(self, key):
                raise CampaignError(
                    f"operating point: {key} must be a non-empty string, found "
                    f"{getattr(self, key)!r}"
                )
        lf = self.load_factor
        if not isinstance(lf, int | float) or isinstance(lf, bool) or not math.isfinite(lf):
            raise CampaignError(
                f"operating point {self.name!r}: load_factor must be a finite number, found {lf!r}"
            )


@dataclass(frozen=True, slots=True)
class FaultInjection:
    """One fault injected into a scenario, at one severity, from an onset time.

    Parameters
    ----------
    fault : str
        Fault name in the catalogue.
    component : str
        Component (health node) of the fault.
    kind : str
        Fault kind (see :mod:`prognosis.catalogue`).
    severity : float
        Severity; a relative rate per second for an incipient ``drift``.
    onset : float
        Onset time in seconds of model time.
    parameter : str or None
        The faulty parameter, for a parameter fault.
    sensor : str or None
        The faulty sensor, for a sensor fault.

    Examples
    --------
    >>> f = FaultInjection("stator_winding", "stator", "multiplicative", 0.5, 1.0,
    ...                    parameter="motor.Rs")
    >>> f.apply(1.5, 0.5), f.apply(1.5, 2.0)
    (1.5, 2.25)
    """

    fault: str
    component: str
    kind: str
    severity: float
    onset: float
    parameter: str | None = None
    sensor: str | None = None

    @property
    def target(self) -> str:
        """The parameter or sensor name the fault acts on."""
        return self.parameter if self.parameter is not None else str(self.sensor)

    def apply(self, value: Any, t: Any) -> Any:
        """Value of the faulty parameter, or the faulty reading, at time ``t``.

        Before the onset the value is unchanged.  After it: multiplicative
        ``v * (1 + s)``, additive ``v + s``, parameter drift ``v * (1 + s * (t - t0))``,
        sensor bias ``v + s``, gain ``v * (1 + s)``, sensor drift ``v + s * (t - t0)``.

        Parameters
        ----------
        value : float or numpy.ndarray
            The nominal parameter value (for a parameter fault; use the scenario's
            Monte Carlo override where there is one) or the true sensor reading.
        t : float or numpy.ndarray
            Time in seconds of model time; broadcasts against ``value``.

        Returns
        -------
        float or numpy.ndarray
            The faulty value.

        Raises
        ------
        CampaignError
            If the kind is unknown.

        Examples
        --------
        >>> import numpy as np
        >>> f = FaultInjection("enc_drift", "sensor_w", "drift", 0.5, 1.0, sensor="w")
        >>> f.apply(10.0, np.array([0.0, 1.0, 3.0]))
        array([10., 10., 11.])
        """
        s, t0 = self.severity, self.onset
        is_sensor = self.sensor is not None
        if self.kind in ("multiplicative", "gain"):
            faulty = value * (1.0 + s)
        elif self.kind in ("additive", "bias"):
            faulty = value + s
        elif self.kind == "drift":
            faulty = value + s * (t - t0) if is_sensor else value * (1.0 + s * (t - t0))
        else:
            raise CampaignError(f"fault {self.fault!r}: unknown kind {self.kind!r}")
        if np.ndim(t) == 0 and np.ndim(value) == 0:
            return faulty if t >= t0 else value
        return np.where(np.asarray(t) >= t0, faulty, value)


@dataclass(frozen=True, slots=True)
class FaultScenario:
    """One simulation to run: faults, Monte Carlo parameter draws, noise, operating point.

    Parameters
    ----------
    id : int
        Scenario index in its campaign (``scenario_id`` in results).
    faults : tuple of FaultInjection
        Empty for a nominal scenario, one for a single fault, two for a double fault.
    overrides : mapping of str to float
        Monte Carlo draws: each model parameter with a tolerance, set to
        ``nominal * (1 + U(-tol, tol))`` (uniform).  Parameters not listed keep their
        nominal value.  A parameter fault acts on top of the drawn value.
    sensor_noise : mapping of str to float
        Standard deviation of the additive white measurement noise per sensor (sensor
        units), drawn by the simulator from ``seed``.
    operating_point : OperatingPoint
        Load factor and profile.
    monte_carlo : int
        Monte Carlo replicate index within its (fault, severity, onset, operating point) cell.
    seed : int
        Seed of the simulator's own randomness (63 bits).

    Examples
    --------
    >>> s = FaultScenario(0, (), {}, {}, OperatingPoint(), 0, 1234)
    >>> s.fault is None, s.partner is None
    (True, True)
    """

    id: int
    faults: tuple[FaultInjection, ...]
    overrides: Mapping[str, float]
    sensor_noise: Mapping[str, float]
    operating_point: OperatingPoint
    monte_carlo: int
    seed: int

    def __post_init__(self) -> None:
        # Keep the value object hashable whatever mapping the caller passed.
        if not isinstance(self.overrides, _FrozenMapping | _ParameterDraws):
            object.__setattr__(self, "overrides", _FrozenMapping(self.overrides))
        if not isinstance(self.sensor_noise, _FrozenMapping):
            object.__setattr__(self, "sensor_noise", _FrozenMapping(self.sensor_noise))

    @property
    def fault(self) -> str | None:
        """Name of the (first) injected fault, None for a nominal scenario."""
        return self.faults[0].fault if self.faults else None

    @property
    def component(self) -> str | None:
        """Component of the (first) injected fault, None for a nominal scenario."""
        return self.faults[0].component if self.faults else None

    @property
    def kind(self) -> str | None:
        """Kind of the (first) injected fault, None for a nominal scenario."""
        return self.faults[0].kind if self.faults else None

    @property
    def severity(self) -> float | None:
        """Severity of the (first) injected fault, None for a nominal scenario."""
        return self.faults[0].severity if self.faults else None

    @property
    def onset(self) -> float | None:
        """Onset time of the (first) injected fault, None for a nominal scenario."""
        return self.faults[0].onset if self.faults else None

    @property
    def partner(self) -> FaultInjection | None:
        """The second fault of a double-fault scenario, else None."""
        return self.faults[1] if len(self.faults) > 1 else None


@dataclass(frozen=True, slots=True)
class Campaign:
    """A reproducible set of scenarios and the spec they were built from.

    Parameters
    ----------
    scenarios : tuple of FaultScenario
        The scenarios, ``scenarios[i].id == i``.
    spec : mapping
        Read-only, JSON-able spec: seed, options, parameters, sensors, catalogue.
        :func:`campaign_from_spec` rebuilds the same scenarios from it.

    Examples
    --------
    >>> from bg_core.types import Parameter
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("rb", "rotor", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Rr"),))
    >>> c = build_campaign({"Rr": Parameter("Rr", 0.2, tolerance=0.05)}, ["w"], cat,
    ...                    n_monte_carlo=2, severities_per_fault=2, seed=1)
    >>> len(c.scenarios), json.loads(c.spec_json())["seed"]
    (6, 1)
    """

    scenarios: tuple[FaultScenario, ...]
    spec: Mapping[str, Any]

    def spec_json(self, *, indent: int | None = None) -> str:
        """Return the spec as JSON text, keys sorted.

        Parameters
        ----------
        indent : int or None
            JSON indentation; None for the compact canonical form.

        Returns
        -------
        str
            The JSON text.

        Raises
        ------
        None

        Examples
        --------
        >>> Campaign((), {"seed": 3}).spec_json()
        '{"seed":3}'
        """
        if indent is None:
            return _canonical_json(self.spec)
        return json.dumps(_thaw(self.spec), sort_keys=True, indent=indent, allow_nan=False)


@dataclass(frozen=True, slots=True, eq=False)
class CampaignResult:
    """What a campaign directory holds: its spec and one row per evaluated scenario.

    Equality is identity (it holds a DataFrame); compare ``frame`` with pandas.

    Parameters
    ----------
    out_dir : pathlib.Path
        The campaign directory.
    spec : mapping
        The campaign spec (as in :attr:`Campaign.spec`).
    evaluator : mapping
        The evaluator description given to :func:`run_campaign` (empty if none).
    frame : pandas.DataFrame
        Tidy results sorted by ``scenario_id``: :data:`LABEL_COLUMNS`, ``status``,
        ``message``, then the evaluator's columns (missing where a whole chunk failed;
        boolean columns use pandas' nullable ``boolean`` dtype).
    n_scenarios : int
        Scenarios in the campaign.
    n_ok : int
        Rows with status ``"ok"``.
    n_failed : int
        Rows with any other status.
    missing : tuple of int
        Scenario ids not evaluated yet (empty when the campaign is complete).

    Examples
    --------
    >>> r = CampaignResult(Path("."), {}, {}, pd.DataFrame(), 2, 1, 1, ())
    >>> r.complete
    True
    """

    out_dir: Path
    spec: Mapping[str, Any]
    evaluator: Mapping[str, Any]
    frame: pd.DataFrame
    n_scenarios: int
    n_ok: int
    n_failed: int
    missing: tuple[int, ...]

    @property
    def complete(self) -> bool:
        """True when every scenario of the campaign has a stored row."""
        return not self.missing


# --------------------------------------------------------------------------- building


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
    >>> campaign_from_spec(json.loads(c.spec_json())) == c
    True
    """
    if spec.get("format") != SPEC_FORMAT or spec.get("format_version") != SPEC_VERSION:
        raise CampaignError(
            f"campaign spec: expected format {SPEC_FORMAT!r} version {SPEC_VERSION}, found "
            f"{spec.get('format')!r} version {spec.get('format_version')!r}"
        )
    try:
        catalogue = catalogue_from_dict(_thaw(spec["catalogue"]), source="campaign spec")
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
        noise = _FrozenMapping(sorted((k, float(v)) for k, v in spec["sensor_noise"].items()))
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
                    overrides=_ParameterDraws(drawn, values),
                    sensor_noise=noise,
                    operating_point=op,
                    monte_carlo=k,
                    seed=sim_seed,
                )
            )
    full_spec = dict(_thaw(spec))
    full_spec["n_scenarios"] = len(scenarios)
    return Campaign(scenarios=tuple(scenarios), spec=_freeze(full_spec))


def scenarios_frame(scenarios: Iterable[FaultScenario]) -> pd.DataFrame:
    """Tabulate scenario labels, one row per scenario.

    Parameters
    ----------
    scenarios : iterable of FaultScenario
        The scenarios (for example ``campaign.scenarios``).

    Returns
    -------
    pandas.DataFrame
        The :data:`LABEL_COLUMNS`, in scenario order, with the dtypes of the same
        columns in :attr:`CampaignResult.frame`; fault columns are missing for nominal
        scenarios, partner columns for single faults.

    Raises
    ------
    None

    Examples
    --------
    >>> s = FaultScenario(4, (), {}, {}, OperatingPoint(), 0, 99)
    >>> frame = scenarios_frame([s])
    >>> int(frame.loc[0, "seed"]), bool(pd.isna(frame.loc[0, "fault"])), frame.loc[0, "profile"]
    (99, True, 'nominal')
    """
    return _label_table(list(scenarios)).to_pandas()


def _label_table(scenarios: Sequence[FaultScenario]) -> pa.Table:
    none = FaultInjection("", "", "", math.nan, math.nan)
    firsts = [s.faults[0] if s.faults else none for s in scenarios]
    seconds = [s.faults[1] if len(s.faults) > 1 else none for s in scenarios]

    def text(values: Iterable[str | None]) -> list[str | None]:
        return [v or None for v in values]

    columns = {
        "scenario_id": [s.id for s in scenarios],
        "fault": text(f.fault for f in firsts),
        "component": text(f.component for f in firsts),
        "kind": text(f.kind for f in firsts),
        "target": text(f.parameter or f.sensor for f in firsts),
        "severity": [f.severity for f in firsts],
        "onset": [f.onset for f in firsts],
        "partner_fault": text(f.fault for f in seconds),
        "partner_component": text(f.component for f in seconds),
        "partner_kind": text(f.kind for f in seconds),
        "partner_target": text(f.parameter or f.sensor for f in seconds),
        "partner_severity": [f.severity for f in seconds],
        "operating_point": [s.operating_point.name for s in scenarios],
        "load_factor": [float(s.operating_point.load_factor) for s in scenarios],
        "profile": [s.operating_point.profile for s in scenarios],
        "monte_carlo": [s.monte_carlo for s in scenarios],
        "seed": [s.seed for s in scenarios],
    }
    return pa.table(
        [pa.array(columns[name], type=_LABEL_TYPES[name]) for name in LABEL_COLUMNS],
        names=list(LABEL_COLUMNS),
    )


# --------------------------------------------------------------------------- evaluation


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _with_status(
    labels: pa.Table, status: Sequence[str] | str, message: Sequence[str] | str
) -> pa.Table:
    n = labels.num_rows
    status = [status] * n if isinstance(status, str) else list(status)
    message = [_one_line(message)] * n if isinstance(message, str) else list(message)
    labels = labels.append_column("status", pa.array(status, type=pa.string()))
    return labels.append_column("message", pa.array(message, type=pa.string()))


def _failed_table(scenarios: Sequence[FaultScenario], message: str) -> pa.Table:
    return _with_status(_label_table(scenarios), STATUS_FAILED, message)


def _check_output(out: Any, scenarios: Sequence[FaultScenario]) -> str | None:
    if not isinstance(out, pd.DataFrame):
        return f"evaluate_chunk returned {type(out).__name__}, expected a pandas DataFrame"
    if "scenario_id" not in out.columns:
        return "evaluate_chunk returned no 'scenario_id' column"
    clash = sorted(_RESERVED.intersection(out.columns))
    if clash:
        return f"evaluate_chunk returned column {clash[0]!r}, which is a scenario label column"
    if out.columns.duplicated().any():
        return (
            f"evaluate_chunk returned duplicate column {out.columns[out.columns.duplicated()][0]!r}"
        )
    expected = [s.id for s in scenarios]
    got = list(out["scenario_id"])
    if len(got) != len(set(got)):
        dup = next(i for i, k in collections.Counter(got).items() if k > 1)
        return f"evaluate_chunk returned scenario_id {dup!r} more than once"
    missing = sorted(set(expected) - set(got))
    if missing:
        return (
            f"evaluate_chunk returned {len(got)} rows for {len(expected)} scenarios "
            f"(scenario_id {missing[0]} missing)"
        )
    extra = sorted(set(got) - set(expected), key=repr)
    if extra:
        return f"evaluate_chunk returned scenario_id {extra[0]!r}, which is not in the chunk"
    return None


def _run_chunk(
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    scenarios: Sequence[FaultScenario],
) -> pa.Table:
    """Evaluate one chunk where it runs (worker or caller) into the rows of its part.

    Never raises an Exception: a failure becomes rows with status "failed".
    """
    chunk = list(scenarios)
    try:
        out = evaluate_chunk(chunk)
    except (Exception, SystemExit) as err:  # the campaign goes on; the chunk is recorded
        return _failed_table(chunk, f"{type(err).__name__}: {err}")
    problem = _check_output(out, chunk)
    if problem is not None:
        return _failed_table(chunk, problem)
    out = out.set_index("scenario_id").loc[[s.id for s in chunk]].reset_index(drop=True)
    status: list[str] | str = STATUS_OK
    message: list[str] | str = ""
    if "status" in out.columns:
        status = [STATUS_FAILED if pd.isna(v) else str(v) for v in out.pop("status")]
    if "message" in out.columns:
        message = ["" if pd.isna(v) else str(v) for v in out.pop("message")]
    try:
        results = pa.Table.from_pandas(out, preserve_index=False)
    except (pa.ArrowException, ValueError, TypeError) as err:
        return _failed_table(chunk, f"results cannot be stored as Parquet: {err}")
    table = _with_status(_label_table(chunk), status, message)
    for name in results.column_names:
        table = table.append_column(name, results.column(name))
    return table


# --------------------------------------------------------------------------- execution


class _LostChunk(CampaignError):
    """The infrastructure lost a chunk (a worker died); the run stops after storing the rest."""


#: Environment variable through which a forkserver learns the models to set up before it
#: forks workers (read by :mod:`prognosis._preload`).
PRELOAD_ENV = "BG_PROGNOSIS_PRELOAD"


def _start_method(mp_context: str, preload: Sequence[str]) -> Any:
    """The multiprocessing context of local workers, warmed up when the evaluator can be.

    With ``"auto"``: the forkserver where the platform has one, else spawn.  A forkserver
    imports :mod:`prognosis._preload` once, which sets up the evaluator's models (sympy
    derivation, residual compilation, kernel) in the server; every worker then forks
    from it with the setup done instead of repeating it (about 3 s per worker for the
    EMU drive).  The server lives as long as this process and serves later campaigns
    too; a model it did not preload is set up by each worker as before.
    """
    methods = multiprocessing.get_all_start_methods()
    method = mp_context
    if mp_context == "auto":
        method = "forkserver" if "forkserver" in methods else "spawn"
    ctx = multiprocessing.get_context(method)
    if method == "forkserver" and preload:
        known = [p for p in os.environ.get(PRELOAD_ENV, "").split(os.pathsep) if p]
        os.environ[PRELOAD_ENV] = os.pathsep.join([*known, *(p for p in preload
                                                             if p not in known)])
        ctx.set_forkserver_preload(["prognosis._preload"])
    return ctx


def warm_up_workers(models: Sequence[str], *, mp_context: str = "auto") -> bool:
    """Start the workers' forkserver now and let it set the models up in the background.

    :func:`run_campaign` does this on its first local run anyway; calling it early (before
    a long single-core step such as a calibration) lets the server's setup run on another
    core in the meantime.

    Parameters
    ----------
    models : sequence of str
        Model file paths to set up in the server (:mod:`prognosis._preload`).
    mp_context : {"auto", "spawn", "forkserver"}
        As in :func:`run_campaign`; nothing happens with ``"spawn"``.

    Returns
    -------
    bool
        True if a forkserver is running (or was started) with the models to preload.

    Examples
    --------
    >>> warm_up_workers([], mp_context="spawn")
    False
    """
    ctx = _start_method(mp_context, tuple(models))
    if ctx.get_start_method() != "forkserver" or not models:
        return False
    from multiprocessing import forkserver

    forkserver.ensure_running()
    return True


class _LocalBackend:
    def __init__(self, workers: int, mp_context: str, preload: Sequence[str] = ()) -> None:
        self.pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=_start_method(mp_context, preload)
        )
        self.slots = 2 * workers

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self.pool.submit(fn, *args)

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        done, _ = cf.wait(futures, return_when=cf.ALL_COMPLETED if every else cf.FIRST_COMPLETED)
        return set(done)

    def result(self, future: Any) -> pa.Table | str:
        try:
            return future.result()  # type: ignore[no-any-return]
        except cf.process.BrokenProcessPool as err:
            raise _LostChunk(
                f"a local worker process died ({_one_line(str(err))}; is the module of "
                f"evaluate_chunk importable, does it crash?); finished chunks are stored, "
                f"run the campaign again to resume"
            ) from err
        except Exception as err:
            raise _LostChunk(
                f"a local worker failed ({type(err).__name__}: {_one_line(str(err))}); "
                f"finished chunks are stored, run the campaign again to resume"
            ) from err

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _DaskBackend:
    def __init__(self, scheduler: Any) -> None:
        try:
            import distributed
        except ImportError as err:  # pragma: no cover - dask is a test dependency
            raise ImportError(
                "run_campaign(scheduler=...) needs dask.distributed: "
                "pip install 'bg-prognosis[dask]'"
            ) from err
        self.distributed = distributed
        if isinstance(scheduler, str):
            try:
                self.client = distributed.Client(scheduler, set_as_default=False)
            except (OSError, TimeoutError) as err:
                raise CampaignError(
                    f"run_campaign: cannot connect to the Dask scheduler {scheduler!r} "
                    f"({_one_line(str(err))})"
                ) from err
            self.owned = True
        elif isinstance(scheduler, distributed.Client):
            self.client, self.owned = scheduler, False
        else:
            raise CampaignError(
                f"run_campaign: scheduler must be an address 'tcp://host:port' or a "
                f"distributed.Client, found {scheduler!r}"
            )
        self.slots = 2 * max(1, len(self.client.scheduler_info().get("workers", {})))

        # distributed.wait() needs a default client; as_completed takes the client's loop.
        self.finished = distributed.as_completed(loop=self.client.loop)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        future = self.client.submit(fn, *args, pure=False, key=f"campaign-chunk-{uuid.uuid4().hex}")
        self.finished.add(future)
        return future

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        done = {next(self.finished)}
        done.update(self.finished.next_batch(block=False))
        while every and not self.finished.is_empty():
            done.add(next(self.finished))
        return done

    def result(self, future: Any) -> pa.Table | str:
        try:
            return future.result()  # type: ignore[no-any-return]
        except self.distributed.KilledWorker as err:
            return f"the chunk killed every Dask worker that ran it ({_one_line(str(err))})"
        except Exception as err:
            raise _LostChunk(
                f"a Dask task failed ({type(err).__name__}: {_one_line(str(err))}; is the "
                f"module of evaluate_chunk importable on the workers?); finished chunks are "
                f"stored, run the campaign again to resume"
            ) from err

    def close(self) -> None:
        if self.owned:
            self.client.close()


class _SerialBackend:
    slots = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        fut: cf.Future[Any] = cf.Future()
        fut.set_result(fn(*args))
        return fut

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        return set(futures)

    def result(self, future: Any) -> pa.Table | str:
        return future.result()  # type: ignore[no-any-return]

    def close(self) -> None:
        pass


def run_campaign(
    campaign: Campaign,
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    out_dir: str | PathLike[str],
    *,
    chunk_size: int = 64,
    workers: int | None = None,
    scheduler: str | Client | None = None,
    progress: bool = True,
    overwrite: bool = False,
    evaluator: Mapping[str, Any] | None = None,
    mp_context: str = "auto",
) -> CampaignResult:
    """Evaluate a campaign's scenarios and store one Parquet part per finished chunk.

    The scenarios not yet stored in ``out_dir`` are cut, in id order, into chunks of
    ``chunk_size`` and handed to ``evaluate_chunk``: in ``workers`` local processes, in
    this process (``workers=0``), or on a Dask cluster (``scheduler``).  The caller's
    process writes every part (workers need no access to ``out_dir``).

    A chunk whose ``evaluate_chunk`` raises, or returns a malformed frame, is stored
    with every scenario ``status="failed"`` and the reason in ``message``; the campaign
    goes on.  If a local worker process dies (a crash in compiled code, ``os._exit``),
    the finished chunks are kept and :class:`CampaignError` is raised; running again
    resumes.

    Parameters
    ----------
    campaign : Campaign
        From :func:`build_campaign`.
    evaluate_chunk : callable
        Picklable (a module-level function or an instance of a module-level class with
        ``__call__``), importable by the workers; takes a list of
        :class:`FaultScenario` and returns a DataFrame with one row per scenario: a
        ``scenario_id`` column, optional ``status`` (``"ok"`` or a failure status) and
        ``message`` columns, and any result columns not in :data:`LABEL_COLUMNS`.  It is
        pickled with every chunk: keep it light (compile lazily, cache per process).
    out_dir : str or path-like
        Campaign directory; created if needed.
    chunk_size : int
        Scenarios per chunk (and per part).
    workers : int or None
        Local worker processes; None for one per available core; 0 to evaluate in this
        process.  Must be None when ``scheduler`` is given.
    scheduler : str, distributed.Client or None
        A Dask scheduler address (``"tcp://host:port"``; the client is closed at the
        end) or a connected client (left open).
    progress : bool
        Show a tqdm progress bar (on stderr).
    overwrite : bool
        Replace a different campaign already stored in ``out_dir`` (only the campaign's
        own files are deleted).
    evaluator : mapping or None
        JSON-able description of the simulator settings (version, solver, thresholds),
        stored in ``campaign.json`` and required to match on resume.
    mp_context : {"auto", "spawn", "forkserver"}
        Start method of local workers ("fork" is refused: unsafe with threads).
        ``"auto"`` (default): a forkserver where the platform has one, else spawn.  An
        ``evaluate_chunk`` with a ``preload_models`` attribute (model paths) has them
        set up once in the forkserver, so that workers start warm.

    Returns
    -------
    CampaignResult
        Everything ``out_dir`` holds, as from :func:`load_campaign_results`.

    Raises
    ------
    CampaignError
        On bad options, a different campaign in ``out_dir`` (without ``overwrite``), a
        directory in use by another run or holding foreign files, or a worker process
        that died (after storing the finished chunks).

    Examples
    --------
    >>> import tempfile
    >>> from bg_core.types import Parameter
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("rb", "rotor", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Rr"),))
    >>> c = build_campaign({"Rr": Parameter("Rr", 0.2, tolerance=0.05)}, ["w"], cat,
    ...                    n_monte_carlo=2, severities_per_fault=2, seed=1)
    >>> def evaluate(chunk):
    ...     return pd.DataFrame({"scenario_id": [s.id for s in chunk],
    ...                          "rms": [s.severity or 0.0 for s in chunk]})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     r = run_campaign(c, evaluate, d, chunk_size=4, workers=0, progress=False)
    ...     parts = sorted(p.name for p in Path(d).glob("part-*"))
    >>> r.n_ok, r.n_failed, parts
    (6, 0, ['part-00000.parquet', 'part-00001.parquet'])
    """
    if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise CampaignError(
            f"run_campaign: chunk_size must be a positive integer, found {chunk_size!r}"
        )
    if workers is not None and (
        not isinstance(workers, int) or isinstance(workers, bool) or workers < 0
    ):
        raise CampaignError(
            f"run_campaign: workers must be None or an integer >= 0, found {workers!r}"
        )
    if scheduler is not None and workers is not None:
        raise CampaignError(
            f"run_campaign: give workers ({workers!r}) or scheduler ({scheduler!r}), not both"
        )
    if mp_context not in ("auto", "spawn", "forkserver"):
        raise CampaignError(
            f"run_campaign: mp_context must be 'auto', 'spawn' or 'forkserver', found "
            f"{mp_context!r}"
        )
    if not callable(evaluate_chunk):
        raise CampaignError(
            f"run_campaign: evaluate_chunk must be callable, found {evaluate_chunk!r}"
        )
    if scheduler is None and workers != 0:
        try:
            pickle.dumps(evaluate_chunk)
        except Exception as err:
            raise CampaignError(
                f"run_campaign: evaluate_chunk {evaluate_chunk!r} cannot be pickled for worker "
                f"processes ({_one_line(str(err))}); use a module-level function or class"
            ) from err
    record = {
        "format": SPEC_FORMAT,
        "format_version": SPEC_VERSION,
        "spec": _thaw(campaign.spec),
        "evaluator": _thaw(evaluator or {}),
        "spec_sha256": hashlib.sha256(campaign.spec_json().encode()).hexdigest(),
    }
    try:
        record = json.loads(json.dumps(record, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise CampaignError(f"run_campaign: evaluator must be JSON-able ({err})") from err
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CampaignError(
            f"{out}: cannot create the campaign directory ({err.strerror or err})"
        ) from err
    n = len(campaign.scenarios)
    with _Lock(out):
        _prepare_directory(out, record, overwrite=overwrite)
        _, stored = _read_parts(out, n, columns=["scenario_id"])
        todo = [s for s in campaign.scenarios if s.id not in stored]
        parts = _part_files(out)
        first_part = _part_number(parts[-1]) + 1 if parts else 0
        chunks = [todo[i : i + chunk_size] for i in range(0, len(todo), chunk_size)]
        if stored:
            logger.info("%s: resuming, %d of %d scenarios already stored", out, len(stored), n)
        if chunks:
            _execute(
                chunks,
                first_part,
                evaluate_chunk,
                out,
                n,
                len(stored),
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                mp_context=mp_context,
            )
    return load_campaign_results(out)


def _execute(
    chunks: list[list[FaultScenario]],
    first_part: int,
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    out: Path,
    n_total: int,
    n_done: int,
    *,
    workers: int | None,
    scheduler: Any,
    progress: bool,
    mp_context: str,
) -> None:
    backend: _LocalBackend | _DaskBackend | _SerialBackend
    if scheduler is not None:
        backend = _DaskBackend(scheduler)
    elif workers == 0:
        backend = _SerialBackend()
    else:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        preload = tuple(str(p) for p in getattr(evaluate_chunk, "preload_models", ()) or ())
        backend = _LocalBackend(min(workers or cores or 1, len(chunks)), mp_context, preload)
    bar = tqdm(
        total=n_total,
        initial=n_done,
        unit="scenario",
        desc="campaign",
        disable=not progress,
        dynamic_ncols=True,
    )
    queue = iter(enumerate(chunks, start=first_part))
    pending: dict[Any, tuple[int, list[FaultScenario]]] = {}
    lost: _LostChunk | None = None
    try:
        while True:
            while lost is None and len(pending) < backend.slots:
                item = next(queue, None)
                if item is None:
                    break
                pending[backend.submit(_run_chunk, evaluate_chunk, item[1])] = item
            if not pending:
                break
            # Once a chunk is lost, drain: store every chunk that still finishes.
            done = backend.wait(list(pending), every=lost is not None)
            for fut in sorted(done, key=lambda f: pending[f][0]):
                number, chunk = pending.pop(fut)
                try:
                    table = backend.result(fut)
                except _LostChunk as err:
                    lost = lost or err
                    continue
                if isinstance(table, str):
                    table = _failed_table(chunk, table)
                _write_part(out / f"part-{number:05d}.parquet", table)
                bar.update(len(chunk))
    finally:
        bar.close()
        backend.close()
    if lost is not None:
        raise CampaignError(f"{out}: {lost}") from lost


# --------------------------------------------------------------------------- reading


def load_campaign(out_dir: str | PathLike[str]) -> Campaign:
    """Rebuild the campaign stored in a campaign directory.

    Parameters
    ----------
    out_dir : str or path-like
        A directory written by :func:`run_campaign`.

    Returns
    -------
    Campaign
        The campaign of its ``campaign.json``.

    Raises
    ------
    CampaignError
        If ``campaign.json`` is missing or malformed.

    Examples
    --------
    >>> try:
    ...     load_campaign("no/such/dir")
    ... except CampaignError as err:
    ...     print(err)
    no/such/dir/campaign.json: not found; expected a campaign directory written by run_campaign
    """
    return campaign_from_spec(_read_spec_file(Path(out_dir))["spec"])


def load_campaign_results(out_dir: str | PathLike[str]) -> CampaignResult:
    """Read every finished part of a campaign directory into one tidy DataFrame.

    Temporary files of interrupted writes are ignored.

    Parameters
    ----------
    out_dir : str or path-like
        A directory written by :func:`run_campaign` (complete or not).

    Returns
    -------
    CampaignResult
        Spec, results sorted by ``scenario_id`` (index 0..n-1), counts, missing ids.

    Raises
    ------
    CampaignError
        If ``campaign.json`` is missing or malformed, a part cannot be read, or a
        scenario is stored twice or is not in the campaign.

    Examples
    --------
    >>> try:
    ...     load_campaign_results("no/such/dir")
    ... except CampaignError as err:
    ...     print(err)
    no/such/dir/campaign.json: not found; expected a campaign directory written by run_campaign
    """
    out = Path(out_dir)
    record = _read_spec_file(out)
    spec = record["spec"]
    n = int(spec.get("n_scenarios", 0))
    tables, stored = _read_parts(out, n)
    if tables:
        try:
            table = pa.concat_tables(tables, promote_options="default")
        except pa.ArrowException as err:
            raise CampaignError(f"{out}: parts have incompatible columns ({err})") from err
        # bool -> nullable boolean, so a column's dtype does not depend on failed rows
        frame = table.to_pandas(types_mapper={pa.bool_(): pd.BooleanDtype()}.get)
        frame = frame.sort_values("scenario_id", kind="stable").reset_index(drop=True)
    else:
        frame = _failed_table([], "").to_pandas()
    status = frame["status"].astype(str)
    n_ok = int((status == STATUS_OK).sum())
    return CampaignResult(
        out_dir=out,
        spec=_freeze(spec),
        evaluator=_freeze(record.get("evaluator", {})),
        frame=frame,
        n_scenarios=n,
        n_ok=n_ok,
        n_failed=len(frame) - n_ok,
        missing=tuple(i for i in range(n) if i not in stored),
    )
