"""Degradation laws as values: parameter drift with operating time or distance; validation.

A degradation law says how a health parameter theta (a resistance, a friction coefficient,
a wheel radius) drifts towards its functional limit, the failure threshold theta_f:

=================  ==================================================  =====================
law                path                                                rate unit
=================  ==================================================  =====================
``linear``         theta(t) = theta_0 + a t                            theta per ``per``
``exponential``    theta(t) = theta_0 exp(b t)                         1 per ``per``
``random-walk``    d theta = a dt + D dW (Brownian motion with drift)  theta per ``per``
=================  ==================================================  =====================

The rate (a or b) is random from unit to unit, drawn from a :data:`RateDistribution`;
``D`` (``diffusion``, theta per square root of ``per``) is the random-walk's step spread.
Time ``t`` is operating time or distance in the unit ``per`` (``"hour"``, ``"day"`` or
``"km"``).  Failure is the first time theta reaches theta_f from the side it starts on
(``direction``, ``"rising"`` or ``"falling"``; when not given it is inferred at use from
the current value: below the threshold means rising).

The fault catalogue writes a law as an inline TOML table, parsed by
:func:`parse_degradation`::

    degradation = { law = "linear", rate = [1e-6, 3e-6], per = "hour",
                    threshold = 0.25, source = "assumption" }

Keys (all others are errors):

``law`` (required)
    ``"linear"``, ``"exponential"`` or ``"random-walk"``.
``rate`` (required)
    a number (a fixed rate); ``[lo, hi]`` (uniform between, ``lo <= hi``); or a table
    ``{dist = "uniform", lo = .., hi = ..}``, ``{dist = "normal", mean = .., sd = ..}``
    (``sd >= 0``) or ``{dist = "lognormal", median = .., sigma = ..}`` (log of the rate's
    magnitude normal with median ``|median|`` and standard deviation ``sigma > 0``; a
    negative ``median`` gives a negative rate, for a falling parameter).
``per`` (required)
    ``"hour"``, ``"day"`` or ``"km"``.
``threshold`` (required)
    theta_f, a finite number on the scale of theta.
``source`` (required)
    where the law comes from (authors, title, year), or the word ``"assumption"``.
``direction`` (optional)
    ``"rising"`` or ``"falling"``.
``diffusion`` (``random-walk`` only, required there)
    D >= 0.

References
----------
.. [1] M.S. Jha, G. Dauphin-Tanguy, B. Ould-Bouamama, "Particle filter based hybrid
   prognostics for health monitoring of uncertain systems in bond graph framework",
   Mechanical Systems and Signal Processing 75 (2016) 301-329,
   doi:10.1016/j.ymssp.2016.01.010.
.. [2] J.Z. Sikorska, M. Hodkiewicz, L. Ma, "Prognostic modelling options for remaining
   useful life estimation by industry", Mechanical Systems and Signal Processing 25(5)
   (2011) 1803-1836, doi:10.1016/j.ymssp.2010.11.018.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from prognosis.exceptions import CatalogueError

__all__ = [
    "LAWS",
    "UNITS",
    "DegradationSpecError",
    "FixedRate",
    "UniformRate",
    "NormalRate",
    "LognormalRate",
    "RateDistribution",
    "DegradationLaw",
    "parse_degradation",
    "parse_rate",
    "resolve_direction",
    "degradation_paths",
    "time_to_threshold",
]

#: The supported laws.
LAWS = ("linear", "exponential", "random-walk")
#: The units of operating time or distance a rate may be given per.
UNITS = ("hour", "day", "km")

_KEYS = ("law", "rate", "per", "threshold", "source", "direction", "diffusion")
_DIRECTIONS = ("rising", "falling")


class DegradationSpecError(CatalogueError):
    """A degradation law is malformed; the message names the key and what was expected."""


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _finite(value: object, where: str, *, low: float | None = None,
            strict: bool = False) -> float:
    """``value`` as a finite float, or a one-line error naming ``where``."""
    if not _number(value) or not math.isfinite(float(value)):  # type: ignore[arg-type]
        raise DegradationSpecError(f"{where}: expected a finite number, found {value!r}")
    x = float(value)  # type: ignore[arg-type]
    if low is not None and (x <= low if strict else x < low):
        rel = ">" if strict else ">="
        raise DegradationSpecError(f"{where}: expected a number {rel} {low:g}, found {x:g}")
    return x


@dataclass(frozen=True, slots=True)
class FixedRate:
    """A rate known exactly.

    Parameters
    ----------
    value : float
        The rate.

    Examples
    --------
    >>> FixedRate(2.0).moments()
    (2.0, 0.0)

    References
    ----------
    .. [1] Sikorska, Hodkiewicz, Ma, "Prognostic modelling options for remaining useful
       life estimation by industry", MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """

    value: float

    def __post_init__(self) -> None:
        _finite(self.value, "rate")

    def moments(self) -> tuple[float, float]:
        """The mean and standard deviation of the rate (0)."""
        return float(self.value), 0.0

    def sample(self, size: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        """Draw rates of shape ``size`` with the generator ``rng``."""
        return np.full(size, float(self.value))


@dataclass(frozen=True, slots=True)
class UniformRate:
    """A rate uniform between ``lo`` and ``hi``.

    Parameters
    ----------
    lo, hi : float
        The bounds, ``lo <= hi``.

    Raises
    ------
    DegradationSpecError
        If ``lo > hi`` or a bound is not finite.

    Examples
    --------
    >>> UniformRate(1.0, 3.0).moments()[0]
    2.0

    References
    ----------
    .. [1] Sikorska, Hodkiewicz, Ma, "Prognostic modelling options for remaining useful
       life estimation by industry", MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo, hi = _finite(self.lo, "rate lo"), _finite(self.hi, "rate hi")
        if lo > hi:
            raise DegradationSpecError(f"rate: expected lo <= hi, found lo={lo:g} > hi={hi:g}")

    def moments(self) -> tuple[float, float]:
        """The mean and standard deviation of the rate."""
        return 0.5 * (self.lo + self.hi), (self.hi - self.lo) / math.sqrt(12.0)

    def sample(self, size: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        """Draw rates of shape ``size`` with the generator ``rng``."""
        return rng.uniform(self.lo, self.hi, size)


@dataclass(frozen=True, slots=True)
class NormalRate:
    """A normally distributed rate.

    Parameters
    ----------
    mean : float
        The mean.
    sd : float
        The standard deviation, at least 0.

    Raises
    ------
    DegradationSpecError
        If ``sd < 0`` or a parameter is not finite.

    Examples
    --------
    >>> NormalRate(2.0, 0.1).moments()
    (2.0, 0.1)

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """

    mean: float
    sd: float

    def __post_init__(self) -> None:
        _finite(self.mean, "rate mean")
        _finite(self.sd, "rate sd", low=0.0)

    def moments(self) -> tuple[float, float]:
        """The mean and standard deviation of the rate."""
        return float(self.mean), float(self.sd)

    def sample(self, size: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        """Draw rates of shape ``size`` with the generator ``rng``."""
        return rng.normal(self.mean, self.sd, size)


@dataclass(frozen=True, slots=True)
class LognormalRate:
    """A rate whose magnitude is lognormal: ``log|rate| ~ N(log|median|, sigma^2)``.

    Parameters
    ----------
    median : float
        The median rate, not 0; a negative median gives negative rates.
    sigma : float
        Standard deviation of the log of the magnitude, above 0.

    Raises
    ------
    DegradationSpecError
        If ``median == 0`` or ``sigma <= 0``.

    Examples
    --------
    >>> round(LognormalRate(1.0, 0.5).moments()[0], 4)
    1.1331

    References
    ----------
    .. [1] Sikorska, Hodkiewicz, Ma, "Prognostic modelling options for remaining useful
       life estimation by industry", MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """

    median: float
    sigma: float

    def __post_init__(self) -> None:
        if _finite(self.median, "rate median") == 0.0:
            raise DegradationSpecError("rate median: expected a non-zero number, found 0")
        _finite(self.sigma, "rate sigma", low=0.0, strict=True)

    def moments(self) -> tuple[float, float]:
        """The mean and standard deviation of the rate."""
        s2 = self.sigma**2
        return (float(self.median) * math.exp(0.5 * s2),
                abs(float(self.median)) * math.sqrt((math.exp(s2) - 1.0) * math.exp(s2)))

    def sample(self, size: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        """Draw rates of shape ``size`` with the generator ``rng``."""
        m = float(self.median)
        return math.copysign(1.0, m) * rng.lognormal(math.log(abs(m)), self.sigma, size)


#: The rate distributions a law may carry.
RateDistribution = FixedRate | UniformRate | NormalRate | LognormalRate


@dataclass(frozen=True, slots=True)
class DegradationLaw:
    """A degradation law: how a parameter drifts to its failure threshold.

    Parameters
    ----------
    law : {"linear", "exponential", "random-walk"}
        The path (module docstring).
    rate : RateDistribution
        The unit-to-unit distribution of the rate.
    per : {"hour", "day", "km"}
        The unit of operating time or distance of the rate (and of the times the RUL
        estimators take).
    threshold : float
        The failure threshold theta_f (functional limit), on theta's scale.
    source : str
        Where the law comes from, or ``"assumption"``.
    direction : {"rising", "falling"} or None
        Side of the threshold failure is approached from; None infers it at use.
    diffusion : float
        The random-walk step spread D (theta per square root of ``per``); 0 for the
        other laws.

    Raises
    ------
    DegradationSpecError
        If a field is out of its domain.

    Examples
    --------
    >>> law = DegradationLaw("linear", NormalRate(0.01, 0.001), "hour", 2.0, "assumption")
    >>> law.is_linear_gaussian()
    True

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """

    law: Literal["linear", "exponential", "random-walk"]
    rate: RateDistribution
    per: Literal["hour", "day", "km"]
    threshold: float
    source: str
    direction: Literal["rising", "falling"] | None = None
    diffusion: float = 0.0

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise DegradationSpecError(f"law: expected one of {', '.join(LAWS)}, "
                                       f"found {self.law!r}")
        if not isinstance(self.rate, FixedRate | UniformRate | NormalRate | LognormalRate):
            raise DegradationSpecError(f"rate: expected a rate distribution, found {self.rate!r}")
        if self.per not in UNITS:
            raise DegradationSpecError(f"per: expected one of {', '.join(UNITS)}, "
                                       f"found {self.per!r}")
        _finite(self.threshold, "threshold")
        if not isinstance(self.source, str) or not self.source.strip():
            raise DegradationSpecError(f"source: expected a citation or the word "
                                       f"'assumption', found {self.source!r}")
        if self.direction is not None and self.direction not in _DIRECTIONS:
            raise DegradationSpecError(f"direction: expected rising or falling, "
                                       f"found {self.direction!r}")
        _finite(self.diffusion, "diffusion", low=0.0)
        if self.law != "random-walk" and self.diffusion != 0.0:
            raise DegradationSpecError(f"diffusion: only the random-walk law has one, "
                                       f"found {self.diffusion:g} on law {self.law!r}")

    def is_linear_gaussian(self) -> bool:
        """Whether the law is linear-Gaussian (a Kalman filter is exact for it).

        Returns
        -------
        bool
            True for the linear and random-walk laws with a fixed or normal rate.
        """
        return self.law in ("linear", "random-walk") and isinstance(
            self.rate, FixedRate | NormalRate)


def parse_rate(raw: object, where: str) -> RateDistribution:
    """Parse the ``rate`` of a degradation table.

    Parameters
    ----------
    raw : object
        A number, ``[lo, hi]`` or a table with ``dist`` (module docstring).
    where : str
        Where the value sits, for messages (``"data/faults/x.toml: faults.f.degradation.rate"``).

    Returns
    -------
    RateDistribution
        The distribution.

    Raises
    ------
    DegradationSpecError
        One line naming ``where`` and what was expected.

    Examples
    --------
    >>> parse_rate([1.0, 2.0], "rate")
    UniformRate(lo=1.0, hi=2.0)
    >>> parse_rate({"dist": "normal", "mean": 1.0, "sd": 0.1}, "rate")
    NormalRate(mean=1.0, sd=0.1)

    References
    ----------
    .. [1] Sikorska, Hodkiewicz, Ma, "Prognostic modelling options for remaining useful
       life estimation by industry", MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """
    if _number(raw):
        return FixedRate(_finite(raw, where))
    if isinstance(raw, list | tuple):
        if len(raw) != 2:
            raise DegradationSpecError(f"{where}: expected [lo, hi], found {len(raw)} values")
        lo, hi = _finite(raw[0], f"{where}[0]"), _finite(raw[1], f"{where}[1]")
        if lo > hi:
            raise DegradationSpecError(f"{where}: expected lo <= hi, found [{lo:g}, {hi:g}]")
        return UniformRate(lo, hi)
    if not isinstance(raw, Mapping):
        raise DegradationSpecError(f"{where}: expected a number, [lo, hi] or a table with "
                                   f"dist, found {raw!r}")
    shapes = {"uniform": ("lo", "hi"), "normal": ("mean", "sd"),
              "lognormal": ("median", "sigma")}
    dist = raw.get("dist")
    if dist not in shapes:
        raise DegradationSpecError(f"{where}.dist: expected one of uniform, normal, "
                                   f"lognormal, found {dist!r}")
    keys = shapes[dist]
    extra = sorted(set(raw) - {"dist", *keys})
    if extra:
        raise DegradationSpecError(f"{where}: unknown key {extra[0]!r} for dist {dist!r} "
                                   f"(expected {', '.join(keys)})")
    for k in keys:
        if k not in raw:
            raise DegradationSpecError(f"{where}.{k}: missing (dist {dist!r} needs "
                                       f"{' and '.join(keys)})")
    a = _finite(raw[keys[0]], f"{where}.{keys[0]}")
    b = _finite(raw[keys[1]], f"{where}.{keys[1]}", low=None if dist == "uniform" else 0.0,
                strict=dist == "lognormal")
    if dist == "uniform":
        if a > b:
            raise DegradationSpecError(f"{where}: expected lo <= hi, found lo={a:g} > hi={b:g}")
        return UniformRate(a, b)
    if dist == "normal":
        return NormalRate(a, b)
    if a == 0.0:
        raise DegradationSpecError(f"{where}.median: expected a non-zero number, found 0")
    return LognormalRate(a, b)


def parse_degradation(table: Mapping[str, Any], where: str) -> DegradationLaw:
    """Parse and validate a degradation table of the fault catalogue.

    Parameters
    ----------
    table : mapping
        The inline table (module docstring lists its keys).
    where : str
        Where the table sits, for messages, e.g.
        ``"data/faults/x.toml: faults.wheel_wear.degradation"``; a key's messages append
        ``.<key>``.

    Returns
    -------
    DegradationLaw
        The law.

    Raises
    ------
    DegradationSpecError
        One line naming the key and what was expected.

    Examples
    --------
    >>> law = parse_degradation({"law": "linear", "rate": [1e-6, 3e-6], "per": "hour",
    ...                          "threshold": 0.25, "source": "assumption"}, "f.degradation")
    >>> law.law, law.rate.moments()[0]
    ('linear', 2e-06)
    >>> parse_degradation({"law": "cubic"}, "f")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    prognosis.degradation.DegradationSpecError: f.law: expected one of ... found 'cubic'

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    if not isinstance(table, Mapping):
        raise DegradationSpecError(f"{where}: expected a table {{law = ..., rate = ..., "
                                   f"per = ..., threshold = ..., source = ...}}, found {table!r}")
    extra = sorted(set(table) - set(_KEYS))
    if extra:
        raise DegradationSpecError(f"{where}: unknown key {extra[0]!r} "
                                   f"(expected {', '.join(_KEYS)})")
    law = table.get("law")
    if law not in LAWS:
        raise DegradationSpecError(f"{where}.law: expected one of {', '.join(LAWS)}, "
                                   f"found {law!r}")
    for key in ("rate", "per", "threshold", "source"):
        if key not in table:
            raise DegradationSpecError(f"{where}.{key}: missing (a degradation law needs "
                                       f"law, rate, per, threshold and source)")
    rate = parse_rate(table["rate"], f"{where}.rate")
    per = table["per"]
    if per not in UNITS:
        raise DegradationSpecError(f"{where}.per: expected one of {', '.join(UNITS)}, "
                                   f"found {per!r}")
    threshold = _finite(table["threshold"], f"{where}.threshold")
    source = table["source"]
    if not isinstance(source, str) or not source.strip():
        raise DegradationSpecError(f"{where}.source: expected a citation (authors, title, "
                                   f"year) or the word 'assumption', found {source!r}")
    direction = table.get("direction")
    if direction is not None and direction not in _DIRECTIONS:
        raise DegradationSpecError(f"{where}.direction: expected rising or falling, "
                                   f"found {direction!r}")
    if law == "random-walk":
        if "diffusion" not in table:
            raise DegradationSpecError(f"{where}.diffusion: missing (the random-walk law "
                                       f"needs its step spread D >= 0)")
        diffusion = _finite(table["diffusion"], f"{where}.diffusion", low=0.0)
    elif "diffusion" in table:
        raise DegradationSpecError(f"{where}.diffusion: only the random-walk law takes "
                                   f"it, found on law {law!r}")
    else:
        diffusion = 0.0
    return DegradationLaw(law, rate, per, threshold, source.strip(), direction, diffusion)


def resolve_direction(law: DegradationLaw, value: float) -> Literal["rising", "falling"]:
    """The law's direction, or the one implied by a current value.

    Parameters
    ----------
    law : DegradationLaw
        The law.
    value : float
        A value of theta (usually the first health estimate).

    Returns
    -------
    {"rising", "falling"}
        ``law.direction`` when set; else rising when ``value <= law.threshold``.

    Examples
    --------
    >>> law = DegradationLaw("linear", FixedRate(-1.0), "km", 0.4, "assumption")
    >>> resolve_direction(law, 0.46)
    'falling'

    References
    ----------
    .. [1] Saxena, Celaya, Saha, Saha, Goebel, "Metrics for offline evaluation of
       prognostic performance", IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    if law.direction is not None:
        return law.direction
    return "rising" if value <= law.threshold else "falling"


def degradation_paths(law: DegradationLaw, theta0: float | np.ndarray, t: np.ndarray,
                      rate: float | np.ndarray, rng: np.random.Generator | None = None,
                      ) -> np.ndarray:
    """Paths of theta under a law, for given rates (synthetic data, what-if studies).

    Parameters
    ----------
    law : DegradationLaw
        The law.
    theta0 : float or numpy.ndarray
        theta at ``t[0]``, one per path (broadcast against ``rate``).
    t : numpy.ndarray
        Increasing times, shape ``(K,)``, in ``law.per``.
    rate : float or numpy.ndarray
        The rate of each path, shape ``(...)``.
    rng : numpy.random.Generator, optional
        Needed for the random-walk law's steps.

    Returns
    -------
    numpy.ndarray
        Shape ``broadcast(theta0, rate).shape + (K,)``.

    Raises
    ------
    ValueError
        If ``t`` is not increasing, or no ``rng`` is given for a random-walk law.

    Examples
    --------
    >>> law = DegradationLaw("linear", FixedRate(2.0), "hour", 10.0, "assumption")
    >>> degradation_paths(law, 1.0, np.array([0.0, 1.0, 2.0]), 2.0).tolist()
    [1.0, 3.0, 5.0]

    References
    ----------
    .. [1] Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid prognostics
       for health monitoring of uncertain systems in bond graph framework", MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or np.any(np.diff(t) <= 0):
        raise ValueError("t: expected increasing times, one axis")
    th0, a = np.broadcast_arrays(np.asarray(theta0, float), np.asarray(rate, float))
    dt = (t - t[0])
    if law.law == "linear":
        return th0[..., None] + a[..., None] * dt
    if law.law == "exponential":
        return th0[..., None] * np.exp(a[..., None] * dt)
    if rng is None:
        raise ValueError("rng: the random-walk law needs a random generator")
    steps = rng.standard_normal(a.shape + (t.size - 1,)) * law.diffusion * np.sqrt(np.diff(t))
    walk = np.concatenate([np.zeros(a.shape + (1,)), np.cumsum(steps, axis=-1)], axis=-1)
    return th0[..., None] + a[..., None] * dt + walk


def _sign(direction: str | np.ndarray) -> np.ndarray:
    d = np.asarray(direction)
    return np.where(d == "falling", -1.0, 1.0)


def time_to_threshold(law: DegradationLaw, theta: np.ndarray, rate: np.ndarray,
                      direction: str | np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Time for each sample ``(theta, rate)`` to reach the law's threshold.

    Parameters
    ----------
    law : DegradationLaw
        The law (its threshold and, for the random walk, its diffusion).
    theta, rate : numpy.ndarray
        Current theta and rate of each sample (broadcast together).
    direction : str or numpy.ndarray
        ``"rising"`` or ``"falling"``, broadcast against the leading axes (shape ``(B, 1)``
        for one direction per component).
    rng : numpy.random.Generator
        For the random walk's first-passage draws.

    Returns
    -------
    numpy.ndarray
        Times >= 0, ``inf`` where the path never reaches the threshold, 0 where it is
        already at or beyond it.

    Examples
    --------
    >>> law = DegradationLaw("linear", FixedRate(2.0), "hour", 10.0, "assumption")
    >>> time_to_threshold(law, np.array([4.0, 12.0]), np.array([2.0, 2.0]), "rising",
    ...                   np.random.default_rng(0)).tolist()
    [3.0, 0.0]

    References
    ----------
    .. [1] Chhikara, Folks, *The Inverse Gaussian Distribution*, Marcel Dekker 1989.
    .. [2] Jha, Dauphin-Tanguy, Ould-Bouamama, MSSP 75 (2016),
       doi:10.1016/j.ymssp.2016.01.010.
    """
    s = _sign(direction)
    theta, rate = np.broadcast_arrays(np.asarray(theta, float), np.asarray(rate, float))
    d = law.threshold - theta                # distance still to go
    if s.ndim or s < 0:
        d *= s
    out = np.full(theta.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if law.law == "exponential":
            tau = np.log(law.threshold / theta) / rate
            ok = np.isfinite(tau) & (tau > 0)
            out[ok] = tau[ok]
        elif law.law == "linear" or law.diffusion == 0.0:
            a = rate if s.ndim == 0 and s > 0 else s * rate
            out = d / a
            out[a <= 0] = np.inf
        else:
            a = np.broadcast_to(s * rate, d.shape)
            go = d > 0
            D2 = law.diffusion**2
            pos = go & (a > 0)
            out[pos] = rng.wald(d[pos] / a[pos], d[pos] ** 2 / D2)
            zero = go & (a == 0)
            z = rng.standard_normal(int(zero.sum()))
            out[zero] = d[zero] ** 2 / (D2 * np.maximum(z * z, 1e-300))
            neg = go & (a < 0)
            hit = rng.random(int(neg.sum())) < np.exp(-2.0 * np.abs(a[neg]) * d[neg] / D2)
            tn = np.full(hit.size, np.inf)
            dn, an = d[neg][hit], np.abs(a[neg][hit])
            tn[hit] = rng.wald(dn / an, dn**2 / D2)
            out[neg] = tn
    out[d <= 0] = 0.0
    return out
