"""The campaign specification of a model: what its campaigns are, read from a TOML file.

A campaign specification decides, per model, everything the main job (``prognosis run``)
and ``prognosis campaign`` would otherwise have to know by name: the profiles (windows of
the model's default run) and operating points, the load parameter, the window length and
sampling, the calibration settings, the sensor-noise rule, the nominal share, the
severity levels, the selected double faults, the held-out variant and the report's
example components.  It is data: ``data/campaigns/<model>.toml``, found by the model
file's stem (never by the ``[model] name`` inside it), or any file given with
``--spec``.  A model without one gets :func:`generic_spec`.

File format
-----------
One ``[campaign]`` table; every key is optional (its default is the generic one)::

    [campaign]
    description = "..."
    faults = "../faults/dc_motor.toml"   # default catalogue, relative to this file
    load_parameter = "car.M_c"           # the parameter a load factor multiplies
    scenarios = 12000                    # training campaign size of the main job
    nominal_share = 0.15                 # fraction of fault-free scenarios, [0, 1)
    severity_levels = 3                  # severities per fault of a training campaign
    onset = 0.1                          # fault onset, s after the window start
    double_faults = [["a", "b"]]         # catalogue fault pairs run together

    [campaign.profiles]                  # window start (s of model time) per profile
    nominal = 0.0

    [[campaign.operating_points]]        # training operating points
    name = "nominal"
    profile = "nominal"
    load_factor = 1.0

    [campaign.window]
    duration = 0.5                       # s
    n_points = 501                       # or sample_rate (Hz): n = duration * rate + 1
    method = "dopri5"                    # or "rodas4" (stiff models), "auto"
    settle = 0.05                        # s before samples count

    [campaign.calibration]
    n_nominal = 32                       # nominal scenarios per operating point
    seed_offset = 1000003                # calibration seed = campaign seed + offset
    persistence = 3
    false_alarm = 0.01
    margin = 1.2
    drift_step = 0.05

    [campaign.noise]                     # white measurement noise per sensor
    share = 0.005                        # of the largest nominal reading (other units)
    units = { V = { share = 0.001 }, "rad/s" = { absolute = 0.05 } }
    sensors = { i_a = 0.01 }             # explicit standard deviations win

    [campaign.held_out]
    seed_offset = 1                      # held-out seed = training seed + offset
    severities = "midpoints"             # or "trained"
    scenario_share = 0.4                 # held-out size relative to the training size
    operating_points = [ { name = "x", profile = "nominal", load_factor = 1.0 } ]

    [campaign.report]
    example_components = ["wheel"]       # whose alarm pattern the summary diagnoses

Errors are one line naming the file and the key path, e.g.
``x.toml: campaign.operating_points[1].load_factor: expected a positive number, got -1``;
:func:`check_spec` validates a specification against its model and catalogue and names
both files.  The values themselves are in :mod:`prognosis.spec_values`.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from prognosis.campaign import OperatingPoint
from prognosis.exceptions import CampaignError
from prognosis.spec_values import (
    CalibrationSettings,
    CampaignSpec,
    HeldOut,
    NoiseRule,
    ReportSettings,
    Window,
    generic_spec,
)

__all__ = [
    "Window",
    "CalibrationSettings",
    "NoiseRule",
    "HeldOut",
    "ReportSettings",
    "CampaignSpec",
    "generic_spec",
    "load_campaign_spec",
    "spec_path_for_model",
    "spec_for_model",
    "check_spec",
]

# --------------------------------------------------------------------------- reading


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, list):
        return "an array"
    return str(v)


@dataclass(frozen=True, slots=True)
class _Reader:
    where: str

    def fail(self, key: str, msg: str) -> CampaignError:
        return CampaignError(f"{self.where}: {key}: {msg}")

    def table(self, key: str, v: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise self.fail(key, f"expected a table, got {_show(v)}")
        for k in v:
            if k not in allowed:
                raise self.fail(f"{key}.{k}", f"unknown key; expected one of "
                                              f"{', '.join(allowed)}")
        return v

    def number(self, key: str, v: Any, what: str, ok: Any) -> float:
        if (not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v)
                or not ok(v)):
            raise self.fail(key, f"expected {what}, got {_show(v)}")
        return float(v)

    def positive(self, key: str, v: Any) -> float:
        return self.number(key, v, "a positive number", lambda x: x > 0)

    def nonneg(self, key: str, v: Any) -> float:
        return self.number(key, v, "a number >= 0", lambda x: x >= 0)

    def integer(self, key: str, v: Any, lo: int) -> int:
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise self.fail(key, f"expected an integer >= {lo}, got {_show(v)}")
        return int(v)

    def string(self, key: str, v: Any) -> str:
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"expected a non-empty string, got {_show(v)}")
        return v

    def array(self, key: str, v: Any) -> list[Any]:
        if not isinstance(v, list):
            raise self.fail(key, f"expected an array, got {_show(v)}")
        return v


#: Integration methods of the compiled batch engine a spec may choose.
BATCH_METHODS: tuple[str, ...] = ("dopri5", "rodas4", "auto")

_TOP = ("description", "faults", "load_parameter", "scenarios", "nominal_share",
        "severity_levels", "onset", "double_faults", "profiles", "operating_points",
        "window", "calibration", "noise", "held_out", "report")


def _operating_points(r: _Reader, key: str, v: Any, profiles: Mapping[str, float],
                      load_parameter: str | None) -> tuple[OperatingPoint, ...]:
    items = r.array(key, v)
    if not items:
        raise r.fail(key, "expected at least one operating point")
    ops: list[OperatingPoint] = []
    for i, item in enumerate(items):
        k = f"{key}[{i}]"
        t = r.table(k, item, ("name", "profile", "load_factor"))
        if "name" not in t:
            raise r.fail(f"{k}.name", "missing; expected the operating point's name")
        name = r.string(f"{k}.name", t["name"])
        profile = r.string(f"{k}.profile", t.get("profile", name))
        if profile not in profiles:
            raise r.fail(f"{k}.profile", f"expected one of the profiles "
                                         f"{', '.join(sorted(profiles))}, got {profile!r}")
        lf = r.positive(f"{k}.load_factor", t.get("load_factor", 1.0))
        if load_parameter is None and lf != 1.0:
            raise r.fail(f"{k}.load_factor", f"expected 1 (the spec names no "
                                             f"load_parameter), got {_show(t['load_factor'])}")
        if any(op.name == name for op in ops):
            raise r.fail(f"{k}.name", f"operating point {name!r} is given twice")
        ops.append(OperatingPoint(name, lf, profile))
    return tuple(ops)


def _window(r: _Reader, v: Any) -> Window:
    t = r.table("campaign.window", v, ("duration", "n_points", "sample_rate", "settle",
                                       "method"))
    base = Window()
    duration = r.positive("campaign.window.duration", t.get("duration", base.duration))
    if "n_points" in t and "sample_rate" in t:
        raise r.fail("campaign.window.sample_rate", "give n_points or sample_rate, not both")
    if "sample_rate" in t:
        rate = r.positive("campaign.window.sample_rate", t["sample_rate"])
        n_points = round(duration * rate) + 1
    else:
        n_points = r.integer("campaign.window.n_points", t.get("n_points", base.n_points), 2)
    settle = r.number("campaign.window.settle", t.get("settle", base.settle),
                      f"a number in [0, {duration:g}) (the window length)",
                      lambda x: 0 <= x < duration)
    method = t.get("method", base.method)
    if method not in BATCH_METHODS:
        raise r.fail("campaign.window.method",
                     f"expected one of {', '.join(BATCH_METHODS)}, got {method!r}")
    return Window(duration, int(n_points), settle, str(method))


def _calibration(r: _Reader, v: Any) -> CalibrationSettings:
    key = "campaign.calibration"
    t = r.table(key, v, ("n_nominal", "seed_offset", "persistence", "false_alarm", "margin",
                         "drift_step"))
    b = CalibrationSettings()
    return CalibrationSettings(
        n_nominal=r.integer(f"{key}.n_nominal", t.get("n_nominal", b.n_nominal), 1),
        seed_offset=r.integer(f"{key}.seed_offset", t.get("seed_offset", b.seed_offset), 0),
        persistence=r.integer(f"{key}.persistence", t.get("persistence", b.persistence), 1),
        false_alarm=r.number(f"{key}.false_alarm", t.get("false_alarm", b.false_alarm),
                             "a number in (0, 1)", lambda x: 0 < x < 1),
        margin=r.number(f"{key}.margin", t.get("margin", b.margin), "a number >= 1",
                        lambda x: x >= 1),
        drift_step=r.positive(f"{key}.drift_step", t.get("drift_step", b.drift_step)),
    )


def _noise(r: _Reader, v: Any) -> NoiseRule:
    key = "campaign.noise"
    t = r.table(key, v, ("share", "units", "sensors"))
    b = NoiseRule()
    share = r.nonneg(f"{key}.share", t.get("share", b.share))
    units: dict[str, tuple[str, float]] = dict(b.units)
    if "units" in t:
        units = {}
        for unit, rule in r.table(f"{key}.units", t["units"], tuple(t["units"])).items():
            k = f"{key}.units.{unit}"
            rt = r.table(k, rule, ("share", "absolute"))
            if len(rt) != 1:
                raise r.fail(k, "expected one of share or absolute")
            (kind, val), = rt.items()
            units[unit.replace(" ", "")] = (kind, r.nonneg(f"{k}.{kind}", val))
    sensors: dict[str, float] = {}
    if "sensors" in t:
        for name, val in r.table(f"{key}.sensors", t["sensors"], tuple(t["sensors"])).items():
            sensors[name] = r.nonneg(f"{key}.sensors.{name}", val)
    return NoiseRule(share, MappingProxyType(units), MappingProxyType(sensors))


def _double_faults(r: _Reader, v: Any) -> tuple[tuple[str, str], ...]:
    out: list[tuple[str, str]] = []
    for i, pair in enumerate(r.array("campaign.double_faults", v)):
        k = f"campaign.double_faults[{i}]"
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(isinstance(f, str) and f for f in pair) or pair[0] == pair[1]):
            raise r.fail(k, f"expected a pair of two different fault names, got {_show(pair)}")
        out.append((pair[0], pair[1]))
    return tuple(out)


def _parse(data: Any, where: str, base_dir: Path) -> CampaignSpec:
    r = _Reader(where)
    for k in data:
        if k != "campaign":
            raise r.fail(k, "unknown key; expected campaign")
    top = data
    if "campaign" not in top:
        raise CampaignError(f"{where}: campaign: missing; expected a [campaign] table")
    c = r.table("campaign", top["campaign"], _TOP)
    g = generic_spec()
    if "description" in c:
        r.string("campaign.description", c["description"])
    faults = None
    if "faults" in c:
        faults = Path(os.path.normpath(base_dir / r.string("campaign.faults", c["faults"])))
    load_parameter = None
    if "load_parameter" in c:
        load_parameter = r.string("campaign.load_parameter", c["load_parameter"])
    profiles: dict[str, float] = dict(g.profiles)
    if "profiles" in c:
        pt = r.table("campaign.profiles", c["profiles"], tuple(c["profiles"]))
        if not pt:
            raise r.fail("campaign.profiles", "expected at least one profile")
        profiles = {name: r.nonneg(f"campaign.profiles.{name}", t0) for name, t0 in pt.items()}
    ops = g.operating_points
    if "operating_points" in c:
        ops = _operating_points(r, "campaign.operating_points", c["operating_points"],
                                profiles, load_parameter)
    else:
        _operating_points(r, "campaign.operating_points",
                          [{"name": op.name, "profile": op.profile} for op in ops],
                          profiles, load_parameter)
    window = _window(r, c.get("window", {}))
    onset = r.number("campaign.onset", c.get("onset", g.onset),
                     f"a number in [0, {window.duration:g}) (the window length)",
                     lambda x: 0 <= x < window.duration)
    ho = r.table("campaign.held_out", c.get("held_out", {}),
                 ("seed_offset", "severities", "scenario_share", "operating_points"))
    severities = ho.get("severities", "midpoints")
    if severities not in ("midpoints", "trained"):
        raise r.fail("campaign.held_out.severities",
                     f"expected 'midpoints' or 'trained', got {_show(severities)}")
    held_out = HeldOut(
        seed_offset=r.integer("campaign.held_out.seed_offset", ho.get("seed_offset", 1), 0),
        severities=severities,
        scenario_share=r.positive("campaign.held_out.scenario_share",
                                  ho.get("scenario_share", 0.4)),
        operating_points=_operating_points(
            r, "campaign.held_out.operating_points", ho["operating_points"], profiles,
            load_parameter) if "operating_points" in ho else ops,
    )
    rep = r.table("campaign.report", c.get("report", {}), ("example_components",))
    components = tuple(r.string(f"campaign.report.example_components[{i}]", x) for i, x in
                       enumerate(r.array("campaign.report.example_components",
                                         rep.get("example_components", []))))
    return CampaignSpec(
        source=where,
        profiles=MappingProxyType(profiles),
        operating_points=ops,
        load_parameter=load_parameter,
        window=window,
        calibration=_calibration(r, c.get("calibration", {})),
        noise=_noise(r, c.get("noise", {})),
        nominal_share=r.number("campaign.nominal_share", c.get("nominal_share",
                                                               g.nominal_share),
                               "a number in [0, 1)", lambda x: 0 <= x < 1),
        severity_levels=r.integer("campaign.severity_levels",
                                  c.get("severity_levels", g.severity_levels), 1),
        onset=onset,
        scenarios=r.integer("campaign.scenarios", c.get("scenarios", g.scenarios), 10),
        double_faults=_double_faults(r, c.get("double_faults", [])),
        held_out=held_out,
        report=ReportSettings(components),
        faults=faults,
    )


def load_campaign_spec(path: str | os.PathLike[str]) -> CampaignSpec:
    """Read and validate a campaign specification file (not yet against a model).

    Parameters
    ----------
    path : str or path-like
        The TOML file.

    Returns
    -------
    CampaignSpec
        The frozen specification.

    Raises
    ------
    CampaignError
        One line naming the file and the key path: an unknown key, a wrong type or a bad
        value, or a file that cannot be read or is not TOML.

    Examples
    --------
    >>> from bg_core.io import DATA_DIR
    >>> spec = load_campaign_spec(DATA_DIR / "campaigns" / "dc_motor.toml")
    >>> spec.window.n_points, spec.load_parameter
    (501, None)
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise CampaignError(f"{p}: cannot read the campaign specification "
                            f"({err.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"{p}: not a TOML file ({err})") from None
    return _parse(data, str(p), p.parent)


def spec_path_for_model(model_path: str | os.PathLike[str]) -> Path:
    """Where the shipped campaign specification of a model file would be.

    Parameters
    ----------
    model_path : str or path-like
        The model file: its stem names the specification.

    Returns
    -------
    pathlib.Path
        ``DATA_DIR / "campaigns" / "<stem>.toml"`` (may not exist).

    Examples
    --------
    >>> spec_path_for_model("models/dc_motor.toml").name
    'dc_motor.toml'
    """
    from bg_core.io import DATA_DIR

    return DATA_DIR / "campaigns" / f"{Path(model_path).stem}.toml"


def spec_for_model(model_path: str | os.PathLike[str]) -> CampaignSpec:
    """The campaign specification of a model file: the shipped one, else the generic one.

    Parameters
    ----------
    model_path : str or path-like
        The model file (found by its stem, never by the model's name).

    Returns
    -------
    CampaignSpec
        :func:`load_campaign_spec` of :func:`spec_path_for_model`, or
        :func:`generic_spec` when there is no such file.

    Raises
    ------
    CampaignError
        On a malformed specification file.

    Examples
    --------
    >>> spec_for_model("/elsewhere/my_model.toml").source
    '<generic>'
    """
    path = spec_path_for_model(model_path)
    return load_campaign_spec(path) if path.is_file() else generic_spec()


def check_spec(spec: CampaignSpec, bg: Any, model_path: str | os.PathLike[str],
               catalogue: Any = None, catalogue_path: str | os.PathLike[str] | None = None
               ) -> CampaignSpec:
    """Validate a specification against its model (and fault catalogue).

    Parameters
    ----------
    spec : CampaignSpec
        The specification.
    bg : bg_core.graph.BondGraph
        The model.
    model_path : str or path-like
        Its file (named in errors).
    catalogue : FaultCatalogue, optional
        The fault catalogue of the campaign.
    catalogue_path : str or path-like, optional
        Its file (named in errors).

    Returns
    -------
    CampaignSpec
        ``spec`` unchanged.

    Raises
    ------
    CampaignError
        One line naming the specification and the model or catalogue file: a load
        parameter the model lacks, a noise entry for an unknown sensor, a double fault or
        example component the catalogue lacks.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR, load_model
    >>> path = MODEL_DIR / "dc_motor.toml"
    >>> check_spec(generic_spec(), load_model(path), path) == generic_spec()
    True
    """
    where = spec.source
    if spec.load_parameter is not None and spec.load_parameter not in bg.parameters:
        raise CampaignError(f"{where}: campaign.load_parameter: model {model_path} has no "
                            f"parameter {spec.load_parameter!r}")
    for name in spec.noise.sensors:
        if name not in bg.sensors:
            raise CampaignError(f"{where}: campaign.noise.sensors.{name}: model {model_path} "
                                f"has no sensor {name!r}; expected one of "
                                f"{', '.join(sorted(bg.sensors))}")
    if catalogue is None:
        return spec
    faults = {f.name for f in catalogue.faults}
    for i, pair in enumerate(spec.double_faults):
        for name in pair:
            if name not in faults:
                raise CampaignError(f"{where}: campaign.double_faults[{i}]: fault {name!r} is "
                                    f"not in the catalogue {catalogue_path}")
    for i, comp in enumerate(spec.report.example_components):
        if comp not in catalogue.components:
            raise CampaignError(f"{where}: campaign.report.example_components[{i}]: "
                                f"component {comp!r} is not in the catalogue "
                                f"{catalogue_path}")
    return spec
