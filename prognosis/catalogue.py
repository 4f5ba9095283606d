"""Fault catalogues: which faults a campaign injects, how hard, and how often they happen.

A catalogue is a TOML file (see DESIGN.md, "The fault catalogue")::

    [catalogue]                         # optional metadata
    name = "emu_traction"
    horizon_hours = 8760.0              # default prediction horizon for priors
    notes = [
      { text = "bearings > stator > rotor (relative)", source = "IEEE MRWG 1985; EPRI 1983" },
    ]

    [faults.stator_winding]             # a parameter fault
    component = "stator"                # the health node it belongs to
    parameter = "motor.Rs"
    kind = "multiplicative"             # or "additive", "drift"
    severity = [0.05, 0.5]
    failure_rate = 2.0                  # per 1e6 operating hours

    [faults.speed_sensor_bias]          # a sensor fault
    sensor = "w_m"
    kind = "bias"                       # or "drift", "gain"
    severity = [-2.0, 2.0]              # in the sensor's units
    failure_rate = 1.0

Fault kinds and what ``severity`` means (``t0`` is the onset time of the fault):

==================  =========  ===================================================
kind                target     value after onset
==================  =========  ===================================================
``multiplicative``  parameter  ``nominal * (1 + severity)``; severity > -1
``additive``        parameter  ``nominal + severity`` (parameter units)
``drift``           parameter  ``nominal * (1 + severity * (t - t0))``: incipient,
                               severity a relative rate per second
``bias``            sensor     ``measured + severity`` (sensor units)
``gain``            sensor     ``measured * (1 + severity)``; severity > -1
``drift``           sensor     ``measured + severity * (t - t0)``: units per second
==================  =========  ===================================================

A sensor fault without ``component`` belongs to the health node ``sensor_<sensor>``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from prognosis.exceptions import CatalogueError

__all__ = [
    "PARAMETER_FAULT_KINDS",
    "SENSOR_FAULT_KINDS",
    "FaultMode",
    "CatalogueNote",
    "FaultCatalogue",
    "load_catalogue",
    "catalogue_from_dict",
    "catalogue_to_dict",
    "validate_catalogue",
]

PARAMETER_FAULT_KINDS: tuple[str, ...] = ("multiplicative", "additive", "drift")
SENSOR_FAULT_KINDS: tuple[str, ...] = ("bias", "drift", "gain")

_FAULT_KEYS = (
    "component",
    "parameter",
    "sensor",
    "kind",
    "severity",
    "failure_rate",
    "description",
    "source",
)
_CATALOGUE_KEYS = ("name", "description", "horizon_hours", "notes")
_NOTE_KEYS = ("text", "source")
_RATE_SCALE = 1e-6  # failure rates are per 1e6 operating hours


def _is_number(value: object) -> bool:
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

    Raises
    ------
    CatalogueError
        If a field is malformed; the message names the fault and the key.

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
            or not all(_is_number(v) and math.isfinite(v) for v in sev)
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
        if not _is_number(rate) or not math.isfinite(rate) or rate < 0:
            raise CatalogueError(
                f"{where} key 'failure_rate': expected a finite number >= 0 (failures per "
                f"1e6 operating hours), found {rate!r}"
            )
        for k in ("description", "source"):
            if not isinstance(getattr(self, k), str):
                raise CatalogueError(
                    f"{where} key {k!r}: expected a string, found {getattr(self, k)!r}"
                )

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

    Raises
    ------
    CatalogueError
        If fault names repeat or are unsorted, or the horizon is not a positive number.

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

    def __post_init__(self) -> None:
        names = [f.name for f in self.faults]
        if names != sorted(set(names)):
            raise CatalogueError(
                f"{self.source}: fault names must be unique and sorted, found {names}"
            )
        h = self.horizon_hours
        if h is not None and (not _is_number(h) or not math.isfinite(h) or h <= 0):
            raise CatalogueError(
                f"{self.source}: [catalogue] key 'horizon_hours': expected a positive "
                f"number of operating hours, found {h!r}"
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
            f"{self.source}: no fault {name!r}{_suggest(name, [f.name for f in self.faults])}"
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
                f"{_suggest(component, self.components)}"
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
        REFERENCES.md C.1 (4) and E.2; Birolini, *Reliability Engineering*, ch. 2
        (series structure of exponentially distributed failure modes).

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
        if not _is_number(horizon) or not math.isfinite(horizon) or horizon < 0:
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


def _show(value: object) -> str:
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


def _suggest(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _unknown_keys(table: Mapping[str, Any], allowed: tuple[str, ...]) -> list[str]:
    return [k for k in table if k not in allowed]


def _fault_from_table(name: str, table: Any, source: str) -> FaultMode:
    where = f"{source}: [faults.{name}]"
    if not isinstance(table, Mapping):
        raise CatalogueError(f"{where}: expected a table, found {table!r}")
    unknown = _unknown_keys(table, _FAULT_KEYS)
    if unknown:
        raise CatalogueError(
            f"{where} key {unknown[0]!r}: unknown key{_suggest(unknown[0], _FAULT_KEYS)}; "
            f"expected some of {', '.join(_FAULT_KEYS)}"
        )
    required = ["kind", "severity", "failure_rate"]
    if "sensor" not in table:
        required.insert(0, "component")
    for key in required:
        if key not in table:
            raise CatalogueError(f"{where} key {key!r}: missing")
    severity = table["severity"]
    if isinstance(severity, list):
        severity = tuple(float(v) if _is_number(v) else v for v in severity)
    rate = table["failure_rate"]
    sensor = table.get("sensor")
    component = table.get("component", f"sensor_{sensor}" if sensor is not None else None)
    try:
        return FaultMode(
            name=name,
            component=component,
            kind=table["kind"],
            severity=severity,
            failure_rate=float(rate) if _is_number(rate) else rate,
            parameter=table.get("parameter"),
            sensor=sensor,
            description=table.get("description", ""),
            source=table.get("source", ""),
        )
    except CatalogueError as err:
        raise CatalogueError(f"{source}: {err}") from err


def catalogue_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> FaultCatalogue:
    """Build a catalogue from the parsed TOML structure (or its JSON twin).

    Parameters
    ----------
    data : mapping
        ``{"catalogue": {...}, "faults": {name: {...}}}`` as in the TOML file.
    source : str
        Name used in error messages (the file, usually).

    Returns
    -------
    FaultCatalogue
        The catalogue, faults sorted by name.

    Raises
    ------
    CatalogueError
        On an unknown table or key, a missing key, or a malformed value; the message
        names ``source``, the fault and the key.

    Examples
    --------
    >>> cat = catalogue_from_dict({"faults": {"rotor_bars": {
    ...     "component": "rotor", "parameter": "Rr", "kind": "multiplicative",
    ...     "severity": [0.1, 1.0], "failure_rate": 0.5}}})
    >>> cat.fault("rotor_bars").severity
    (0.1, 1.0)
    """
    if not isinstance(data, Mapping):
        raise CatalogueError(f"{source}: expected a table of tables, found {type(data).__name__}")
    unknown = _unknown_keys(data, ("catalogue", "faults"))
    if unknown:
        raise CatalogueError(
            f"{source}: unknown top-level key {unknown[0]!r}; expected 'catalogue' and 'faults'"
        )
    faults_table = data.get("faults")
    if not isinstance(faults_table, Mapping) or not faults_table:
        raise CatalogueError(
            f"{source}: expected at least one [faults.<name>] table, found {faults_table!r}"
        )
    faults = tuple(
        _fault_from_table(name, faults_table[name], source) for name in sorted(faults_table)
    )
    meta = data.get("catalogue", {})
    if not isinstance(meta, Mapping):
        raise CatalogueError(f"{source}: [catalogue]: expected a table, found {meta!r}")
    unknown = _unknown_keys(meta, _CATALOGUE_KEYS)
    if unknown:
        raise CatalogueError(
            f"{source}: [catalogue] key {unknown[0]!r}: unknown key; expected some of "
            f"{', '.join(_CATALOGUE_KEYS)}"
        )
    for key in ("name", "description"):
        if not isinstance(meta.get(key, ""), str):
            raise CatalogueError(
                f"{source}: [catalogue] key {key!r}: expected a string, found {meta[key]!r}"
            )
    notes = []
    raw_notes = meta.get("notes", [])
    if not isinstance(raw_notes, list):
        raise CatalogueError(
            f"{source}: [catalogue] key 'notes': expected a list of {{text, source}} tables, "
            f"found {raw_notes!r}"
        )
    for i, note in enumerate(raw_notes):
        if (
            not isinstance(note, Mapping)
            or _unknown_keys(note, _NOTE_KEYS)
            or not isinstance(note.get("text"), str)
            or not isinstance(note.get("source", ""), str)
        ):
            raise CatalogueError(
                f"{source}: [catalogue] key 'notes' item {i}: expected a table with a string "
                f"'text' and an optional string 'source', found {note!r}"
            )
        notes.append(CatalogueNote(note["text"], note.get("source", "")))
    horizon = meta.get("horizon_hours")
    return FaultCatalogue(
        faults=faults,
        name=meta.get("name", ""),
        description=meta.get("description", ""),
        horizon_hours=float(horizon) if _is_number(horizon) else horizon,  # type: ignore[arg-type]
        notes=tuple(notes),
        source=source,
    )


def load_catalogue(path: str | PathLike[str]) -> FaultCatalogue:
    """Read a fault catalogue from a TOML file.

    The catalogue is checked on its own here; check it against a model with
    :func:`validate_catalogue`.

    Parameters
    ----------
    path : str or path-like
        The TOML file.

    Returns
    -------
    FaultCatalogue
        The catalogue, faults sorted by name, ``source`` set to ``path``.

    Raises
    ------
    CatalogueError
        If the file cannot be read, is not valid TOML, or is malformed (see
        :func:`catalogue_from_dict`).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> text = '''
    ... [catalogue]
    ... horizon_hours = 8760
    ... [faults.stator_winding]
    ... component = "stator"
    ... parameter = "motor.Rs"
    ... kind = "multiplicative"
    ... severity = [0.05, 0.5]
    ... failure_rate = 2.0
    ... '''
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = pathlib.Path(d) / "faults.toml"
    ...     _ = path.write_text(text)
    ...     cat = load_catalogue(path)
    >>> cat.components, cat.horizon_hours
    (('stator',), 8760.0)
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as err:
        raise CatalogueError(f"{p}: cannot read the catalogue ({err.strerror})") from err
    except tomllib.TOMLDecodeError as err:
        raise CatalogueError(f"{p}: not valid TOML ({err})") from err
    return catalogue_from_dict(data, source=str(p))


def catalogue_to_dict(catalogue: FaultCatalogue) -> dict[str, Any]:
    """Return the catalogue as plain data, the inverse of :func:`catalogue_from_dict`.

    Parameters
    ----------
    catalogue : FaultCatalogue
        The catalogue.

    Returns
    -------
    dict
        ``{"catalogue": {...}, "faults": {name: {...}}}``; JSON- and TOML-able.  Empty
        optional fields are left out.

    Raises
    ------
    None

    Examples
    --------
    >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 4.0,
    ...               parameter="b")
    >>> cat = FaultCatalogue((f,))
    >>> catalogue_from_dict(catalogue_to_dict(cat)) == cat
    True
    """
    faults: dict[str, Any] = {}
    for f in catalogue.faults:
        entry: dict[str, Any] = {"component": f.component}
        if f.parameter is not None:
            entry["parameter"] = f.parameter
        else:
            entry["sensor"] = f.sensor
        entry.update(kind=f.kind, severity=list(f.severity), failure_rate=f.failure_rate)
        if f.description:
            entry["description"] = f.description
        if f.source:
            entry["source"] = f.source
        faults[f.name] = entry
    meta: dict[str, Any] = {}
    if catalogue.name:
        meta["name"] = catalogue.name
    if catalogue.description:
        meta["description"] = catalogue.description
    if catalogue.horizon_hours is not None:
        meta["horizon_hours"] = catalogue.horizon_hours
    if catalogue.notes:
        meta["notes"] = [
            {"text": n.text, "source": n.source} if n.source else {"text": n.text}
            for n in catalogue.notes
        ]
    out: dict[str, Any] = {"catalogue": meta} if meta else {}
    out["faults"] = faults
    return out


def validate_catalogue(
    catalogue: FaultCatalogue, parameters: Iterable[str], sensors: Iterable[str]
) -> None:
    """Check that every fault names a parameter or sensor of the model.

    Parameters
    ----------
    catalogue : FaultCatalogue
        The catalogue.
    parameters : iterable of str
        The model's parameter names (a ``BondGraph.parameters`` mapping will do).
    sensors : iterable of str
        The model's sensor names (a ``BondGraph.sensors`` mapping will do).

    Returns
    -------
    None

    Raises
    ------
    CatalogueError
        If a fault names an unknown parameter or sensor; the message names the file,
        the fault and the key, and suggests a close name.

    Examples
    --------
    >>> f = FaultMode("bearing_wear", "bearing", "additive", (0.1, 1.0), 4.0,
    ...               parameter="b")
    >>> validate_catalogue(FaultCatalogue((f,), source="faults.toml"), ["b", "J"], ["w"])
    >>> try:
    ...     validate_catalogue(FaultCatalogue((f,), source="faults.toml"), ["J"], ["w"])
    ... except CatalogueError as err:
    ...     print(err)
    faults.toml: [faults.bearing_wear] key 'parameter': the model has no parameter 'b'
    """
    known = {"parameter": set(parameters), "sensor": set(sensors)}
    for f in catalogue.faults:
        key = "sensor" if f.is_sensor_fault else "parameter"
        if f.target not in known[key]:
            raise CatalogueError(
                f"{catalogue.source}: [faults.{f.name}] key {key!r}: the model has no "
                f"{key} {f.target!r}{_suggest(f.target, sorted(known[key]))}"
            )
