"""The fault catalogue's frozen values: FaultMode, CatalogueNote and FaultCatalogue.

Read and write them with :mod:`prognosis.catalogue` (TOML files and dicts, and the
check against a model), which re-exports them.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from prognosis.degradation import DegradationLaw
from prognosis.exceptions import CatalogueError

__all__ = [
    "PARAMETER_FAULT_KINDS",
    "SENSOR_FAULT_KINDS",
    "FaultMode",
    "CatalogueNote",
    "FaultCatalogue",
    "is_number",
    "did_you_mean",
    "degradation_direction",
    "check_degradation",
]


PARAMETER_FAULT_KINDS: tuple[str, ...] = ("multiplicative", "additive", "drift")


SENSOR_FAULT_KINDS: tuple[str, ...] = ("bias", "drift", "gain")


_RATE_SCALE = 1e-6  # failure rates are per 1e6 operating hours


def is_number(value: object) -> bool:
    """Whether a TOML value is a number (an int or a float, not a bool).

    Parameters
    ----------
    value : object
        The value.

    Returns
    -------
    bool
        True for ints and floats other than booleans.

    Examples
    --------
    >>> is_number(2.0), is_number(True), is_number("2")
    (True, False, False)
    """
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass(frozen=True, slots=True)
class FaultMode:
    """One fault of the catalogue: a parameter or sensor, a kind, a severity range, a rate.

    Parameters
    ----------
    name : str
        Fault name (the key of its ``[faults.<name>]`` table).
    component : str
        The health node (component) the fault belongs to.
    kind : str
        One of :data:`PARAMETER_FAULT_KINDS` for a parameter fault, of
        :data:`SENSOR_FAULT_KINDS` for a sensor fault.
    severity : tuple of float
        ``(lo, hi)`` with ``lo < hi``; its meaning depends on ``kind`` (module docstring).
    failure_rate : float
        Failures per 1e6 operating hours, at least 0.
    parameter : str or None
        The faulty parameter (exactly one of ``parameter`` and ``sensor`` is set).
    sensor : str or None
        The faulty sensor.
    description : str
        Free text.
    source : str
        Where the rate or the severity range comes from.
    degradation : DegradationLaw or None
        How the fault grows with operating time or distance, or None (a constant failure
        rate only).  The law's theta is the fault's deviation on the scale of
        ``severity`` (see :func:`check_degradation`): 0 is the nominal state and the
        threshold is a severity, never a parameter value.

    Raises
    ------
    CatalogueError
        If a field is malformed, or the degradation law does not fit the fault; the
        message names the fault and the key.

    Examples
    --------
    >>> f = FaultMode("stator_winding", "stator", "multiplicative", (0.05, 0.5), 2.0,
    ...               parameter="motor.Rs")
    >>> f.target, f.is_sensor_fault
    ('motor.Rs', False)
    """

    name: str
    component: str
    kind: str
    severity: tuple[float, float]
    failure_rate: float
    parameter: str | None = None
    sensor: str | None = None
    description: str = ""
    source: str = ""
    degradation: DegradationLaw | None = None

    def __post_init__(self) -> None:
        where = f"[faults.{self.name}]"
        if (self.parameter is None) == (self.sensor is None):
            raise CatalogueError(
                f"{where}: expected exactly one of the keys 'parameter' and 'sensor', "
                f"found {'both' if self.parameter is not None else 'neither'}"
            )
        key = "parameter" if self.parameter is not None else "sensor"
        raw = self.parameter if self.parameter is not None else self.sensor
        if not isinstance(raw, str) or not raw:
            raise CatalogueError(f"{where} key {key!r}: expected a name, found {raw!r}")
        if not isinstance(self.component, str) or not self.component:
            raise CatalogueError(
                f"{where} key 'component': expected a name, found {self.component!r}"
            )
        kinds = SENSOR_FAULT_KINDS if self.is_sensor_fault else PARAMETER_FAULT_KINDS
        if self.kind not in kinds:
            raise CatalogueError(
                f"{where} key 'kind': expected one of {', '.join(map(repr, kinds))} for a "
                f"{key} fault, found {self.kind!r}"
            )
        sev = self.severity
        if (
            not isinstance(sev, tuple)
            or len(sev) != 2
            or not all(is_number(v) and math.isfinite(v) for v in sev)
            or not sev[0] < sev[1]
        ):
            raise CatalogueError(
                f"{where} key 'severity': expected two increasing finite numbers [lo, hi], "
                f"found {_show(sev)}"
            )
        if self.kind in ("multiplicative", "gain") and sev[0] <= -1.0:
            raise CatalogueError(
                f"{where} key 'severity': a {self.kind} severity must be above -1 (the "
                f"value is scaled by 1 + severity), found {_show(sev)}"
            )
        rate = self.failure_rate
        if not is_number(rate) or not math.isfinite(rate) or rate < 0:
            raise CatalogueError(
                f"{where} key 'failure_rate': expected a finite number >= 0 (failures per "
                f"1e6 operating hours), found {rate!r}"
            )
        for k in ("description", "source"):
            if not isinstance(getattr(self, k), str):
                raise CatalogueError(
                    f"{where} key {k!r}: expected a string, found {getattr(self, k)!r}"
                )
        if self.degradation is not None:
            if not isinstance(self.degradation, DegradationLaw):
                raise CatalogueError(
                    f"{where} key 'degradation': expected a degradation law, found "
                    f"{self.degradation!r}"
                )
            check_degradation(self)

    @property
    def target(self) -> str:
        """The parameter or sensor name the fault acts on."""
        return self.parameter if self.parameter is not None else str(self.sensor)

    @property
    def is_sensor_fault(self) -> bool:
        """True for a sensor fault, False for a parameter fault."""
        return self.sensor is not None


@dataclass(frozen=True, slots=True)
class CatalogueNote:
    """A documented assumption of a catalogue, with its source.

    Parameters
    ----------
    text : str
        The assumption.
    source : str
        Where it comes from (a reference, a data set, "engineering judgement").

    Examples
    --------
    >>> CatalogueNote("rates are per 1e6 operating hours", "EN 50126 practice").source
    'EN 50126 practice'
    """

    text: str
    source: str = ""


@dataclass(frozen=True, slots=True)
class FaultCatalogue:
    """A validated set of fault modes, sorted by name, with its metadata.

    Parameters
    ----------
    faults : tuple of FaultMode
        The fault modes, sorted by name, names unique.
    name : str
        Catalogue name.
    description : str
        Free text.
    horizon_hours : float or None
        Default horizon of :meth:`prior`, in operating hours.
    notes : tuple of CatalogueNote
        Documented assumptions and their sources.
    source : str
        The file it was read from (used in error messages; not part of equality).
    hours_per_day : float or None
        Operating hours per calendar day, for horizons and laws given in days; None
        means 24 (round-the-clock operation).
    average_speed_kmh : float or None
        Average speed over operating hours (stops included), to turn a horizon in km
        into hours and back; None: no conversion between time and distance.

    Raises
    ------
    CatalogueError
        If fault names repeat or are unsorted, or the horizon, the hours per day or the
        speed is not a positive number.

    Examples
    --------
    >>> f = FaultMode("bearing_wear", "bearing", "multiplicative", (0.5, 3.0), 4.0,
    ...               parameter="b")
    >>> cat = FaultCatalogue((f,), horizon_hours=10_000.0)
    >>> cat.components
    ('bearing',)
    >>> round(cat.prior("bearing"), 6)
    0.039211
    """

    faults: tuple[FaultMode, ...]
    name: str = ""
    description: str = ""
    horizon_hours: float | None = None
    notes: tuple[CatalogueNote, ...] = ()
    source: str = field(default="<catalogue>", compare=False)
    hours_per_day: float | None = None
    average_speed_kmh: float | None = None

    def __post_init__(self) -> None:
        names = [f.name for f in self.faults]
        if names != sorted(set(names)):
            raise CatalogueError(
                f"{self.source}: fault names must be unique and sorted, found {names}"
            )
        h = self.horizon_hours
        if h is not None and (not is_number(h) or not math.isfinite(h) or h <= 0):
            raise CatalogueError(
                f"{self.source}: [catalogue] key 'horizon_hours': expected a positive "
                f"number of operating hours, found {h!r}"
            )
        d = self.hours_per_day
        if d is not None and (not is_number(d) or not math.isfinite(d) or not 0 < d <= 24):
            raise CatalogueError(
                f"{self.source}: [catalogue] key 'hours_per_day': expected operating hours "
                f"per day in (0, 24], found {d!r}"
            )
        v = self.average_speed_kmh
        if v is not None and (not is_number(v) or not math.isfinite(v) or v <= 0):
            raise CatalogueError(
                f"{self.source}: [catalogue] key 'average_speed_kmh': expected a positive "
                f"speed in km/h, found {v!r}"
            )

    @property
    def components(self) -> tuple[str, ...]:
        """The components (health nodes) that have faults, sorted by name."""
        return tuple(sorted({f.component for f in self.faults}))

    def fault(self, name: str) -> FaultMode:
        """Return the fault mode called ``name``.

        Parameters
        ----------
        name : str
            Fault name.

        Returns
        -------
        FaultMode
            The fault mode.

        Raises
        ------
        CatalogueError
            If the catalogue has no such fault.

        Examples
        --------
        >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 4.0,
        ...               parameter="b")
        >>> FaultCatalogue((f,)).fault("bearing_wear").kind
        'additive'
        """
        for f in self.faults:
            if f.name == name:
                return f
        raise CatalogueError(
            f"{self.source}: no fault {name!r}{did_you_mean(name, [f.name for f in self.faults])}"
        )

    def faults_of(self, component: str) -> tuple[FaultMode, ...]:
        """Return the fault modes of one component, sorted by name.

        Parameters
        ----------
        component : str
            Component (health node) name.

        Returns
        -------
        tuple of FaultMode
            Its fault modes.

        Raises
        ------
        CatalogueError
            If no fault belongs to ``component``.

        Examples
        --------
        >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 4.0,
        ...               parameter="b")
        >>> [m.name for m in FaultCatalogue((f,)).faults_of("bearing")]
        ['bearing_wear']
        """
        found = tuple(f for f in self.faults if f.component == component)
        if not found:
            raise CatalogueError(
                f"{self.source}: no fault belongs to component {component!r}"
                f"{did_you_mean(component, self.components)}"
            )
        return found

    def prior(self, component: str, horizon_hours: float | None = None) -> float:
        """Probability that ``component`` fails within the horizon.

        ``1 - exp(-sum(lambda) * T * 1e-6)`` over the faults of the component, with
        ``lambda`` in failures per 1e6 operating hours and ``T`` in operating hours
        (constant failure rates, competing exponential failure modes).

        Parameters
        ----------
        component : str
            Component (health node) name.
        horizon_hours : float or None
            Horizon ``T`` in operating hours; None uses the catalogue's ``horizon_hours``.

        Returns
        -------
        float
            The prior probability, in [0, 1].

        Raises
        ------
        CatalogueError
            If the component has no fault, or no valid horizon is given or set.

        References
        ----------
        Priors P(faulty within T) = 1 - exp(-lambda T), with relative rates after the
        EPRI (1983) and IEEE Motor Reliability Working Group (1985) motor surveys
        (bearings > stator > rotor); Birolini, *Reliability Engineering*, ch. 2 (series
        structure of exponentially distributed failure modes).

        Examples
        --------
        >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 4.0,
        ...               parameter="b")
        >>> round(FaultCatalogue((f,)).prior("bearing", 1e6 / 4.0), 6)  # lambda T = 1
        0.632121
        """
        horizon = self.horizon_hours if horizon_hours is None else horizon_hours
        if horizon is None:
            raise CatalogueError(
                f"{self.source}: no horizon for the prior of {component!r}: pass "
                f"horizon_hours or set [catalogue] horizon_hours"
            )
        if not is_number(horizon) or not math.isfinite(horizon) or horizon < 0:
            raise CatalogueError(
                f"{self.source}: horizon_hours must be a finite number >= 0, found {horizon!r}"
            )
        rate = math.fsum(f.failure_rate for f in self.faults_of(component))
        return -math.expm1(-rate * _RATE_SCALE * horizon)

    def priors(self, horizon_hours: float | None = None) -> dict[str, float]:
        """Priors of every component, by component name (sorted).

        Parameters
        ----------
        horizon_hours : float or None
            Horizon in operating hours; None uses the catalogue's ``horizon_hours``.

        Returns
        -------
        dict of str to float
            ``{component: prior(component, horizon_hours)}``.

        Raises
        ------
        CatalogueError
            As :meth:`prior`.

        Examples
        --------
        >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 0.0,
        ...               parameter="b")
        >>> FaultCatalogue((f,)).priors(1000.0)
        {'bearing': 0.0}
        """
        return {c: self.prior(c, horizon_hours) for c in self.components}


def degradation_direction(fault: FaultMode) -> str | None:
    """The side a fault's deviation grows towards, from its law or its severity range.

    Parameters
    ----------
    fault : FaultMode
        The fault.

    Returns
    -------
    {"rising", "falling"} or None
        The law's ``direction`` when set; else ``"rising"`` for a severity range at or
        above 0, ``"falling"`` for one at or below 0; else the side of the law's
        threshold; None without a law and with a range across 0.

    Examples
    --------
    >>> f = FaultMode("wheel_wear", "wheel", "multiplicative", (-0.03, -0.005), 8.0,
    ...               parameter="wheel.r")
    >>> degradation_direction(f)
    'falling'

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    law = fault.degradation
    if law is not None and law.direction is not None:
        return law.direction
    lo, hi = fault.severity
    if lo >= 0:
        return "rising"
    if hi <= 0:
        return "falling"
    if law is not None and law.threshold != 0:
        return "rising" if law.threshold > 0 else "falling"
    return None


def check_degradation(fault: FaultMode) -> None:
    """Check a fault's degradation law against the fault's kind and severity range.

    The law's theta is the fault's deviation on the severity scale: the relative change
    ``value / nominal - 1`` for the ``multiplicative`` and ``gain`` kinds and for a
    parameter ``drift`` (whose severity is that change per second), the change in the
    parameter's or sensor's units for ``additive`` and ``bias``, the sensor's offset in
    its units for a sensor ``drift``.  The nominal state is theta = 0, so the threshold
    must lie on the side of 0 the fault grows towards (:func:`degradation_direction`),
    above -1 for a relative change, and the law's mean rate must point towards it; the
    exponential law, ``theta_0 exp(b t)``, never leaves theta = 0 and is refused.

    Parameters
    ----------
    fault : FaultMode
        A fault with a degradation law.

    Returns
    -------
    None

    Raises
    ------
    CatalogueError
        One line naming the fault and the key ``degradation.<key>``.

    Examples
    --------
    >>> from prognosis.degradation import parse_degradation
    >>> law = parse_degradation({"law": "linear", "rate": [1e-7, 2e-7], "per": "km",
    ...                          "threshold": 0.05, "source": "assumption"}, "d")
    >>> FaultMode("wheel_wear", "wheel", "multiplicative", (-0.03, -0.005), 8.0,
    ...           parameter="wheel.r", degradation=law)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    prognosis.exceptions.CatalogueError: [faults.wheel_wear] key 'degradation.threshold': ...

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    law = fault.degradation
    if law is None:
        return
    where = f"[faults.{fault.name}] key 'degradation"
    if law.law == "exponential":
        raise CatalogueError(
            f"{where}.law': the exponential law theta_0 exp(b t) never leaves the nominal "
            f"deviation 0 of the severity scale; expected linear or random-walk"
        )
    direction = degradation_direction(fault)
    x = law.threshold
    if x == 0 or direction is None:
        raise CatalogueError(
            f"{where}.threshold': expected a non-zero deviation on the severity scale "
            f"(0 is the nominal state), found {x:g}"
        )
    if (direction == "rising") != (x > 0):
        side = "above" if direction == "rising" else "below"
        raise CatalogueError(
            f"{where}.threshold': the fault grows {direction} (severity "
            f"{_show(fault.severity)}), so its threshold must lie {side} the nominal "
            f"deviation 0, found {x:g}"
        )
    relative = fault.kind in ("multiplicative", "gain") or (
        fault.kind == "drift" and not fault.is_sensor_fault)
    if relative and x <= -1.0:
        raise CatalogueError(
            f"{where}.threshold': a relative change must be above -1 (the value is scaled "
            f"by 1 + theta), found {x:g}"
        )
    mean = law.rate.moments()[0]
    if (mean > 0) != (direction == "rising") or mean == 0:
        raise CatalogueError(
            f"{where}.rate': the mean rate {mean:g} per {law.per} does not move the "
            f"deviation towards the threshold {x:g} ({direction}); expected a mean rate "
            f"{'> 0' if direction == 'rising' else '< 0'}"
        )


def _show(value: object) -> str:
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """A "did you mean" hint for an unknown name, or nothing.

    Parameters
    ----------
    name : str
        The unknown name.
    known : iterable of str
        The names that exist.

    Returns
    -------
    str
        ``" (did you mean 'x'?)"`` for the closest known name, or ``""``.

    Examples
    --------
    >>> did_you_mean("statr", ["stator", "rotor"])
    " (did you mean 'stator'?)"
    """
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
