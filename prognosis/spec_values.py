"""The frozen values of a campaign specification (:mod:`prognosis.campaign_spec` reads them).

:class:`CampaignSpec` and its nested values say what a model's campaigns are; every
field has the generic default, so :func:`generic_spec` is the specification of a model
without a campaign file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from prognosis.campaign import OperatingPoint

__all__ = [
    "Window",
    "CalibrationSettings",
    "NoiseRule",
    "HeldOut",
    "ReportSettings",
    "CampaignSpec",
    "generic_spec",
]

#: Generic noise rule per sensor unit: phase voltages are sensed per PWM period by the
#: inverter's own measurement (far less noisy than a sampled current), rotational speeds
#: by an encoder, the train speed by a Doppler radar's resolution.
_UNIT_NOISE: Mapping[str, tuple[str, float]] = {
    "V": ("share", 0.001),
    "rad/s": ("absolute", 0.05),
    "m/s": ("absolute", 0.002),
}


@dataclass(frozen=True, slots=True)
class Window:
    """The simulated window of every scenario.

    Parameters
    ----------
    duration : float
        Window length, s.
    n_points : int
        Samples per window (end points included).
    settle : float
        Seconds after the window start before samples count.
    method : {"dopri5", "rodas4", "auto"}
        Integration method of the compiled batch engine for the calibration and every
        scenario: explicit Dormand-Prince (fastest on non-stiff windows), the implicit
        Rosenbrock RODAS4 (stiff models), or a choice per batch.

    Examples
    --------
    >>> Window().n_points, Window().method
    (501, 'dopri5')
    """

    duration: float = 0.5
    n_points: int = 501
    settle: float = 0.05
    method: str = "dopri5"


@dataclass(frozen=True, slots=True)
class CalibrationSettings:
    """How the thresholds and deviation bands of a campaign are calibrated.

    Parameters
    ----------
    n_nominal : int
        Nominal calibration scenarios per operating point.
    seed_offset : int
        The calibration seed is the campaign seed plus this.
    persistence : int
        Consecutive samples above threshold that raise an alarm.
    false_alarm : float
        Target per-scenario false-alarm probability per residual.
    margin : float
        Factor >= 1 on the quantile and the band half-width.
    drift_step : float
        Step of the parameter-drift staircase, s.

    Examples
    --------
    >>> CalibrationSettings().seed_offset
    1000003
    """

    n_nominal: int = 32
    seed_offset: int = 1_000_003
    persistence: int = 3
    false_alarm: float = 0.01
    margin: float = 1.2
    drift_step: float = 0.05


@dataclass(frozen=True, slots=True)
class NoiseRule:
    """The rule that gives each sensor's white measurement noise (standard deviation).

    A sensor in ``sensors`` gets that value; otherwise its unit's entry in ``units``
    (``("absolute", sd)`` or ``("share", s)``: ``s`` times the largest absolute nominal
    reading over the reference windows); otherwise ``share`` of that reading.  Shares
    are rounded to three significant digits.

    Parameters
    ----------
    share : float
        Default share of the largest reading.
    units : mapping of str to (str, float)
        Per unit (spaces removed): ``("absolute", sd)`` or ``("share", s)``.
    sensors : mapping of str to float
        Explicit standard deviations per sensor.

    Examples
    --------
    >>> NoiseRule().units["rad/s"]
    ('absolute', 0.05)
    """

    share: float = 0.005
    units: Mapping[str, tuple[str, float]] = field(
        default_factory=lambda: MappingProxyType(dict(_UNIT_NOISE)))
    sensors: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    def needs_readings(self, sensors: Mapping[str, str]) -> bool:
        """Whether any of the sensors needs the nominal readings (a share rule).

        Parameters
        ----------
        sensors : mapping of str to str
            Sensor name to unit.

        Returns
        -------
        bool
            True when some sensor's value is a share of its largest reading.

        Examples
        --------
        >>> NoiseRule().needs_readings({"w": "rad/s"})
        False
        """
        return any(self._rule(n, u)[0] == "share" for n, u in sensors.items())

    def _rule(self, name: str, unit: str) -> tuple[str, float]:
        if name in self.sensors:
            return ("absolute", float(self.sensors[name]))
        return self.units.get(unit.replace(" ", ""), ("share", self.share))

    def value(self, name: str, unit: str, peak: float) -> float:
        """The standard deviation of one sensor.

        Parameters
        ----------
        name : str
            Sensor name.
        unit : str
            Its unit.
        peak : float
            Largest absolute nominal reading (used by share rules).

        Returns
        -------
        float
            Standard deviation in sensor units.

        Examples
        --------
        >>> NoiseRule().value("i_a", "A", 12.0)
        0.06
        """
        kind, v = self._rule(name, unit)
        if kind == "absolute":
            return v
        return float(f"{v * max(float(peak), 1e-9):.3g}")


@dataclass(frozen=True, slots=True)
class HeldOut:
    """The held-out variant of the main job's training campaign.

    Parameters
    ----------
    seed_offset : int
        Held-out seed = training seed + this.
    severities : {"midpoints", "trained"}
        ``"midpoints"``: the ``levels - 1`` severities halfway between the trained ones;
        ``"trained"``: the trained severities.
    scenario_share : float
        Held-out campaign size relative to the training size (at least 10 scenarios).
    operating_points : tuple of OperatingPoint
        Operating points of calibrated profiles (usually other loads).

    Examples
    --------
    >>> HeldOut().severities
    'midpoints'
    """

    seed_offset: int = 1
    severities: str = "midpoints"
    scenario_share: float = 0.4
    operating_points: tuple[OperatingPoint, ...] = (OperatingPoint(),)


@dataclass(frozen=True, slots=True)
class ReportSettings:
    """What the main job's summary shows.

    Parameters
    ----------
    example_components : tuple of str
        Components whose commonest alarm pattern is the summary's example, first present
        first (none: the commonest pattern of any faulty scenario).

    Examples
    --------
    >>> ReportSettings().example_components
    ()
    """

    example_components: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """What a model's campaigns are (see the module docstring for the file format).

    Parameters
    ----------
    source : str
        The file it was read from (``"<generic>"`` for :func:`generic_spec`).
    profiles : mapping of str to float
        Window start per profile, s of model time.
    operating_points : tuple of OperatingPoint
        Training operating points.
    load_parameter : str or None
        The parameter a load factor multiplies.
    window : Window
        Window length, sampling and settle time.
    calibration : CalibrationSettings
        Calibration settings.
    noise : NoiseRule
        Sensor-noise rule.
    nominal_share : float
        Fraction of nominal scenarios in the main job's campaigns.
    severity_levels : int
        Severity levels per fault of a training campaign.
    onset : float
        Fault onset, s after the window start.
    scenarios : int
        Training campaign size of the main job.
    double_faults : tuple of (str, str)
        Catalogue fault pairs of the main job's campaigns.
    held_out : HeldOut
        The held-out variant.
    report : ReportSettings
        Report settings.
    faults : pathlib.Path or None
        Default fault catalogue.

    Examples
    --------
    >>> generic_spec().operating_points
    (OperatingPoint(name='nominal', load_factor=1.0, profile='nominal'),)
    """

    source: str = "<generic>"
    profiles: Mapping[str, float] = field(
        default_factory=lambda: MappingProxyType({"nominal": 0.0}))
    operating_points: tuple[OperatingPoint, ...] = (OperatingPoint(),)
    load_parameter: str | None = None
    window: Window = Window()
    calibration: CalibrationSettings = CalibrationSettings()
    noise: NoiseRule = NoiseRule()
    nominal_share: float = 0.15
    severity_levels: int = 3
    onset: float = 0.1
    scenarios: int = 12000
    double_faults: tuple[tuple[str, str], ...] = ()
    held_out: HeldOut = HeldOut()
    report: ReportSettings = ReportSettings()
    faults: Path | None = None

    @property
    def needs_start_states(self) -> bool:
        """Whether some operating point's window starts after t = 0.

        Returns
        -------
        bool
            True when reference start-ups from standstill are needed.

        Examples
        --------
        >>> generic_spec().needs_start_states
        False
        """
        ops = (*self.operating_points, *self.held_out.operating_points)
        return any(self.profiles[op.profile] > 0 for op in ops)


def generic_spec() -> CampaignSpec:
    """The specification of a model without a campaign file.

    One operating point (``nominal``: the model's run from t = 0, load factor 1), no load
    parameter, a 0.5 s window of 501 samples, the generic noise rule, 15 % nominal
    scenarios, three severity levels, no double faults, a held-out campaign at the
    midpoint severities of 40 % of the training size, and no preferred example component.

    Returns
    -------
    CampaignSpec
        The generic specification.

    Examples
    --------
    >>> generic_spec().window.duration
    0.5
    """
    return CampaignSpec()
