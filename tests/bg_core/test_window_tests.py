"""Window tests of residuals: calibrated false-alarm rates, detection power, CUSUM run
lengths, least-squares parameter estimates.

Reference values: the CUSUM average run lengths of Montgomery, *Introduction to
Statistical Quality Control*, 6th ed. 2009, ch. 9 (tabular CUSUM, k = 0.5, h = 4: 336 in
control, 8.38 for a one-sigma shift), which Siegmund's approximation (*Sequential
Analysis*, Springer 1985) reproduces; Gaussian quantiles for the fixed-size tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from bg_core.exceptions import DataError
from bg_core.window_tests import (
    HIGH,
    LOW,
    NORMAL,
    DirectionThresholds,
    arr_regressor,
    block_means,
    calibrate_directions,
    classify,
    cusum,
    cusum_arl,
    estimate_parameter,
    fit_window,
    glr,
    state_variable_filter,
    window_statistics,
)
from tests.bg_core.test_arr import evaluator, simulate_frame

# ----------------------------------------------------------------------------------
# Calibration: the configured false-alarm rate on fresh seeds, power against a shift
# ----------------------------------------------------------------------------------


def _window_means(seed: int, n_windows: int, n: int, m: int, shift: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n_windows, m, n)) + shift
    return window_statistics(x).mean


@pytest.mark.parametrize("family", ["max", "bonferroni", "each"])
def test_calibrated_false_alarm_rate_holds_on_fresh_seeds(family):
    """White Gaussian noise: thresholds from one seed give the configured rate on another,
    within the binomial error of the calibration quantile and of the test count."""
    alpha, n_cal, n_test, m = 0.05, 4000, 8000, 3
    th = calibrate_directions(_window_means(1, n_cal, 50, m), alpha=alpha, family=family)
    cls = classify(_window_means(2, n_test, 50, m), th)
    if family == "each":
        rate = float((cls != NORMAL).mean())  # per statistic
        expected = alpha
    else:
        rate = float((cls != NORMAL).any(axis=1).mean())  # per window, any statistic
        expected = alpha if family == "max" else 1 - (1 - alpha / m) ** m
    err = math.sqrt(expected * (1 - expected) * (1 / n_cal + 1 / n_test))
    assert abs(rate - expected) < 4 * err


@pytest.mark.parametrize("tail", ["gauss", "cauchy"])
def test_small_calibration_does_not_overfit_the_family_limit(tail):
    """35 statistics, 200 calibration windows: the split (conformal) calibration keeps the
    average realised rate at alpha even for Cauchy tails; fitting the scales and the limit
    on the same windows gave about 2.4 % (Gaussian) and 14 % (Cauchy) at 150 windows."""
    rng = np.random.default_rng(11)
    draw = rng.standard_normal if tail == "gauss" else rng.standard_cauchy
    rates = []
    for _ in range(150):
        th = calibrate_directions(draw((200, 35)), alpha=0.01)
        rates.append((classify(draw((1000, 35)), th) != NORMAL).any(axis=1).mean())
    # rank 100 of 100 held-out rows: expected rate 1/101; spread of the mean over 150 runs
    assert np.mean(rates) == pytest.approx(1 / 101, abs=3 * 0.0102 / math.sqrt(150))


def test_bonferroni_limit_is_the_gaussian_quantile():
    th = calibrate_directions(_window_means(3, 20000, 25, 2), alpha=0.02, family="bonferroni")
    assert th.limit == pytest.approx(norm.ppf(1 - 0.02 / 2 / 2), abs=0.08)


@pytest.mark.parametrize("k", [2.0, 3.0, 4.0])
def test_mean_shift_of_k_sigma_over_sqrt_n_is_detected_at_the_expected_rate(k):
    """A shift of k*sigma/sqrt(N) moves the window mean by k of its standard deviations,
    so a two-sided test at limit c detects it with probability Phi(k - c) + Phi(-k - c)."""
    n, alpha = 64, 0.05
    th = calibrate_directions(_window_means(4, 6000, n, 1), alpha=alpha, family="each")
    c = norm.ppf(1 - alpha / 2)
    expected = norm.cdf(k - c) + norm.cdf(-k - c)
    cls = classify(_window_means(5, 4000, n, 1, shift=k / math.sqrt(n)), th)
    rate = float((cls == HIGH).mean())
    # binomial error of the test plus the calibration error of the limit, propagated
    err = math.sqrt(expected * (1 - expected) / 4000) + norm.pdf(k - c) * 0.04
    assert abs(rate - expected) < 4 * err
    assert not (cls == LOW).any() or (cls == LOW).mean() < 0.01


def test_direction_classes_follow_the_sign():
    th = DirectionThresholds(("a", "b"), np.zeros(2), np.ones(2), np.array([1.0, 2.0]), 0.05,
                             "each", 100)
    cls = classify([[1.5, 1.5], [-1.5, -2.5], [0.0, 3.0]], th)
    assert cls.tolist() == [[HIGH, NORMAL], [LOW, LOW], [NORMAL, HIGH]]


# ----------------------------------------------------------------------------------
# CUSUM and GLR
# ----------------------------------------------------------------------------------


def _run_lengths(shift: float, n_runs: int = 3000, n: int = 4000, seed: int = 6,
                 two_sided: bool = True) -> np.ndarray:
    z = np.random.default_rng(seed).standard_normal((n_runs, n)) + shift
    if two_sided:
        res = cusum(z, drift=1.0, h=4.0)
        a = res.alarm
    else:
        g = np.zeros(n_runs)
        a = np.full(n_runs, -1)
        for j in range(n):
            g = np.maximum(0.0, g + z[:, j] - 0.5)
            a[(a < 0) & (g > 4.0)] = j
    assert (a >= 0).all()
    return a + 1.0


def test_cusum_in_control_run_length_matches_the_tables():
    """Two-sided CUSUM, k = 0.5, h = 4: each side has ARL0 = 336 (Montgomery, ch. 9),
    so the two-sided run length to a false alarm is about 168."""
    rl = _run_lengths(0.0)
    assert rl.mean() == pytest.approx(336.0 / 2, rel=0.08)
    assert cusum_arl(1.0, 4.0) == pytest.approx(336.0, rel=0.01)


def test_cusum_run_length_after_a_one_sigma_shift_matches_the_tables():
    rl = _run_lengths(1.0, n=400, two_sided=False)
    assert rl.mean() == pytest.approx(8.38, rel=0.05)
    assert cusum_arl(1.0, 4.0, shift=1.0) == pytest.approx(8.38, rel=0.01)


def test_cusum_direction_is_the_sign_of_the_change():
    x = np.r_[np.zeros(20), -np.ones(20)]
    res = cusum(np.stack([x, -x]), drift=1.0, h=3.0)
    assert res.direction.tolist() == [LOW, HIGH]
    assert res.alarm.tolist() == [26, 26]
    assert res.high[0] == 0.0 and res.low[1] == 0.0


def test_glr_locates_a_step_and_its_sign():
    rng = np.random.default_rng(7)
    x = rng.standard_normal((200, 60)) * 0.2
    x[:, 35:] -= 1.0
    g = glr(x)
    assert (g.direction == LOW).all()
    assert np.median(g.change) == 35
    # no change: (S^2/(2 n)) of unit white noise is chi-square(1)/2 at a fixed split
    g0 = glr(np.random.default_rng(8).standard_normal((500, 40)))
    assert 0.5 < np.median(g0.statistic) < 5.0


# ----------------------------------------------------------------------------------
# Least squares
# ----------------------------------------------------------------------------------


def test_least_squares_recovers_theta_with_a_calibrated_standard_error():
    """r = a + theta*b with white errors: the estimate is unbiased and (theta_hat - theta)/se
    has unit spread (Isermann, Fault-Diagnosis Systems, 2006, ch. 9)."""
    rng = np.random.default_rng(9)
    t = np.linspace(0.0, 1.0, 400)
    b = np.sin(2 * np.pi * 7 * t) + 0.3
    theta = 1.7
    a = -theta * b + 0.5 * rng.standard_normal((3000, t.size))
    est = estimate_parameter(a, b)
    z = (est.theta - theta) / est.se
    assert abs(z.mean()) < 4 / math.sqrt(3000)
    assert z.std() == pytest.approx(1.0, abs=0.05)
    assert np.median(est.sigma) == pytest.approx(0.5, rel=0.02)


def test_joint_fit_recovers_several_coefficients():
    rng = np.random.default_rng(10)
    t = np.linspace(0.0, 2.0, 1001)
    X = [np.ones_like(t), np.cos(5 * t), np.sin(5 * t)]
    y = 2.0 - 0.5 * X[1] + 0.25 * X[2] + 0.1 * rng.standard_normal((500, t.size))
    f = fit_window(y, X)
    assert f.coef.mean(axis=0) == pytest.approx([2.0, -0.5, 0.25], abs=2e-3)
    assert ((f.coef - [2.0, -0.5, 0.25]) / f.se).std(axis=0) == pytest.approx(1.0, abs=0.1)


@settings(max_examples=40, deadline=None)
@given(theta=st.floats(-1e3, 1e3), freq=st.floats(0.5, 20.0), offset=st.floats(-2.0, 2.0))
def test_noise_free_linear_arr_gives_theta_exactly(theta, freq, offset):
    t = np.linspace(0.0, 1.0, 257)
    b = np.cos(2 * np.pi * freq * t) + offset
    if np.sum(b * b) < 1e-3:
        return
    est = estimate_parameter(-theta * b, b)
    assert float(est.theta) == pytest.approx(theta, rel=1e-9, abs=1e-9)


def test_arr_regressor_is_exact_for_a_parameter_that_enters_linearly():
    """DC motor: ARR_j_a = U - Ra*i_a - La*D(i_a) - Psi*w is linear in Ra, so the residual at
    another Ra is r0 + dRa*b, and the estimate from data of a motor with a higher Ra
    recovers the change."""
    ev = evaluator("dc_motor")
    ra = ev.values["Ra"]
    df = simulate_frame("dc_motor", params={"Ra": 1.3 * ra})
    t = df["t"].to_numpy()
    sig = {s: df[s].to_numpy() for s in ev.sensors}
    r0, b = arr_regressor(ev, t, sig, "Ra")
    j = ev.names.index("ARR_j_a")
    r2 = ev(t, sig, params={"Ra": 2.0 * ra})
    assert np.allclose(r2[j], r0[j] + ra * b[j], atol=1e-9 * np.abs(r0[j]).max() + 1e-12)
    est = estimate_parameter(r0[j], b[j], skip=10)
    assert float(est.theta) == pytest.approx(0.3 * ra, rel=0.02)


def test_arr_regressor_of_a_sensor_bias():
    ev = evaluator("dc_motor")
    df = simulate_frame("dc_motor")
    t = df["t"].to_numpy()
    sig = {s: df[s].to_numpy() for s in ev.sensors}
    sig_biased = dict(sig, w=sig["w"] + 2.0)
    r0, b = arr_regressor(ev, t, sig_biased, "w")
    j = ev.names.index("ARR_j_a")
    est = estimate_parameter(r0[j], b[j], skip=10)
    assert float(est.theta) == pytest.approx(-2.0, rel=1e-3)  # the bias to remove


# ----------------------------------------------------------------------------------
# Filters and window statistics: properties
# ----------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(c=st.floats(-1e6, 1e6), omega=st.floats(1.0, 5e3), order=st.integers(1, 4))
def test_state_variable_filter_passes_a_constant(c, omega, order):
    y = state_variable_filter(np.full((2, 50), c), 1e-3, omega, order)
    assert np.allclose(y, c, rtol=1e-12, atol=1e-9)


def test_state_variable_filter_gain_at_a_frequency():
    """|F(jw)| = (1 + (w/omega)^2)^(-n/2) for F = omega^n/(s + omega)^n (small dt)."""
    dt, omega, w = 1e-5, 200.0, 400.0
    t = np.arange(0.0, 0.5, dt)
    y = state_variable_filter(np.sin(w * t), dt, omega, 2)
    tail = y[t > 0.3]
    assert np.abs(tail).max() == pytest.approx((1 + (w / omega) ** 2) ** -1.0, rel=0.01)


@settings(max_examples=30, deadline=None)
@given(c=st.floats(-1e3, 1e3), n=st.integers(1, 200))
def test_window_statistics_of_a_constant(c, n):
    s = window_statistics(np.full((3, n), c))
    assert np.allclose(s.mean, c) and np.allclose(s.rms, abs(c))
    assert s.n == n


def test_block_means_and_results_are_read_only():
    x = np.arange(12.0).reshape(2, 6)
    assert block_means(x, 2).tolist() == [[0.5, 2.5, 4.5], [6.5, 8.5, 10.5]]
    s = window_statistics(x)
    with pytest.raises(ValueError):
        s.mean[0] = 1.0


# ----------------------------------------------------------------------------------
# Errors as API
# ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: calibrate_directions(np.zeros(10)), "expected \\(n_windows, n_statistics\\)"),
        (lambda: calibrate_directions(np.zeros((50, 2)), alpha=0.01), "need at least 200"),
        (lambda: calibrate_directions(np.zeros((200, 2)), alpha=1.5), "alpha must be in"),
        (lambda: calibrate_directions(np.zeros((200, 2)), family="holm"), "family must be"),
        (lambda: calibrate_directions(np.full((200, 1), np.nan)), "NaN or infinite"),
        (lambda: calibrate_directions(np.zeros((200, 2)), names=["a"]), "1 names for 2"),
        (lambda: classify(np.zeros((3, 2)), DirectionThresholds(
            ("a",), np.zeros(1), np.ones(1), np.ones(1), 0.1, "each", 10)), "2 statistics"),
        (lambda: cusum(np.zeros(5), drift=0.0), "need drift > 0"),
        (lambda: glr(np.zeros(5), sigma=-1.0), "need sigma > 0"),
        (lambda: window_statistics(np.zeros(4), omega=10.0), "needs the sample interval"),
        (lambda: window_statistics(np.zeros(4), skip=4), "leaves no samples"),
        (lambda: block_means(np.zeros(3), 4), "hold no block"),
        (lambda: fit_window(np.zeros(3), [np.ones(3)] * 3), "3 samples for 3 regressors"),
        (lambda: fit_window(np.zeros(3), []), "at least one regressor"),
        (lambda: state_variable_filter(np.zeros(3), 0.0, 1.0), "need dt > 0"),
        (lambda: estimate_parameter(np.zeros(3), np.ones(3), skip=2), "1 samples"),
        (lambda: window_statistics(np.float64(1.0)), "time on the last axis"),
    ],
)
def test_errors(call, match):
    with pytest.raises(DataError, match=match):
        call()


def test_unknown_regressor_name():
    ev = evaluator("dc_motor")
    df = simulate_frame("dc_motor")
    sig = {s: df[s].to_numpy() for s in ev.sensors}
    with pytest.raises(DataError, match="'nope' is neither a parameter nor a sensor"):
        arr_regressor(ev, df["t"].to_numpy(), sig, "nope")
