"""Campaign values: scenarios, faults, operating points, campaigns, results.

The frozen value objects of :mod:`prognosis.campaign` (re-exported there) and the
read-only mappings they hold (:class:`FrozenMapping`, :class:`ParameterDraws`,
:func:`freeze`, :func:`thaw`).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from prognosis.exceptions import CampaignError

__all__ = [
    "FrozenMapping",
    "ParameterDraws",
    "freeze",
    "thaw",
    "canonical_json",
    "OperatingPoint",
    "FaultInjection",
    "FaultScenario",
    "Campaign",
    "CampaignResult",
]

# --------------------------------------------------------------------------- values


class FrozenMapping(Mapping[str, Any]):
    """A read-only, hashable mapping (values must be hashable).

    Parameters
    ----------
    data : mapping or iterable of (key, value) pairs
        The items, copied.

    Examples
    --------
    >>> m = FrozenMapping({"a": 1})
    >>> m["a"], hash(m) == hash(FrozenMapping([("a", 1)]))
    (1, True)
    """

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


class ParameterDraws(Mapping[str, float]):
    """Monte Carlo parameter values of one scenario.

    A name tuple shared by every scenario and a read-only float array per scenario (a dict
    of floats per scenario is ten times larger).

    Parameters
    ----------
    names : tuple of str
        Parameter names.
    values : numpy.ndarray
        One value per name.

    Raises
    ------
    CampaignError
        If the shapes differ.

    Examples
    --------
    >>> dict(ParameterDraws(("a", "b"), np.array([1.0, 2.0])))
    {'a': 1.0, 'b': 2.0}
    """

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

    def __hash__(self) -> int:  # consistent with FrozenMapping: equal mappings, equal hashes
        return hash(frozenset(self.items()))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, ParameterDraws) and other._names == self._names:
            return bool(np.array_equal(self._values, other._values))
        if isinstance(other, Mapping):
            return dict(self.items()) == dict(other.items())
        return NotImplemented

    def __repr__(self) -> str:
        return repr(dict(self.items()))

    def __reduce__(self) -> tuple[type, tuple[tuple[str, ...], np.ndarray]]:
        return (type(self), (self._names, self._values))


def freeze(obj: Any) -> Any:
    """A read-only copy of a JSON-like structure.

    Mappings become :class:`FrozenMapping`, lists tuples.

    Parameters
    ----------
    obj : object
        Mappings, lists, tuples and scalars, nested.

    Returns
    -------
    object
        The frozen copy (hashable when the scalars are).

    Examples
    --------
    >>> freeze({"a": [1, 2]})["a"]
    (1, 2)
    """
    if isinstance(obj, Mapping):
        return FrozenMapping((k, freeze(v)) for k, v in obj.items())
    if isinstance(obj, list | tuple):
        return tuple(freeze(v) for v in obj)
    return obj


def thaw(obj: Any) -> Any:
    """A plain copy of a frozen structure: mappings become dicts, tuples lists (JSON-able).

    Parameters
    ----------
    obj : object
        Mappings, lists, tuples and scalars, nested.

    Returns
    -------
    object
        The thawed copy.

    Examples
    --------
    >>> thaw(freeze({"a": [1, 2]}))
    {'a': [1, 2]}
    """
    if isinstance(obj, Mapping):
        return {k: thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [thaw(v) for v in obj]
    return obj


def canonical_json(obj: Any) -> str:
    """Compact JSON text of a (frozen) structure, keys sorted: the form a spec is hashed in.

    Parameters
    ----------
    obj : object
        A JSON-like structure.

    Returns
    -------
    str
        The text.

    Examples
    --------
    >>> canonical_json({"b": 1, "a": (2,)})
    '{"a":[2],"b":1}'
    """
    return json.dumps(thaw(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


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
        if not isinstance(self.overrides, FrozenMapping | ParameterDraws):
            object.__setattr__(self, "overrides", FrozenMapping(self.overrides))
        if not isinstance(self.sensor_noise, FrozenMapping):
            object.__setattr__(self, "sensor_noise", FrozenMapping(self.sensor_noise))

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
    >>> from prognosis.campaign import build_campaign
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
            return canonical_json(self.spec)
        return json.dumps(thaw(self.spec), sort_keys=True, indent=indent, allow_nan=False)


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
