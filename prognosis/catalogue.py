"""Fault catalogues: read and write them (TOML, dicts) and check them against a model.

Which faults a campaign injects, how hard, and how often they happen; the values
themselves are in :mod:`prognosis.catalogue_values`, re-exported here.

A catalogue is a TOML file (the product's fault-catalogue format)::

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
    degradation = { law = "linear", rate = [1e-5, 3e-5], per = "hour",
                    threshold = 1.0, source = "assumption" }   # optional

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

The optional ``degradation`` inline table of a fault is a degradation law (keys and rate
distributions in :mod:`prognosis.degradation`).  Its theta, and so its ``threshold``, is
on the scale of the fault's **severity**, never the parameter's value: the relative change
for ``multiplicative``, ``gain`` and a parameter ``drift`` (the accumulated change, whose
rate per second is the drift's severity), parameter or sensor units for ``additive``,
``bias`` and a sensor ``drift``.  The nominal state is theta = 0; the threshold must lie on
the side of 0 the severity range points to (:func:`~prognosis.catalogue_values.check_degradation`).

Two optional ``[catalogue]`` keys convert horizons: ``hours_per_day`` (operating hours per
calendar day, default 24) and ``average_speed_kmh`` (needed to mix hours and km).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

from prognosis.catalogue_values import (
    PARAMETER_FAULT_KINDS,
    SENSOR_FAULT_KINDS,
    CatalogueNote,
    FaultCatalogue,
    FaultMode,
    did_you_mean,
    is_number,
)
from prognosis.degradation import (
    DegradationLaw,
    FixedRate,
    LognormalRate,
    NormalRate,
    UniformRate,
    parse_degradation,
)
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


_FAULT_KEYS = (
    "component",
    "parameter",
    "sensor",
    "kind",
    "severity",
    "failure_rate",
    "description",
    "source",
    "degradation",
)
_CATALOGUE_KEYS = ("name", "description", "horizon_hours", "notes", "hours_per_day",
                   "average_speed_kmh")
_NOTE_KEYS = ("text", "source")


def _unknown_keys(table: Mapping[str, Any], allowed: tuple[str, ...]) -> list[str]:
    return [k for k in table if k not in allowed]


def _fault_from_table(name: str, table: Any, source: str) -> FaultMode:
    where = f"{source}: [faults.{name}]"
    if not isinstance(table, Mapping):
        raise CatalogueError(f"{where}: expected a table, found {table!r}")
    unknown = _unknown_keys(table, _FAULT_KEYS)
    if unknown:
        raise CatalogueError(
            f"{where} key {unknown[0]!r}: unknown key{did_you_mean(unknown[0], _FAULT_KEYS)}; "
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
        severity = tuple(float(v) if is_number(v) else v for v in severity)
    rate = table["failure_rate"]
    sensor = table.get("sensor")
    component = table.get("component", f"sensor_{sensor}" if sensor is not None else None)
    law = None
    if "degradation" in table:
        law = parse_degradation(table["degradation"], f"{source}: faults.{name}.degradation")
    try:
        return FaultMode(
            name=name,
            component=component,
            kind=table["kind"],
            severity=severity,
            failure_rate=float(rate) if is_number(rate) else rate,
            parameter=table.get("parameter"),
            sensor=sensor,
            description=table.get("description", ""),
            source=table.get("source", ""),
            degradation=law,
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
    per_day = meta.get("hours_per_day")
    speed = meta.get("average_speed_kmh")
    return FaultCatalogue(
        faults=faults,
        name=meta.get("name", ""),
        description=meta.get("description", ""),
        horizon_hours=float(horizon) if is_number(horizon) else horizon,  # type: ignore[arg-type]
        notes=tuple(notes),
        source=source,
        hours_per_day=float(per_day) if is_number(per_day) else per_day,  # type: ignore[arg-type]
        average_speed_kmh=float(speed) if is_number(speed) else speed,  # type: ignore[arg-type]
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
        if f.degradation is not None:
            entry["degradation"] = _law_table(f.degradation)
        faults[f.name] = entry
    meta: dict[str, Any] = {}
    if catalogue.name:
        meta["name"] = catalogue.name
    if catalogue.description:
        meta["description"] = catalogue.description
    if catalogue.horizon_hours is not None:
        meta["horizon_hours"] = catalogue.horizon_hours
    if catalogue.hours_per_day is not None:
        meta["hours_per_day"] = catalogue.hours_per_day
    if catalogue.average_speed_kmh is not None:
        meta["average_speed_kmh"] = catalogue.average_speed_kmh
    if catalogue.notes:
        meta["notes"] = [
            {"text": n.text, "source": n.source} if n.source else {"text": n.text}
            for n in catalogue.notes
        ]
    out: dict[str, Any] = {"catalogue": meta} if meta else {}
    out["faults"] = faults
    return out


def _law_table(law: DegradationLaw) -> dict[str, Any]:
    """A degradation law as its catalogue table, the inverse of ``parse_degradation``."""
    r = law.rate
    rate: Any
    if isinstance(r, FixedRate):
        rate = r.value
    elif isinstance(r, UniformRate):
        rate = [r.lo, r.hi]
    elif isinstance(r, NormalRate):
        rate = {"dist": "normal", "mean": r.mean, "sd": r.sd}
    else:
        assert isinstance(r, LognormalRate)
        rate = {"dist": "lognormal", "median": r.median, "sigma": r.sigma}
    out: dict[str, Any] = {"law": law.law, "rate": rate, "per": law.per,
                           "threshold": law.threshold, "source": law.source}
    if law.direction is not None:
        out["direction"] = law.direction
    if law.law == "random-walk":
        out["diffusion"] = law.diffusion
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
                f"{key} {f.target!r}{did_you_mean(f.target, sorted(known[key]))}"
            )
