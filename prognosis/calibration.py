"""The calibration of a campaign evaluator: thresholds, deviation bands, start states.

:class:`Calibration` is what :func:`prognosis.evaluator.calibrate` measures on nominal
Monte Carlo runs and what every scenario of a campaign (training or held out) is judged
by; :class:`Reference` is one operating point's start state and the nominal mean and RMS
of each model output.  Both are frozen values with a JSON round trip
(:meth:`Calibration.to_dict`, :meth:`Calibration.from_dict`), stored in a campaign's
``campaign.json`` through the evaluator's record.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from prognosis.exceptions import CampaignError

__all__ = ["FORMAT_VERSION", "Reference", "Calibration", "reference_key"]

_FORMAT = "bg-prognosis calibration"
#: Version of the calibration's JSON format (also the evaluator record's version).
FORMAT_VERSION = 1


# --------------------------------------------------------------------------- values


def reference_key(profile: str, load_factor: float) -> str:
    """The key of one operating point's reference in :attr:`Calibration.references`.

    Parameters
    ----------
    profile : str
        Profile name.
    load_factor : float
        Load factor.

    Returns
    -------
    str
        ``"<profile>@<load factor>"``.

    Examples
    --------
    >>> reference_key("cruise", 1)
    'cruise@1.0'
    """
    return f"{profile}@{float(load_factor)!r}"


@dataclass(frozen=True, slots=True)
class Reference:
    """The nominal reference of one (profile, load factor): start state, output means.

    Parameters
    ----------
    profile : str
        Profile name.
    load_factor : float
        Load factor.
    x0 : tuple of float
        State at the window start, in model state order.
    mean : mapping of str to float
        Mean of each model output over the window after the settle time.
    scale : mapping of str to float
        RMS of each model output over the same samples (floored at 1e-12).

    Examples
    --------
    >>> r = Reference("nominal", 1.0, (0.0,), {"y": 1.0}, {"y": 1.0})
    >>> Reference.from_dict(r.to_dict()) == r
    True
    """

    profile: str
    load_factor: float
    x0: tuple[float, ...]
    mean: Mapping[str, float]
    scale: Mapping[str, float]

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-able dict.

        Returns
        -------
        dict
            The fields.

        Examples
        --------
        >>> Reference("nominal", 1.0, (), {}, {}).to_dict()["profile"]
        'nominal'
        """
        return {
            "profile": self.profile,
            "load_factor": float(self.load_factor),
            "x0": [float(v) for v in self.x0],
            "mean": {k: float(v) for k, v in self.mean.items()},
            "scale": {k: float(v) for k, v in self.scale.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Reference:
        """Rebuild from :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        Reference
            The reference.

        Raises
        ------
        CampaignError
            If a key is missing.

        Examples
        --------
        >>> Reference.from_dict({"profile": "p", "load_factor": 1, "x0": [], "mean": {},
        ...                      "scale": {}}).load_factor
        1.0
        """
        try:
            return cls(
                str(data["profile"]),
                float(data["load_factor"]),
                tuple(float(v) for v in data["x0"]),
                {str(k): float(v) for k, v in data["mean"].items()},
                {str(k): float(v) for k, v in data["scale"].items()},
            )
        except (KeyError, TypeError, ValueError) as err:
            raise CampaignError(f"calibration reference: malformed entry ({err})") from err


@dataclass(frozen=True)
class Calibration:
    """Thresholds, deviation bands and references of one model and evaluation setting.

    Build it with :func:`prognosis.evaluator.calibrate`; store it with :meth:`to_dict`
    (JSON-able), read it back with :meth:`from_dict`.

    Parameters
    ----------
    model : str
        Model name.
    model_sha256 : str
        Hash of the model file it was calibrated on.
    residuals : tuple of str
        ARR names, in evaluation order.
    sensors : tuple of str
        Sensor (measured) names, sorted.
    outputs : tuple of str
        Model outputs (not measured) whose deviation is reported.
    profiles : mapping of str to float
        Window start per profile (the calibrated ones).
    duration : float
        Window length, s.
    n_points : int
        Samples per window (uniform, both ends included).
    settle : float
        Seconds after the window start before samples count.
    persistence : int
        Consecutive samples above the threshold that raise an alarm.
    false_alarm : float
        Target per-scenario false-alarm probability of each residual.
    margin : float
        Factor on the quantile (thresholds) and on the band half-width.
    drift_step : float
        Step of the parameter-drift staircase, s.
    load_parameter : str or None
        The parameter the load factor scales (None: the model has none).
    thresholds : mapping of str to mapping of str to float
        Profile -> residual -> threshold.
    bands : mapping of str to mapping of str to tuple of float
        Profile -> output -> ``(lo, hi)`` of the normal deviation.
    references : mapping of str to Reference
        ``"profile@load"`` -> reference.
    n_nominal : int
        Nominal scenarios per operating point used.
    sensor_noise : mapping of str to float
        Noise standard deviations used in the calibration (sensor units).

    Examples
    --------
    >>> c = Calibration("m", "", ("r",), ("y",), (), {"nominal": 0.0}, 1.0, 11, 0.1, 2,
    ...                 0.01, 1.2, 0.05, None, {"nominal": {"r": 1.0}}, {"nominal": {}},
    ...                 {}, 8, {"y": 0.0})
    >>> Calibration.from_dict(c.to_dict()) == c
    True
    """

    model: str
    model_sha256: str
    residuals: tuple[str, ...]
    sensors: tuple[str, ...]
    outputs: tuple[str, ...]
    profiles: Mapping[str, float]
    duration: float
    n_points: int
    settle: float
    persistence: int
    false_alarm: float
    margin: float
    drift_step: float
    load_parameter: str | None
    thresholds: Mapping[str, Mapping[str, float]]
    bands: Mapping[str, Mapping[str, tuple[float, float]]]
    references: Mapping[str, Reference]
    n_nominal: int
    sensor_noise: Mapping[str, float]

    def to_dict(self) -> dict[str, Any]:
        """Return the calibration as a JSON-able dict.

        Returns
        -------
        dict
            Every field; references as dicts.

        Examples
        --------
        >>> from prognosis.evaluator import Calibration
        >>> Calibration.to_dict.__name__
        'to_dict'
        """
        return {
            "format": _FORMAT,
            "format_version": FORMAT_VERSION,
            "model": self.model,
            "model_sha256": self.model_sha256,
            "residuals": list(self.residuals),
            "sensors": list(self.sensors),
            "outputs": list(self.outputs),
            "profiles": {k: float(v) for k, v in self.profiles.items()},
            "duration": float(self.duration),
            "n_points": int(self.n_points),
            "settle": float(self.settle),
            "persistence": int(self.persistence),
            "false_alarm": float(self.false_alarm),
            "margin": float(self.margin),
            "drift_step": float(self.drift_step),
            "load_parameter": self.load_parameter,
            "thresholds": {p: {r: float(v) for r, v in th.items()}
                           for p, th in self.thresholds.items()},
            "bands": {p: {v: [float(lo), float(hi)] for v, (lo, hi) in b.items()}
                      for p, b in self.bands.items()},
            "references": {k: r.to_dict() for k, r in self.references.items()},
            "n_nominal": int(self.n_nominal),
            "sensor_noise": {k: float(v) for k, v in self.sensor_noise.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Calibration:
        """Rebuild a calibration from :meth:`to_dict` (for example read from JSON).

        Parameters
        ----------
        data : mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        Calibration
            An equal calibration.

        Raises
        ------
        CampaignError
            If the data are not a calibration of this format, or a key is missing.

        Examples
        --------
        >>> try:
        ...     Calibration.from_dict({"format": "x"})
        ... except CampaignError as err:
        ...     print(err)
        calibration: expected format 'bg-prognosis calibration' version 1, found 'x' version None
        """
        if data.get("format") != _FORMAT or data.get("format_version") != FORMAT_VERSION:
            raise CampaignError(
                f"calibration: expected format {_FORMAT!r} version {FORMAT_VERSION}, found "
                f"{data.get('format')!r} version {data.get('format_version')!r}"
            )
        try:
            return cls(
                model=str(data["model"]),
                model_sha256=str(data["model_sha256"]),
                residuals=tuple(data["residuals"]),
                sensors=tuple(data["sensors"]),
                outputs=tuple(data["outputs"]),
                profiles={str(k): float(v) for k, v in data["profiles"].items()},
                duration=float(data["duration"]),
                n_points=int(data["n_points"]),
                settle=float(data["settle"]),
                persistence=int(data["persistence"]),
                false_alarm=float(data["false_alarm"]),
                margin=float(data["margin"]),
                drift_step=float(data["drift_step"]),
                load_parameter=data["load_parameter"],
                thresholds={p: {r: float(v) for r, v in th.items()}
                            for p, th in data["thresholds"].items()},
                bands={p: {v: (float(b[0]), float(b[1])) for v, b in bs.items()}
                       for p, bs in data["bands"].items()},
                references={k: Reference.from_dict(r) for k, r in data["references"].items()},
                n_nominal=int(data["n_nominal"]),
                sensor_noise={str(k): float(v) for k, v in data["sensor_noise"].items()},
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise CampaignError(f"calibration: malformed data ({type(err).__name__}: {err})"
                                ) from err
