"""Remaining useful life: filters on health estimates and the RUL distributions they give.

From a sequence of health estimates ``(t, value, sigma)`` of a degrading parameter theta
and a :class:`~prognosis.degradation.DegradationLaw`, two filters estimate the joint state
``[theta, rate]`` at the last time:

- :func:`kalman_filter`, exact where the law is linear-Gaussian (linear or random-walk
  law, fixed or normal rate): the rate is a constant state, the random walk adds process
  noise ``D**2 dt`` on theta.
- :func:`particle_filter`, a bootstrap filter for any law and rate distribution, numpy
  vectorised over a leading batch axis (many components at once): systematic resampling
  when the effective sample size falls below half the particles, then the kernel move of
  Liu and West (shrink to the cloud's mean, jitter with its covariance: the first two
  moments kept) so that the constant rate does not collapse onto a few particles.

The state goes to the threshold in closed form (:func:`~prognosis.degradation.time_to_threshold`),
giving a :class:`RULDistribution` of samples counted from the last estimate's time, in its
unit; ``inf``: never fails; RUL 0: theta already at or beyond the threshold.

References
----------
.. [1] N.J. Gordon, D.J. Salmond, A.F.M. Smith, "Novel approach to nonlinear/non-Gaussian
   Bayesian state estimation", IEE Proc. F 140(2) (1993) 107-113, doi:10.1049/ip-f-2.1993.0015.
.. [2] G. Kitagawa, "Monte Carlo filter and smoother for non-Gaussian nonlinear state space
   models", J. Computational and Graphical Statistics 5(1) (1996) 1-25,
   doi:10.1080/10618600.1996.10474692 (systematic resampling).
.. [3] J. Liu, M. West, "Combined parameter and state estimation in simulation-based
   filtering", in Doucet, de Freitas, Gordon (eds.), Sequential Monte Carlo Methods in
   Practice, Springer 2001, 197-223, doi:10.1007/978-1-4757-3437-9_10.
.. [4] M.E. Orchard, G.J. Vachtsevanos, "A particle-filtering approach for on-line fault
   diagnosis and failure prognosis", Trans. Inst. Measurement and Control 31(3-4) (2009)
   221-246, doi:10.1177/0142331208092026.
.. [5] M.S. Jha, G. Dauphin-Tanguy, B. Ould-Bouamama, "Particle filter based hybrid
   prognostics for health monitoring of uncertain systems in bond graph framework",
   Mechanical Systems and Signal Processing 75 (2016) 301-329, doi:10.1016/j.ymssp.2016.01.010.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from bg_core.fileio import readonly
from prognosis.degradation import (
    DegradationLaw,
    FixedRate,
    NormalRate,
    RateDistribution,
    resolve_direction,
    time_to_threshold,
)
from prognosis.exceptions import PrognosisError

__all__ = [
    "RULInputError",
    "RULDistribution",
    "KalmanState",
    "ParticleCloud",
    "check_estimates",
    "kalman_filter",
    "rul_from_kalman",
    "particle_step",
    "particle_filter",
    "rul_from_particles",
    "estimate_rul",
    "rul_from_estimates",
]



class RULInputError(PrognosisError, ValueError):
    """Health estimates or RUL options are unusable; the message names the column or option."""


@dataclass(frozen=True, eq=False)
class RULDistribution:
    """A remaining-useful-life distribution as samples.

    Parameters
    ----------
    samples : numpy.ndarray
        RUL samples, shape ``(n,)`` or ``(B, n)`` for a batch of components; ``inf`` for a
        sample that never fails; stored read-only.
    t_last : float
        Time of the last health estimate: the RUL counts from it, in its unit.
    method : str
        How it was obtained (``"kalman"``, ``"particle"``, ``"crossed"``).

    Notes
    -----
    Quantiles invert the empirical distribution function (numpy's ``inverted_cdf``): then
    ``p_fail(quantile(q)) >= q`` and infinite samples work; the mean is ``inf`` if any is.

    Examples
    --------
    >>> d = RULDistribution(np.array([1.0, 2.0, 3.0, 4.0]), 10.0)
    >>> d.median(), d.p_fail(2.5)
    (2.0, 0.5)

    References
    ----------
    .. [1] Orchard, Vachtsevanos, Trans. Inst. Meas. Control 31 (2009),
       doi:10.1177/0142331208092026.
    """

    samples: np.ndarray
    t_last: float
    method: str = ""

    def __post_init__(self) -> None:
        s = np.asarray(self.samples, dtype=float)
        if s.ndim not in (1, 2) or s.shape[-1] == 0:
            raise RULInputError(f"samples: expected shape (n,) or (B, n) with n >= 1, "
                                f"found {s.shape}")
        if np.isnan(s).any() or (s < 0).any():
            raise RULInputError("samples: expected RUL values >= 0 (inf allowed), found "
                                "NaN or a negative value")
        object.__setattr__(self, "samples", readonly(s, float))

    def mean(self) -> float | np.ndarray:
        """The mean RUL (``inf`` if any sample never fails), per component for a batch."""
        return _out(self.samples.mean(axis=-1))

    def quantile(self, q: float | np.ndarray) -> float | np.ndarray:
        """Sample quantiles of the RUL at probabilities ``q`` (batch axis first)."""
        qa = np.asarray(q, dtype=float)
        r = np.quantile(self.samples, qa, axis=-1, method="inverted_cdf")
        return _out(np.moveaxis(r, 0, -1) if qa.ndim and self.samples.ndim == 2 else r)

    def median(self) -> float | np.ndarray:
        """The median RUL."""
        return self.quantile(0.5)

    def interval(self, level: float = 0.9) -> tuple[float | np.ndarray, float | np.ndarray]:
        """``(lo, hi)``: the central interval of probability ``level`` in (0, 1)."""
        if not 0.0 < level < 1.0:
            raise RULInputError(f"interval: expected a level in (0, 1), found {level!r}")
        return self.quantile(0.5 * (1 - level)), self.quantile(0.5 * (1 + level))

    def p_fail(self, within: float | np.ndarray) -> float | np.ndarray:
        """P(RUL <= T) for horizons T = ``within`` in the estimates' unit (batch axis first)."""
        T = np.asarray(within, dtype=float)
        s = self.samples
        if s.ndim == 1:
            srt = np.sort(s)
            return _out(np.searchsorted(srt, T, side="right") / s.size)
        p = (s[..., None] <= T.reshape(-1)).mean(axis=-2)
        return _out(p.reshape(s.shape[:-1] + T.shape))


def _out(x: np.ndarray) -> float | np.ndarray:
    return float(x) if np.ndim(x) == 0 else np.asarray(x)


@dataclass(frozen=True, eq=False)
class KalmanState:
    """The Gaussian estimate of ``[theta, rate]`` after a Kalman filter.

    Parameters
    ----------
    t : float
        Time of the estimate.
    mean, cov : numpy.ndarray
        ``[theta, rate]`` and their 2 x 2 covariance.

    References
    ----------
    .. [1] R.E. Kalman, J. Basic Engineering 82(1) (1960) 35-45, doi:10.1115/1.3662552.
    """

    t: float
    mean: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", readonly(self.mean, float))
        object.__setattr__(self, "cov", readonly(self.cov, float))


@dataclass(frozen=True, eq=False)
class ParticleCloud:
    """Weighted particles of ``[theta, rate]``, batch axis first.

    Parameters
    ----------
    t : float
        Time of the cloud.
    theta, rate : numpy.ndarray
        Shape ``(B, N)``: B components, N particles each.
    weights : numpy.ndarray
        Shape ``(B, N)``, each row summing to 1.

    References
    ----------
    .. [1] Gordon, Salmond, Smith, IEE Proc. F 140(2) (1993), doi:10.1049/ip-f-2.1993.0015.
    """

    t: float
    theta: np.ndarray
    rate: np.ndarray
    weights: np.ndarray


def check_estimates(t: object, value: object, sigma: object = None, *,
                    where: str = "estimates") -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate health estimates: finite, at least two, strictly increasing ``t``.

    Parameters
    ----------
    t, value : array_like
        Times and estimates, one axis each (``value`` may have a leading batch axis).
    sigma : array_like, optional
        Standard deviations of the estimates, > 0, shaped like ``value`` or ``t``.
    where : str
        Prefix of messages (a file name).

    Returns
    -------
    tuple
        ``(t, value, sigma)`` as float arrays.

    Raises
    ------
    RULInputError
        One line naming the column and row at fault.

    Examples
    --------
    >>> check_estimates([0, 1], [1.0, 2.0])[0].tolist()
    [0.0, 1.0]

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    try:
        ta = np.asarray(t, dtype=float)
        va = np.asarray(value, dtype=float)
        sa = None if sigma is None else np.asarray(sigma, dtype=float)
    except (TypeError, ValueError) as err:
        raise RULInputError(f"{where}: expected numbers in t, value and sigma ({err})") from None
    if ta.ndim != 1 or ta.size < 2:
        raise RULInputError(f"{where}: expected at least 2 estimates, found {ta.size}")
    if va.shape[-1:] != ta.shape or va.ndim > 2:
        raise RULInputError(f"{where}: value has shape {va.shape}, expected ({ta.size},) "
                            f"or (B, {ta.size})")
    for name, arr in (("t", ta), ("value", va), ("sigma", sa)):
        if arr is not None and not np.isfinite(arr).all():
            row = int(np.argwhere(~np.isfinite(arr))[0][-1]) + 1
            raise RULInputError(f"{where}: column {name}, row {row}: expected a finite "
                                f"number, found {arr[~np.isfinite(arr)].flat[0]!r}")
    bad = np.flatnonzero(np.diff(ta) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise RULInputError(f"{where}: column t, row {k + 1}: expected strictly increasing "
                            f"times, found {ta[k]:g} after {ta[k - 1]:g}")
    if sa is not None:
        try:
            sa = np.broadcast_to(sa, va.shape).astype(float)
        except ValueError:
            raise RULInputError(f"{where}: sigma has shape {sa.shape}, expected "
                                f"{va.shape}") from None
        if (sa <= 0).any():
            row = int(np.argwhere(sa <= 0)[0][-1]) + 1
            raise RULInputError(f"{where}: column sigma, row {row}: expected a standard "
                                f"deviation > 0, found {sa[sa <= 0].flat[0]:g}")
    return ta, va, sa


def kalman_filter(t: object, value: object, sigma: object, law: DegradationLaw,
                  *, theta0_sd: float | None = None) -> KalmanState:
    """Kalman filter on ``[theta, rate]`` for a linear-Gaussian law.

    Starts at ``t[0]`` from ``theta ~ N(value[0], sigma[0]**2)`` (or ``theta0_sd``) and the
    law's rate ``N(mean, sd**2)``, then updates with each later estimate.

    Parameters
    ----------
    t, value, sigma : array_like
        The estimates (one component), ``sigma`` > 0.
    law : DegradationLaw
        A linear or random-walk law with a fixed or normal rate.
    theta0_sd : float, optional
        Prior standard deviation of theta at ``t[0]`` (default ``sigma[0]``).

    Returns
    -------
    KalmanState
        The estimate at ``t[-1]``.

    Raises
    ------
    RULInputError
        If the law is not linear-Gaussian or the estimates are bad.

    References
    ----------
    .. [1] Kalman, J. Basic Eng. 82(1) (1960) 35-45, doi:10.1115/1.3662552.
    """
    if not law.is_linear_gaussian():
        raise RULInputError(f"filter kalman: law {law.law!r} with a "
                            f"{type(law.rate).__name__} is not linear-Gaussian; use the "
                            f"particle filter")
    if sigma is None:
        raise RULInputError("sigma: the Kalman filter needs a standard deviation per estimate")
    ta, va, sa = check_estimates(t, value, sigma)
    if va.ndim != 1:
        raise RULInputError(f"value: the Kalman filter takes one component, found {va.shape}")
    assert sa is not None
    mu, sd = law.rate.moments()
    m = np.array([va[0], mu])
    P = np.diag([(theta0_sd if theta0_sd is not None else sa[0]) ** 2, sd**2])
    D2 = law.diffusion**2
    for k in range(1, ta.size):
        dt = ta[k] - ta[k - 1]
        F = np.array([[1.0, dt], [0.0, 1.0]])
        m = F @ m
        P = F @ P @ F.T + np.diag([D2 * dt, 0.0])
        K = P[:, 0] / (P[0, 0] + sa[k] ** 2)
        m = m + K * (va[k] - m[0])
        IKH = np.eye(2) - np.outer(K, [1.0, 0.0])
        P = IKH @ P @ IKH.T + np.outer(K, K) * sa[k] ** 2     # Joseph form
    return KalmanState(float(ta[-1]), m, 0.5 * (P + P.T))


def rul_from_kalman(state: KalmanState, law: DegradationLaw,
                    direction: Literal["rising", "falling"], *, n_samples: int = 20000,
                    seed: int | np.random.Generator = 0) -> RULDistribution:
    """RUL samples from a Kalman estimate of ``[theta, rate]``.

    Parameters
    ----------
    state, law : KalmanState, DegradationLaw
        The estimate and the law.
    direction : {"rising", "falling"}
        Side the threshold is approached from.
    n_samples, seed : int
        Samples of the Gaussian estimate; randomness (or a generator).

    Returns
    -------
    RULDistribution
        Counted from ``state.t``.

    References
    ----------
    .. [1] Kalman, J. Basic Eng. 82(1) (1960) 35-45, doi:10.1115/1.3662552.
    """
    rng = np.random.default_rng(seed)
    x = rng.multivariate_normal(state.mean, state.cov, size=int(n_samples), method="eigh")
    rul = time_to_threshold(law, x[:, 0], x[:, 1], direction, rng)
    return RULDistribution(rul, state.t, "kalman")


def _init_particles(law: DegradationLaw, t0: float, theta0: np.ndarray,
                    theta0_sd: np.ndarray, n: int, rng: np.random.Generator) -> ParticleCloud:
    """The initial cloud: ``theta ~ N(theta0, theta0_sd**2)`` per component, rate from the law."""
    th0, sd0 = np.asarray(theta0, float)[:, None], np.asarray(theta0_sd, float)[:, None]
    shape = (th0.shape[0], int(n))
    return ParticleCloud(float(t0), th0 + sd0 * rng.standard_normal(shape),
                         law.rate.sample(shape, rng), np.full(shape, 1.0 / shape[1]))


def particle_step(cloud: ParticleCloud, law: DegradationLaw, t: float, value: np.ndarray,
                  sigma: np.ndarray, rng: np.random.Generator, *, discount: float = 0.95,
                  ess_fraction: float = 0.5) -> ParticleCloud:
    """One update: propagate to ``t``, weight by the estimates, resample and move if needed.

    A component's particles are resampled (systematically) when their effective sample
    size falls below ``ess_fraction * N``, and then moved by the Liu-West kernel.

    Parameters
    ----------
    cloud, law : ParticleCloud, DegradationLaw
        The cloud before (shape ``(B, N)``) and the law.
    t, value, sigma : float, numpy.ndarray, numpy.ndarray
        Time of the new estimates (after ``cloud.t``), one estimate and its standard
        deviation per component (shape ``(B,)``).
    rng : numpy.random.Generator
        Randomness.
    discount, ess_fraction : float
        Liu-West discount delta in (0, 1] (1: no move); resampling trigger in [0, 1] (1:
        at every update).

    Returns
    -------
    ParticleCloud
        At ``t``.

    References
    ----------
    .. [1] Kitagawa, J. Comput. Graph. Stat. 5(1) (1996), doi:10.1080/10618600.1996.10474692.
    .. [2] Liu, West, in Sequential Monte Carlo Methods in Practice, Springer 2001,
       doi:10.1007/978-1-4757-3437-9_10.
    """
    dt = float(t) - cloud.t
    theta, rate = cloud.theta, cloud.rate
    if law.law == "linear":
        theta = theta + rate * dt
    elif law.law == "exponential":
        theta = theta * np.exp(rate * dt)
    else:
        theta = theta + rate * dt + law.diffusion * math.sqrt(dt) * rng.standard_normal(
            theta.shape)
    B, N = theta.shape
    v, sd = (np.asarray(x, float).reshape(B, 1) for x in (value, sigma))
    ll = (theta - v) * (math.sqrt(0.5) / sd)
    ll *= -ll
    ll += np.log(cloud.weights)
    ll -= ll.max(axis=1, keepdims=True)
    w = np.exp(ll, out=ll)
    w /= w.sum(axis=1, keepdims=True)
    redo = np.flatnonzero(1.0 / (w * w).sum(axis=1) < ess_fraction * N)
    if redo.size:   # only the components that need it
        rows = slice(None) if redo.size == B else redo
        rt, rr = _systematic(theta[rows], rate[rows], w[rows], rng)
        if discount < 1.0:
            rt, rr = _liu_west(rt, rr, discount, rng)
        if redo.size == B:
            theta, rate, w = rt, rr, np.full_like(w, 1.0 / N)
        else:
            rate = rate.copy()
            theta[redo], rate[redo], w[redo] = rt, rr, 1.0 / N
    return ParticleCloud(float(t), theta, rate, w)


def _systematic(theta: np.ndarray, rate: np.ndarray, w: np.ndarray,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Systematic resampling of all rows by copy counts: the points (u + j) / N in each slice."""
    B, N = theta.shape
    c = np.cumsum(w, axis=1)
    c *= N / c[:, -1:]
    c -= rng.random((B, 1))
    np.floor(c, out=c)
    c += 1.0
    np.clip(c, 0.0, N, out=c)
    c[:, -1] = N
    copies = np.diff(c, axis=1, prepend=0.0).astype(np.intp).ravel()
    idx = np.repeat(np.arange(B * N), copies)
    return theta.ravel()[idx].reshape(B, N), rate.ravel()[idx].reshape(B, N)


def _liu_west(theta: np.ndarray, rate: np.ndarray, delta: float,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Shrink towards the mean and jitter with the cloud's covariance (2 x 2 Cholesky)."""
    a = (3.0 * delta - 1.0) / (2.0 * delta)
    h = math.sqrt(max(1.0 - a * a, 0.0))
    m1, m2 = theta.mean(axis=1, keepdims=True), rate.mean(axis=1, keepdims=True)
    x1, x2 = theta - m1, rate - m2
    s11 = np.einsum("ij,ij->i", x1, x1)[:, None] / theta.shape[1]
    s12 = np.einsum("ij,ij->i", x1, x2)[:, None] / theta.shape[1]
    s22 = np.einsum("ij,ij->i", x2, x2)[:, None] / theta.shape[1]
    l11 = np.sqrt(s11)
    l21 = np.divide(s12, l11, out=np.zeros_like(s12), where=l11 > 0)
    l22 = np.sqrt(np.maximum(s22 - l21 * l21, 0.0))
    e = rng.standard_normal((2,) + theta.shape, dtype=np.float32)
    return a * x1 + m1 + (h * l11) * e[0], a * x2 + m2 + (h * l21) * e[0] + (h * l22) * e[1]


def particle_filter(t: object, value: object, sigma: object, law: DegradationLaw, *,
                    n_particles: int = 4000, seed: int | np.random.Generator = 0,
                    theta0_sd: float | None = None, discount: float = 0.95,
                    ess_fraction: float = 0.5) -> ParticleCloud:
    """Particle filter over the estimates of one or many components.

    Parameters
    ----------
    t, value, sigma : array_like
        Times, shape ``(K,)``, shared by the components; estimates and their standard
        deviations, shape ``(K,)`` or ``(B, K)``.
    law : DegradationLaw
        The law.
    n_particles : int
        Particles per component.
    seed : int or numpy.random.Generator
        Randomness.
    theta0_sd : float, optional
        Prior standard deviation of theta at ``t[0]`` (default ``sigma[..., 0]``).
    discount, ess_fraction : float
        As in :func:`particle_step`.

    Returns
    -------
    ParticleCloud
        At ``t[-1]``, shape ``(B, n_particles)`` (B = 1 for one component).

    Raises
    ------
    RULInputError
        If the estimates are bad or ``n_particles < 2``.

    References
    ----------
    .. [1] Orchard, Vachtsevanos, Trans. Inst. Meas. Control 31 (2009),
       doi:10.1177/0142331208092026.
    """
    if sigma is None:
        raise RULInputError("sigma: the particle filter needs a standard deviation per estimate")
    if int(n_particles) < 2:
        raise RULInputError(f"particles: expected at least 2, found {n_particles}")
    ta, va, sa = check_estimates(t, value, sigma)
    assert sa is not None
    va, sa = np.atleast_2d(va), np.atleast_2d(sa)
    rng = np.random.default_rng(seed)
    sd0 = sa[:, 0] if theta0_sd is None else np.full(va.shape[0], float(theta0_sd))
    cloud = _init_particles(law, ta[0], va[:, 0], sd0, n_particles, rng)
    for k in range(1, ta.size):
        cloud = particle_step(cloud, law, ta[k], va[:, k], sa[:, k], rng, discount=discount,
                              ess_fraction=ess_fraction)
    return cloud


def rul_from_particles(cloud: ParticleCloud, law: DegradationLaw,
                       direction: str | np.ndarray, rng: np.random.Generator | int = 0,
                       ) -> RULDistribution:
    """RUL samples from a particle cloud, one per particle (resampled first if weighted).

    Parameters
    ----------
    cloud, law : ParticleCloud, DegradationLaw
        The cloud (shape ``(B, N)``) and the law.
    direction : str or numpy.ndarray
        ``"rising"``/``"falling"``, or one per component, shape ``(B,)``.
    rng : numpy.random.Generator or int
        For the random walk's first-passage draws.

    Returns
    -------
    RULDistribution
        Samples of shape ``(N,)`` for one component, ``(B, N)`` for a batch.

    References
    ----------
    .. [1] Jha et al., MSSP 75 (2016), doi:10.1016/j.ymssp.2016.01.010.
    """
    gen = np.random.default_rng(rng)
    theta, rate = cloud.theta, cloud.rate
    if np.ptp(cloud.weights) > 1e-12 / theta.shape[1]:
        theta, rate = _systematic(theta, rate, cloud.weights, gen)
    d = np.asarray(direction)
    d = d.reshape(-1, 1) if d.ndim else d
    r = time_to_threshold(law, theta, rate, d, gen)
    return RULDistribution(r[0] if r.shape[0] == 1 else r, cloud.t, "particle")


def estimate_rul(t: object, value: object, sigma: object, law: DegradationLaw, *,
                 method: Literal["auto", "kalman", "particle"] = "auto",
                 n_particles: int = 4000, seed: int = 0) -> RULDistribution:
    """RUL of one component from its health estimates under a law.

    Parameters
    ----------
    t, value, sigma : array_like
        The estimates, ``sigma`` > 0 per estimate.
    law : DegradationLaw
        The law; its direction (or the first value's side of the threshold) says which
        way failure lies.
    method : {"auto", "kalman", "particle"}
        ``auto`` takes the Kalman filter where the law is linear-Gaussian.
    n_particles, seed : int
        Particles (or Kalman samples); randomness.

    Returns
    -------
    RULDistribution
        Counted from ``t[-1]``.

    Raises
    ------
    RULInputError
        Bad estimates, or ``kalman`` for a law that is not linear-Gaussian.

    References
    ----------
    .. [1] Orchard, Vachtsevanos, Trans. Inst. Meas. Control 31 (2009),
       doi:10.1177/0142331208092026.
    """
    ta, va, sa = check_estimates(t, value, sigma)
    direction = resolve_direction(law, float(va.flat[0]))
    if method not in ("auto", "kalman", "particle"):
        raise RULInputError(f"method: expected auto, kalman or particle, found {method!r}")
    if method == "kalman" or (method == "auto" and law.is_linear_gaussian()):
        state = kalman_filter(ta, va, sa, law)
        return rul_from_kalman(state, law, direction, n_samples=max(n_particles, 2),
                               seed=seed)
    rng = np.random.default_rng(seed)
    cloud = particle_filter(ta, va, sa, law, n_particles=n_particles, seed=rng)
    return rul_from_particles(cloud, law, direction, rng)


def _weighted_slope(t: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """Weighted least-squares line: slope, its standard error (known weights), intercept."""
    tw = (w * t).sum() / w.sum()
    yw = (w * y).sum() / w.sum()
    sxx = (w * (t - tw) ** 2).sum()
    slope = float((w * (t - tw) * (y - yw)).sum() / sxx)
    return slope, float(math.sqrt(1.0 / sxx)), float(yw - slope * tw)


def rul_from_estimates(t: object, value: object, sigma: object, law: str, threshold: float,
                       *, rate: RateDistribution | None = None,
                       diffusion: float | None = None,
                       direction: Literal["rising", "falling"] | None = None,
                       method: Literal["auto", "kalman", "particle"] = "auto",
                       n_particles: int = 4000, seed: int = 0) -> RULDistribution:
    """RUL from estimates alone, filling in what a command line does not give.

    Defaults, stated as assumptions: without ``sigma`` the estimates' standard deviation is
    the residual spread of a least-squares line (of ``log|value|`` for the exponential law)
    through them; for the random walk without ``sigma`` it is negligible (1e-6 of the
    values' scale) and the spread is the walk's.  Without ``rate`` the prior is normal,
    centred on the least-squares slope with ten times its standard error (a weak,
    data-centred prior).  Without ``diffusion`` the random walk's D comes from the
    increments' spread about the mean drift.  When the last estimate is at or beyond the
    threshold the RUL is 0 (every sample).

    Parameters
    ----------
    t, value, sigma : array_like
        The estimates and their standard deviations (or None).
    law, threshold : str, float
        ``"linear"``, ``"exponential"`` or ``"random-walk"``; the failure threshold.
    rate, diffusion : RateDistribution, float, optional
        The rate prior; the random walk's D.
    direction : {"rising", "falling"}, optional
        Default: the first value's side of the threshold.
    method, n_particles, seed
        As in :func:`estimate_rul`.

    Returns
    -------
    RULDistribution
        Counted from the last ``t``.

    Raises
    ------
    RULInputError
        Bad estimates or options (one line naming them).

    Examples
    --------
    >>> d = rul_from_estimates([0, 1, 2, 3], [1.0, 2.0, 3.0, 4.0], None, "linear", 10.0)
    >>> round(d.median(), 3)
    6.0

    References
    ----------
    .. [1] Sikorska, Hodkiewicz, Ma, MSSP 25(5) (2011), doi:10.1016/j.ymssp.2010.11.018.
    """
    if not math.isfinite(threshold):
        raise RULInputError(f"threshold: expected a finite number, found {threshold!r}")
    ta, va, sa = check_estimates(t, value, sigma)
    if va.ndim != 1:
        raise RULInputError(f"value: expected one component, found shape {va.shape}")
    side = direction or ("rising" if va[0] <= threshold else "falling")
    s = 1.0 if side == "rising" else -1.0
    if s * (threshold - va[-1]) <= 0:
        return RULDistribution(np.zeros(max(int(n_particles), 1)), float(ta[-1]), "crossed")
    scale = float(np.abs(va).max()) or 1.0
    floor = 1e-6 * scale
    if law == "exponential":
        if not ((va > 0).all() or (va < 0).all()):
            k = int(np.flatnonzero(np.sign(va) != np.sign(va[0]))[0]) + 1 if va[0] else 1
            raise RULInputError(f"column value, row {k}: the exponential law needs values "
                                f"of one sign and not 0")
    y = np.log(np.abs(va)) if law == "exponential" else va
    if sa is None and law == "random-walk":
        sa = np.full(va.shape, floor)
    if sa is None:
        slope, _, icpt = _weighted_slope(ta, y, np.ones_like(y))
        fit = icpt + slope * ta
        resid = va - (np.sign(va) * np.exp(fit) if law == "exponential" else fit)
        dof = ta.size - 2
        sd = math.sqrt((resid**2).sum() / dof) if dof > 0 else 0.0
        sa = np.full(va.shape, max(sd, floor))
    wy = (va / sa) ** 2 if law == "exponential" else 1.0 / sa**2
    slope, se, _ = _weighted_slope(ta, y, wy)
    D = 0.0
    if law == "random-walk":
        T = ta[-1] - ta[0]
        slope = float((va[-1] - va[0]) / T)
        if diffusion is None:
            dv, dtt = np.diff(va), np.diff(ta)
            excess = (dv - slope * dtt) ** 2 - sa[1:] ** 2 - sa[:-1] ** 2
            D = math.sqrt(max(float((excess / dtt).mean()), 0.0)) or floor
        else:
            D = float(diffusion)
        se = math.sqrt(D**2 / T + 2 * float(sa.max()) ** 2 / T**2)
    elif diffusion is not None:
        raise RULInputError(f"diffusion: only the random-walk law takes it, law is {law!r}")
    prior: RateDistribution = rate if rate is not None else NormalRate(slope, 10.0 * se)
    if isinstance(prior, NormalRate) and prior.sd == 0.0:
        prior = FixedRate(prior.mean)
    spec = DegradationLaw(law, prior, "hour", float(threshold),  # type: ignore[arg-type]
                          "assumption: command-line options", side, D)
    return estimate_rul(ta, va, sa, spec, method=method, n_particles=n_particles, seed=seed)
