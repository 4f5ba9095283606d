"""RUL filters against the analytic case and the nonlinear laws; RUL distributions; metrics.

The analytic case follows Jha, Dauphin-Tanguy, Ould-Bouamama, "Particle filter based hybrid
prognostics for health monitoring of uncertain systems in bond graph framework", MSSP 75
(2016), doi:10.1016/j.ymssp.2016.01.010: theta(t) = theta_0 + a t with a ~ N(mu, s^2) per
unit, threshold theta_f, so that RUL = (theta_f - theta(t_p)) / a and, with theta(t_p) known,
the median RUL is exactly (theta_f - theta(t_p)) / mu.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognosis.degradation import (
    DegradationLaw,
    FixedRate,
    LognormalRate,
    NormalRate,
    UniformRate,
    degradation_paths,
    time_to_threshold,
)
from prognosis.prognostic_metrics import (
    MetricsInputError,
    alpha_lambda_accuracy,
    convergence,
    cumulative_relative_accuracy,
    evaluate_prognostics,
    plot_alpha_lambda,
    prognostic_horizon,
    relative_accuracy,
)
from prognosis.rul import (
    KalmanState,
    ParticleCloud,
    RULDistribution,
    RULInputError,
    check_estimates,
    estimate_rul,
    kalman_filter,
    particle_filter,
    rul_from_estimates,
    rul_from_kalman,
    rul_from_particles,
)

MU, S, THETA0, THETA_F, SIGMA = 0.01, 0.002, 1.0, 2.0, 0.003
T = np.linspace(0.0, 50.0, 51)
SEEDS = range(100)
LINEAR = DegradationLaw("linear", NormalRate(MU, S), "hour", THETA_F, "assumption")


@pytest.fixture(scope="module")
def analytic():
    """100 units, one per fixed seed: true rate, noisy estimates, true RUL at t = 50."""
    a, values = [], []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        a.append(rng.normal(MU, S))
        values.append(THETA0 + a[-1] * T + SIGMA * rng.standard_normal(T.size))
    a = np.array(a)
    return np.array(values), (THETA_F - (THETA0 + a * T[-1])) / a


def test_analytic_prior_median():
    """theta(t_p) known, rate from its prior: median (theta_f - theta_p) / mu, both filters."""
    exact = (THETA_F - 1.4) / MU
    state = KalmanState(50.0, np.array([1.4, MU]), np.diag([0.0, S**2]))
    d = rul_from_kalman(state, LINEAR, "rising", n_samples=40_000, seed=3)
    assert d.median() == pytest.approx(exact, rel=0.02) and d.t_last == 50.0
    rng = np.random.default_rng(4)
    rates = LINEAR.rate.sample((1, 40_000), rng)
    cloud = ParticleCloud(50.0, np.full(rates.shape, 1.4), rates, np.full(rates.shape, 2.5e-5))
    assert rul_from_particles(cloud, LINEAR, "rising", rng).median() == pytest.approx(
        exact, rel=0.02)


def test_kalman_on_the_analytic_case(analytic):
    values, truth = analytic
    covered, errors = 0, []
    for i in SEEDS:
        d = estimate_rul(T, values[i], np.full(T.size, SIGMA), LINEAR, method="kalman",
                         n_particles=20_000, seed=i)
        lo, hi = d.interval(0.9)
        covered += lo <= truth[i] <= hi
        errors.append(abs(d.median() / truth[i] - 1))
        assert d.method == "kalman" and d.t_last == 50.0
    assert max(errors) < 0.02
    assert covered >= 90


def test_particle_filter_on_the_analytic_case(analytic):
    """All 100 units at once, as the batch axis of one particle filter."""
    values, truth = analytic
    cloud = particle_filter(T, values, np.full(values.shape, SIGMA), LINEAR, n_particles=4000,
                            seed=0)
    d = rul_from_particles(cloud, LINEAR, "rising", 1)
    assert d.samples.shape == (100, 4000)
    lo, hi = d.interval(0.9)
    assert np.abs(d.median() / truth - 1).max() < 0.02
    assert ((lo <= truth) & (truth <= hi)).sum() >= 90


def test_kalman_and_particle_agree(analytic):
    values, _ = analytic
    sig = np.full(T.size, SIGMA)
    k = estimate_rul(T, values[0], sig, LINEAR, method="kalman", n_particles=20_000)
    p = estimate_rul(T, values[0], sig, LINEAR, method="particle", n_particles=8000)
    assert p.method == "particle"
    assert p.median() == pytest.approx(k.median(), rel=0.01)
    assert p.interval()[1] - p.interval()[0] == pytest.approx(
        k.interval()[1] - k.interval()[0], rel=0.15)


def test_kalman_refuses_nonlinear_laws():
    law = DegradationLaw("exponential", FixedRate(0.1), "hour", 5.0, "assumption")
    with pytest.raises(RULInputError, match="not linear-Gaussian"):
        kalman_filter(T, np.exp(0.1 * T), np.ones(T.size), law)
    law = DegradationLaw("linear", UniformRate(0.0, 1.0), "hour", 5.0, "assumption")
    assert not law.is_linear_gaussian()


def test_exponential_law_recovered():
    law = DegradationLaw("exponential", LognormalRate(0.01, 0.2), "hour", 3.0, "assumption")
    rng = np.random.default_rng(7)
    b = law.rate.sample(60, rng)
    values = degradation_paths(law, 1.0, T, b) + SIGMA * rng.standard_normal((60, T.size))
    truth = np.log(3.0 / np.exp(b * T[-1])) / b
    cloud = particle_filter(T, values, np.full(values.shape, SIGMA), law, n_particles=3000,
                            seed=1)
    d = rul_from_particles(cloud, law, "rising", 2)
    lo, hi = d.interval(0.9)
    err = np.abs(d.median() / truth - 1)
    assert np.median(err) < 0.02 and (err < 0.05).mean() >= 0.9
    assert ((lo <= truth) & (truth <= hi)).mean() >= 0.85
    # the path's rate itself is recovered
    assert np.abs(cloud.rate.mean(axis=1) / b - 1).max() < 0.05


def test_random_walk_law_recovered():
    """Truth: the first passage of each unit's own simulated future path."""
    law = DegradationLaw("random-walk", NormalRate(0.01, 0.002), "hour", 1.8, "assumption",
                         diffusion=0.003)
    rng = np.random.default_rng(11)
    a = law.rate.sample(60, rng)
    tf = np.linspace(0.0, 400.0, 80_001)
    paths = degradation_paths(law, 1.0, tf, a, rng)
    step = int(round((T[1] - T[0]) / (tf[1] - tf[0])))
    obs = paths[:, : step * (T.size - 1) + 1 : step] + 0.002 * rng.standard_normal((60, T.size))
    crossed = paths >= 1.8
    assert crossed.any(axis=1).all()
    truth = tf[crossed.argmax(axis=1)] - T[-1]
    cloud = particle_filter(T, obs, np.full(obs.shape, 0.002), law, n_particles=3000, seed=1)
    d = rul_from_particles(cloud, law, "rising", 2)
    lo, hi = d.interval(0.9)
    assert ((lo <= truth) & (truth <= hi)).mean() >= 0.8
    k = [estimate_rul(T, obs[i], np.full(T.size, 0.002), law, seed=i) for i in range(10)]
    assert all(x.method == "kalman" for x in k)
    np.testing.assert_allclose([x.median() for x in k], d.median()[:10], rtol=0.05)


def test_first_passage_law_against_simulation():
    """Inverse-Gaussian draws (drift > 0, = 0, < 0) against brute-force Euler paths."""
    rng = np.random.default_rng(5)
    law = DegradationLaw("random-walk", FixedRate(0.0), "hour", 1.0, "assumption",
                         diffusion=0.2)
    dt, n_steps = 0.004, 5000
    for drift in (0.05, 0.0, -0.05):
        taus = time_to_threshold(law, np.zeros(20_000), np.full(20_000, drift), "rising", rng)
        x = np.zeros(4000)
        hit = np.full(4000, np.inf)
        for k in range(1, n_steps + 1):
            x += drift * dt + 0.2 * np.sqrt(dt) * rng.standard_normal(x.size)
            newly = (x >= 1.0) & np.isinf(hit)
            hit[newly] = k * dt
        for horizon in (5.0, 10.0, 20.0):
            # discrete monitoring misses some crossings: the simulation lags a little
            assert (taus <= horizon).mean() == pytest.approx((hit <= horizon).mean(), abs=0.03)


def test_time_to_threshold_cases():
    rng = np.random.default_rng(0)
    lin = DegradationLaw("linear", FixedRate(1.0), "hour", 10.0, "assumption")
    r = time_to_threshold(lin, np.array([4.0, 4.0, 11.0, 4.0]), np.array([2.0, -1.0, 1.0, 0.0]),
                          "rising", rng)
    assert r.tolist() == [3.0, np.inf, 0.0, np.inf]
    fall = time_to_threshold(lin, np.array([14.0, 9.0]), np.array([-2.0, -2.0]), "falling", rng)
    assert fall.tolist() == [2.0, 0.0]
    exp = DegradationLaw("exponential", FixedRate(0.1), "hour", 4.0, "assumption")
    r = time_to_threshold(exp, np.array([1.0, 1.0, -1.0]), np.array([0.1, -0.1, 0.1]),
                          "rising", rng)
    np.testing.assert_allclose(r, [10 * np.log(4.0), np.inf, np.inf])
    wear = DegradationLaw("exponential", FixedRate(-0.1), "km", 0.5, "assumption")
    np.testing.assert_allclose(time_to_threshold(wear, np.array([1.0]), np.array([-0.1]),
                                                 "falling", rng), [10 * np.log(2.0)])


def test_p_fail_consistent_with_samples():
    rng = np.random.default_rng(2)
    s = rng.gamma(3.0, 10.0, 5000)
    s[:100] = np.inf
    d = RULDistribution(s, 0.0)
    for horizon in (0.0, 5.0, 30.0, 1e9):
        assert d.p_fail(horizon) == pytest.approx((s <= horizon).mean())
    assert d.p_fail(np.array([1.0, 2.0])).shape == (2,)
    assert d.mean() == np.inf
    batch = RULDistribution(np.stack([s, s * 2]), 0.0)
    np.testing.assert_allclose(batch.p_fail(30.0), [(s <= 30).mean(), (2 * s <= 30).mean()])
    assert batch.p_fail(np.array([10.0, 20.0, 30.0])).shape == (2, 3)
    assert batch.quantile(np.array([0.1, 0.5])).shape == (2, 2)
    lo, hi = batch.interval(0.8)
    assert lo.shape == hi.shape == (2,)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(0, 1e6), st.just(float("inf"))), min_size=1, max_size=60),
       st.floats(0.01, 0.99), st.lists(st.floats(0, 2e6), min_size=2, max_size=8))
def test_distribution_properties(samples, level, horizons):
    d = RULDistribution(np.array(samples), 0.0)
    lo, hi = d.interval(level)
    assert lo <= d.median() <= hi
    h = np.sort(np.array(horizons))
    p = d.p_fail(h)
    assert (np.diff(p) >= 0).all() and ((0 <= p) & (p <= 1)).all()
    for q in (0.05, 0.5, 0.95):
        assert d.p_fail(d.quantile(q)) >= q - 1e-12


@pytest.mark.parametrize("t, value, sigma, message", [
    ([0.0], [1.0], None, "at least 2 estimates"),
    ([0.0, 0.0, 1.0], [1.0, 2.0, 3.0], None, r"column t, row 2: expected strictly increasing"),
    ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], None, r"column t, row 3"),
    ([0.0, 1.0], [1.0, np.nan], None, r"column value, row 2: expected a finite number"),
    ([0.0, np.inf], [1.0, 2.0], None, r"column t, row 2"),
    ([0.0, 1.0], [1.0, 2.0], [0.1, 0.0], r"column sigma, row 2: expected a standard deviation > 0"),
    ([0.0, 1.0], ["a", 2.0], None, r"expected numbers"),
])
def test_bad_estimates(t, value, sigma, message):
    with pytest.raises(RULInputError, match=message):
        check_estimates(t, value, sigma, where="f.csv")


def test_rul_from_estimates_defaults():
    t = np.arange(10.0)
    d = rul_from_estimates(t, 1.0 + 0.5 * t, None, "linear", 10.0)
    assert d.median() == pytest.approx((10.0 - 5.5) / 0.5, rel=1e-3)
    crossed = rul_from_estimates(t, 1.0 + 0.5 * t, None, "linear", 4.0, direction="rising")
    assert crossed.method == "crossed" and crossed.p_fail(0.0) == 1.0
    falling = rul_from_estimates(t, 10.0 - 0.5 * t, None, "linear", 2.0)
    assert falling.median() == pytest.approx((5.5 - 2.0) / 0.5, rel=1e-3)
    e = rul_from_estimates(t, np.exp(0.1 * t), None, "exponential", np.exp(2.0))
    assert e.median() == pytest.approx(11.0, rel=0.01) and e.method == "particle"
    rng = np.random.default_rng(0)
    walk = 1.0 + 0.5 * t + np.cumsum(0.05 * rng.standard_normal(t.size))
    w = rul_from_estimates(t, walk, None, "random-walk", 10.0)
    assert w.method == "kalman" and 5 < w.median() < 15
    with pytest.raises(RULInputError, match="one sign"):
        rul_from_estimates(t, t - 3.0, None, "exponential", 10.0)
    with pytest.raises(RULInputError, match="diffusion"):
        rul_from_estimates(t, t, None, "linear", 20.0, diffusion=0.1)


# Prognostic metrics (Saxena, Celaya, Saha, Saha, Goebel, IJPHM 1(1) 2010,
# doi:10.36001/ijphm.2010.v1i1.1336) on hand-computed cases.
# A run to failure at t_EOL = 100, predictions every 20 h from t_P = 0.
TM = np.array([0.0, 20.0, 40.0, 60.0, 80.0])
TRUE_M = 100.0 - TM
POINT = [70.0, 90.0, 63.0, 41.0, 20.5]


def test_horizon_by_hand():
    # band +-0.05 * 100 = 5: |70-100| no, |90-80| no, |63-60| yes, |41-40| yes, |20.5-20| yes
    assert prognostic_horizon(TM, TRUE_M, POINT, alpha=0.05) == 100.0 - 40.0
    # a late miss resets the horizon; a miss at the end means no horizon
    assert prognostic_horizon(TM, TRUE_M, [100, 80, 50, 40, 20], alpha=0.05) == 100.0 - 60.0
    assert prognostic_horizon(TM, TRUE_M, [100, 80, 60, 40, 30], alpha=0.05) == 0.0
    assert prognostic_horizon(TM, TRUE_M, list(TRUE_M), alpha=0.01) == 100.0
    # the first prediction that meets it, whatever follows
    late_miss = [100, 80, 50, 40, 20]
    assert prognostic_horizon(TM, TRUE_M, late_miss, alpha=0.05, sustained=False) == 100.0
    assert prognostic_horizon(TM, TRUE_M, [0, 0, 0, 0, 0], alpha=0.05, sustained=False) == 0.0


def test_alpha_lambda_by_hand():
    # lambda 0.5: t_lambda = 50, first prediction at or after it is t = 60 (r* = 40)
    assert alpha_lambda_accuracy(TM, TRUE_M, POINT, alpha=0.1, lam=0.5) == (True, 1.0)
    assert alpha_lambda_accuracy(TM, TRUE_M, POINT, alpha=0.02, lam=0.5) == (False, 0.0)
    # lambda 0.4: t_lambda = 40 exactly, r* = 60, cone +-20 % = [48, 72] holds 63
    assert alpha_lambda_accuracy(TM, TRUE_M, POINT, alpha=0.2, lam=0.4)[0]
    # a distribution: 3 of 4 samples inside [32, 48]
    dists = [RULDistribution(np.array([x - 1, x, x + 1, x + 30]), t)
             for x, t in zip(POINT, TM, strict=True)]
    assert alpha_lambda_accuracy(TM, TRUE_M, dists, alpha=0.2, lam=0.5) == (True, 0.75)
    assert alpha_lambda_accuracy(TM, TRUE_M, dists, alpha=0.2, lam=0.5, beta=0.8) == (False, 0.75)


def test_relative_accuracy_by_hand():
    assert relative_accuracy(TM, TRUE_M, POINT, lam=0.5) == pytest.approx(1 - 1 / 40)
    ras = [1 - 30 / 100, 1 - 10 / 80, 1 - 3 / 60, 1 - 1 / 40, 1 - 0.5 / 20]
    assert cumulative_relative_accuracy(TM, TRUE_M, POINT) == pytest.approx(np.mean(ras))
    dists = [RULDistribution(np.array([x - 1, x, x + 1, x + 30]), t)
             for x, t in zip(POINT, TM, strict=True)]
    assert relative_accuracy(TM, TRUE_M, dists, lam=0.5, centre="median") == pytest.approx(
        1 - 1 / 40)
    assert relative_accuracy(TM, TRUE_M, dists, lam=0.5, centre="mean") == pytest.approx(
        1 - abs(40 - (41 + 7.5)) / 40)


def test_convergence_by_hand():
    # error 1 on [0, 1), 0 after: the centroid of the unit square, (0.5, 0.5)
    assert convergence([0, 1, 2], [2, 1, 0], [3.0, 1.0, 0.0]) == pytest.approx(math.sqrt(0.5))
    assert convergence(TM, TRUE_M, list(TRUE_M)) == 0.0
    # an error that shrinks converges faster than one that stays
    shrinking = [100 + 20, 80 + 10, 60 + 5, 40 + 2, 20 + 1]
    steady = [100 + 20, 80 + 20, 60 + 20, 40 + 20, 20 + 20]
    assert convergence(TM, TRUE_M, shrinking) < convergence(TM, TRUE_M, steady)


def test_evaluate_collects_them():
    m = evaluate_prognostics(TM, TRUE_M, POINT, alpha=0.1, lam=0.5, horizon_alpha=0.05)
    assert (m.t_p, m.t_eol, m.t_lambda) == (0.0, 100.0, 50.0)
    assert m.horizon == 60.0 and m.alpha_lambda and m.alpha_lambda_mass == 1.0
    assert m.relative_accuracy == pytest.approx(1 - 1 / 40)


@pytest.mark.parametrize("kwargs, message", [
    ({"t": [0, 1], "true_rul": [1.0]}, "as many true RULs"),
    ({"t": [1, 0, 2]}, "strictly increasing"),
    ({"true_rul": [1, -1, 0]}, ">= 0"),
    ({"alpha": 1.5}, "alpha"),
    ({"beta": 0.0}, "beta"),
])
def test_bad_inputs(kwargs, message):
    args = {"t": [0, 1, 2], "true_rul": [2.0, 1.0, 0.5], **kwargs}
    preds = [1.0] * 3
    with pytest.raises(MetricsInputError, match=message):
        evaluate_prognostics(args["t"], args["true_rul"], preds,
                             alpha=args.get("alpha", 0.2), beta=args.get("beta", 0.5))


def _life():
    """Filtered predictions over the life of one linearly degrading unit."""
    rng = np.random.default_rng(3)
    a, thf = 0.011, 2.0
    t = np.arange(0.0, 91.0)
    v = 1.0 + a * t + 0.004 * rng.standard_normal(t.size)
    law = DegradationLaw("linear", NormalRate(0.01, 0.002), "hour", thf, "assumption")
    times = np.arange(5.0, 86.0, 5.0)
    preds = [estimate_rul(t[: int(k) + 1], v[: int(k) + 1], np.full(int(k) + 1, 0.004), law,
                          n_particles=4000) for k in times]
    return times, (thf - 1.0) / a - times, preds


def test_filtered_predictions_over_life():
    times, truth, preds = _life()
    m = evaluate_prognostics(times, truth, preds, alpha=0.2, lam=0.5)
    assert m.alpha_lambda and m.relative_accuracy > 0.9 and m.horizon > 0


def test_alpha_lambda_figure(tmp_path):
    times, truth, preds = _life()
    fig = plot_alpha_lambda(times, truth, preds, alpha=0.2, lam=0.5, horizon_alpha=0.05)
    path = tmp_path / "alpha_lambda.png"
    fig.savefig(path, dpi=100)
    assert path.stat().st_size > 10_000
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time (h)" and len(ax.get_legend().get_texts()) == 4
