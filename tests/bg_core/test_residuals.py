"""Residual evaluation on data: bad data, repairs, batches, thresholds, coherence and
isolation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bg_core.exceptions import DataError
from bg_core.fsm import fault_signature_matrix
from bg_core.residuals import (
    AdaptiveThresholds,
    ResidualResult,
    adaptive_thresholds,
    coherence,
    compile_residuals,
    evaluate_residuals,
    fixed_thresholds,
    isolate,
    isolation_over_time,
)
from tests.bg_core.test_arr import arrs_of, evaluator, model, simulate_frame


@pytest.fixture(scope="module")
def motor_data():
    return simulate_frame("dc_motor")


def _frame(df, **changes):
    out = df.copy()
    out.attrs = dict(df.attrs)
    for k, v in changes.items():
        out[k] = v
    return out


# ----------------------------------------------------------------------------------
# Bad data: a clear error naming the column and row, or an explicit, reported repair
# ----------------------------------------------------------------------------------

def _nan(df):
    w = df["w"].to_numpy().copy()
    w[17] = np.nan
    return _frame(df, w=w)


def _inf(df):
    i = df["i_a"].to_numpy().copy()
    i[3] = np.inf
    return _frame(df, i_a=i)


def _unsorted(df):
    d = df.copy()
    d.attrs = df.attrs
    return d.iloc[[0, 1, 3, 2, *range(4, len(d))]].reset_index(drop=True)


def _duplicate(df):
    d = pd.concat([df.iloc[:5], df.iloc[4:]]).reset_index(drop=True)
    d.attrs = df.attrs
    return d


def _gap(df):
    d = df.drop(index=range(100, 140)).reset_index(drop=True)
    d.attrs = df.attrs
    return d


def _missing(df):
    d = df.drop(columns=["w"])
    d.attrs = df.attrs
    return d


def _units(df):
    d = _frame(df)
    d.attrs["units"] = {**df.attrs["units"], "w": "rpm"}
    return d


def _text(df):
    return _frame(df, w=["x"] * len(df))


def _no_time(df):
    d = df.drop(columns=["t"])
    d.attrs = df.attrs
    return d


def _short(df):
    d = df.iloc[:5].reset_index(drop=True)
    d.attrs = df.attrs
    return d


BAD = [
    (_nan, r"column 'w' is NaN at row 17 \(t = 0\.0085\)"),
    (_inf, r"column 'i_a' is infinite at row 3"),
    (_unsorted, r"not sorted: row 3 \(t = 0\.001\) comes after t = 0\.0015"),
    (_duplicate, r"duplicate time at row 5 \(t = 0\.002\)"),
    (_gap, r"sampling is not uniform: the step before row 100 \(t = 0\.07\) is 0\.0205 s"),
    (_missing, r"missing column 'w' \(sensor of model 'dc_motor', unit rad/s\)"),
    (_units, r"column 'w' is in 'rpm' but the model measures it in 'rad/s'"),
    (_text, r"column 'w' is not numeric"),
    (_no_time, r"no time column 't'"),
    (_short, r"5 samples, but the differentiator needs at least 7"),
]


@pytest.mark.parametrize("spoil, match", BAD, ids=[b[0].__name__ for b in BAD])
def test_bad_data_errors(motor_data, spoil, match):
    """Every kind of bad record raises a DataError that names the column and the row."""
    with pytest.raises(DataError, match=match):
        evaluate_residuals(evaluator("dc_motor"), spoil(motor_data))


@pytest.mark.parametrize("spoil, note", [
    (_nan, "column 'w': 1 NaN value(s) interpolated over time"),
    (_unsorted, "record sorted by time"),
    (_duplicate, "1 duplicate time(s) dropped (first kept)"),
    (_gap, "resampled to a uniform step of 0.0005 s (1961 -> 2001 samples"),
])
def test_repairs_are_reported(motor_data, spoil, note):
    """With repair=True the record is repaired and every repair is in the notes; the
    residuals stay close to those of the clean record."""
    clean = evaluate_residuals(evaluator("dc_motor"), motor_data)
    res = evaluate_residuals(evaluator("dc_motor"), spoil(motor_data), repair=True)
    assert any(n.startswith(note) for n in res.notes), res.notes
    n = min(len(res.t), len(clean.t))
    assert np.quantile(np.abs(res.values[:n] - clean.values[:n]), 0.5) < 1e-3


def test_extra_columns_ignored_and_reported(motor_data):
    res = evaluate_residuals(evaluator("dc_motor"), _frame(motor_data, junk=1.0))
    assert "junk" in res.ignored and "p_L_a" in res.ignored
    with pytest.raises(DataError, match="column 'p_L_a' is not a sensor or input"):
        evaluate_residuals(evaluator("dc_motor"), motor_data, extra="error")


def test_inputs_from_data_or_model(motor_data):
    """Known inputs come from the record when it has them, from the model otherwise."""
    res = evaluate_residuals(evaluator("dc_motor"), motor_data)
    assert res.input_sources == {"U": "model", "TL": "model"}
    u = np.full(len(motor_data), 24.0)
    res2 = evaluate_residuals(evaluator("dc_motor"), _frame(motor_data, U=u))
    assert res2.input_sources["U"] == "data"
    assert np.allclose(res.values, res2.values)
    res3 = evaluate_residuals(evaluator("dc_motor"), _frame(motor_data, U=u + 1.0))
    assert np.allclose(res3["ARR_j_a"] - res["ARR_j_a"], 1.0)


def test_mapping_input_and_no_units_note():
    t = np.linspace(0, 1, 101)
    res = evaluate_residuals(arrs_of("dc_motor"), {"t": t, "i_a": 0 * t, "w": 0 * t})
    assert "the record carries no units; units were not checked" in res.notes
    assert res.to_frame().columns.tolist() == ["t", "ARR_j_a", "ARR_j_m"]


def test_batch_evaluation_matches_single_runs(motor_data):
    """Signals with a leading batch dimension give the same residuals as run by run."""
    ev = evaluator("dc_motor")
    t = motor_data["t"].to_numpy()
    one = {s: motor_data[s].to_numpy() for s in ev.sensors}
    batch = {s: np.stack([v, 1.1 * v, 0.9 * v]) for s, v in one.items()}
    out = ev(t, batch)
    assert out.shape == (2, 3, t.size)
    for k, f in enumerate((1.0, 1.1, 0.9)):
        ref = ev(t, {s: f * v for s, v in one.items()})
        assert np.allclose(out[:, k], ref)


def test_observer_and_integral_initial_values():
    """Integrals start from the record's first sample; the initial storage state is an
    explicit value (0 when not given, reported)."""
    from bg_core.arr import derive_arrs
    from bg_core.elements import Sensor
    from bg_core.types import ElementKind

    arrs = derive_arrs(model("two_tank"), sensors=[Sensor("q12", ElementKind.DF, "v_12")])
    t = np.linspace(0.0, 10.0, 201)
    res = evaluate_residuals(arrs, {"t": t, "q12": 0 * t})
    assert "initial values assumed 0: q_C1(0)" in res.notes
    res2 = evaluate_residuals(arrs, {"t": t, "q12": 0 * t}, initial={"q_C1": 1e-4})
    assert "initial values assumed 0: q_C1(0)" not in res2.notes
    assert not np.allclose(res.values, res2.values)


# ----------------------------------------------------------------------------------
# Thresholds, coherence, isolation
# ----------------------------------------------------------------------------------

def test_fixed_thresholds_k_sigma_and_quantile():
    """Fixed thresholds from healthy runs: k-sigma and a quantile that sets the false-alarm
    rate."""
    rng = np.random.default_rng(1)
    r = rng.normal(0.0, 0.2, size=(200000, 2))
    th = fixed_thresholds(r, k=3.0, names=["a", "b"])
    assert np.allclose(th.values, 0.6, rtol=0.02) and th.method == "k-sigma"
    q = fixed_thresholds(r, false_alarm_rate=0.01, names=["a", "b"])
    rate = (np.abs(r) > q.values).mean(axis=0)
    assert np.allclose(rate, 0.01, rtol=0.05) and q.method == "quantile"
    with pytest.raises(DataError, match=r"false_alarm_rate must be in \(0, 1\)"):
        fixed_thresholds(r, false_alarm_rate=1.5)


def test_adaptive_thresholds_follow_the_tolerances(motor_data):
    """Djeziri, Merzouki, Ould Bouamama, Dauphin-Tanguy, "Robust fault diagnosis by using
    bond graph approach", IEEE/ASME Trans. Mechatronics 12(6) (2007) 599-611 (first-order
    form): a(t) = sum |dr/dtheta| tol |theta|; for the
    DC motor's ARR1 that is |i| tol_R R + |di/dt| tol_L L + |w| tol_Psi Psi."""
    arrs = arrs_of("dc_motor")
    ad = adaptive_thresholds(arrs, motor_data)
    assert isinstance(ad, AdaptiveThresholds) and ad.values.shape == (len(motor_data), 2)
    bg = model("dc_motor")
    i = motor_data["i_a"].to_numpy()
    w = motor_data["w"].to_numpy()
    from scipy.signal import savgol_filter

    di = savgol_filter(i, 7, 3, deriv=1, delta=float(motor_data.t[1] - motor_data.t[0]))
    p = {n: bg.parameters[n] for n in ("Ra", "La", "Psi")}
    expect = (np.abs(i) * p["Ra"].tolerance * p["Ra"].value
              + np.abs(di) * p["La"].tolerance * p["La"].value
              + np.abs(w) * p["Psi"].tolerance * p["Psi"].value)
    assert np.allclose(ad.values[:, 0], expect, rtol=1e-6, atol=1e-9)
    double = adaptive_thresholds(arrs, motor_data, tolerances={k: 2 * v.tolerance
                                                               for k, v in bg.parameters.items()})
    assert np.allclose(double.values, 2 * ad.values)


def test_coherence_and_isolation_of_an_armature_fault():
    """An armature-resistance fault fires ARR1 only; the candidates are the faults with
    signature (1, 0): Ra, La and U (Isermann 2011, sec. 6.1: not isolable)."""
    arrs = arrs_of("dc_motor")
    nominal = evaluate_residuals(evaluator("dc_motor"), simulate_frame("dc_motor"))
    th = fixed_thresholds(nominal, k=6.0)
    faulty = evaluate_residuals(evaluator("dc_motor"),
                                simulate_frame("dc_motor", {"Ra": 1.52 * 1.3}))
    coh = coherence(faulty, {n: max(v, 0.06) for n, v in th.to_dict().items()},
                    persistence=3)
    assert coh.values[:, 0].any() and not coh.values[:, 1].any()
    fsm = fault_signature_matrix(arrs)
    iso = isolate({"ARR_j_a": 1, "ARR_j_m": 0}, fsm)
    assert iso.status == "ambiguous" and iso.candidates == ("Ra", "La", "U")
    assert isolate([0, 0], fsm).status == "normal"
    assert isolate([1, 1], fsm).candidates == ("Psi", "i_a", "w")
    trace = isolation_over_time(coh, fsm)
    assert {s[2].status for s in trace.segments} <= {"normal", "ambiguous"}
    assert coh.first_alarm()["ARR_j_m"] is None
    with pytest.raises(DataError, match="no threshold for 'ARR_j_m'"):
        coherence(faulty, {"ARR_j_a": 1.0})


def test_persistence_filters_single_spikes():
    res = ResidualResult("m", np.arange(6.0), ("r",),
                         np.array([[0.0], [5.0], [0.0], [5.0], [5.0], [5.0]]), None, {}, (), ())
    assert coherence(res, {"r": 1.0}).values[:, 0].sum() == 4
    assert coherence(res, {"r": 1.0}, persistence=3).values[:, 0].tolist() == [
        False, False, False, False, False, True]


def test_compile_subset_and_scale(motor_data):
    ev = compile_residuals(arrs_of("dc_motor"), names=["ARR_j_m"])
    res = evaluate_residuals(ev, motor_data, scale=True)
    assert res.names == ("ARR_j_m",) and res.scale.shape == res.values.shape
    assert np.all(res.scale >= np.abs(res.values) - 1e-12)


# ----------------------------------------------------------------------------------
# Non-finite residuals on finite data, non-finite data, epoch time stamps
# ----------------------------------------------------------------------------------


def _huge(df):
    """A finite but extreme sensor sample: the differentiator overflows around it."""
    i = df["i_a"].to_numpy().copy()
    i[300] = 1e308
    return _frame(df, i_a=i)


def test_overflowing_sample_is_flagged_invalid_not_quiet(motor_data):
    """A 1e308 sample makes residual samples non-finite: they are flagged invalid in the
    result, its frame and the coherence vector (never 'no alarm'), with a note."""
    res = evaluate_residuals(evaluator("dc_motor"), _huge(motor_data))
    bad = ~np.isfinite(res.values)
    assert bad.any(), "the test needs a record that overflows the operators"
    np.testing.assert_array_equal(res.invalid, bad)
    assert not res.invalid.flags.writeable
    assert any("flagged invalid" in n and "ARR_j_a" in n for n in res.notes), res.notes
    frame = res.to_frame()
    assert [c for c in frame.columns if c.endswith("_invalid")] == [
        "ARR_j_a_invalid", "ARR_j_m_invalid"]
    np.testing.assert_array_equal(frame["ARR_j_a_invalid"].to_numpy(), bad[:, 0].astype(int))
    coh = coherence(res, {"ARR_j_a": 1.0, "ARR_j_m": 1.0})
    np.testing.assert_array_equal(coh.invalid, bad)
    assert not coh.values[bad].any()
    table = coh.to_frame()
    col = table["ARR_j_a"]
    assert col.isna().to_numpy().tolist() == bad[:, 0].tolist()  # missing, not 0
    assert (table["ARR_j_a_invalid"] == bad[:, 0]).all()
    fsm = fault_signature_matrix(arrs_of("dc_motor"))
    trace = isolation_over_time(coh, fsm)
    invalid = [(a, b) for a, b, iso in trace.segments if iso.status == "invalid"]
    t_bad = res.t[bad.any(axis=1)]
    assert invalid and invalid[0][0] == t_bad[0] and invalid[-1][1] == t_bad[-1]
    assert "x" in "".join(trace.to_frame()["pattern"])


def test_clean_records_have_no_invalid_flags(motor_data):
    res = evaluate_residuals(evaluator("dc_motor"), motor_data)
    assert res.invalid.shape == res.values.shape and not res.invalid.any()
    assert not any(c.endswith("_invalid") for c in res.to_frame().columns)
    coh = coherence(res, {"ARR_j_a": 1.0, "ARR_j_m": 1.0})
    assert not coh.invalid.any()
    assert coh.to_frame()["ARR_j_a"].dtype == int


def test_non_finite_threshold_is_invalid_not_quiet():
    res = ResidualResult("m", np.arange(3.0), ("r",), np.array([[0.], [5.], [5.]]), None,
                         {}, (), ())
    coh = coherence(res, {"r": float("nan")})
    assert coh.invalid[:, 0].all() and not coh.values.any()


@pytest.mark.parametrize("value, what", [(np.nan, "NaN"), (np.inf, "infinite"),
                                         (-np.inf, "infinite")])
def test_non_finite_sensor_data_is_rejected_naming_column_row_and_time(motor_data, value,
                                                                       what):
    """Non-finite sensor data without repair: a one-line error naming the column, the row
    and the time, and both ways to repair (library keyword and CLI flag)."""
    w = motor_data["w"].to_numpy().copy()
    w[40] = value
    with pytest.raises(DataError) as info:
        evaluate_residuals(evaluator("dc_motor"), _frame(motor_data, w=w))
    msg = str(info.value)
    assert f"column 'w' is {what} at row 40 (t = 0.02)" in msg and "\n" not in msg
    assert "repair=True (CLI: --repair)" in msg


def test_epoch_offset_time_stamps_are_uniform(motor_data):
    """t = 1e9 + k*dt is uniform sampling (the differences jitter by one ulp of 1e9):
    accepted without repair, with residuals close to those on t = k*dt.  The inputs come
    from the record (the model's inputs are expressions of model time)."""
    t = motor_data["t"].to_numpy()
    inputs = {"U": np.full(t.size, 24.0), "TL": 0.1 * (t > 0.5)}
    clean = evaluate_residuals(evaluator("dc_motor"), _frame(motor_data, **inputs))
    shifted = _frame(motor_data, t=1e9 + t, **inputs)
    assert np.ptp(np.diff(shifted["t"].to_numpy())) > 1e-6 * (t[1] - t[0])  # jitter
    res = evaluate_residuals(evaluator("dc_motor"), shifted)
    assert res.t[0] == 1e9 and not any("resampled" in n for n in res.notes)
    scale = np.max(np.abs(clean.values), axis=0)
    assert np.max(np.abs(res.values - clean.values) / scale) < 1e-3


def test_epoch_offset_gap_is_still_found(motor_data):
    d = _gap(motor_data)
    d["t"] = 1e9 + d["t"]
    with pytest.raises(DataError, match=r"sampling is not uniform: the step before row 100 "
                                        r".*pass repair=True \(CLI: --repair\)"):
        evaluate_residuals(evaluator("dc_motor"), d)


def test_time_stamps_too_coarse_for_the_step(motor_data):
    d = _frame(motor_data, t=1e11 + motor_data["t"].to_numpy())
    with pytest.raises(DataError, match="subtract the start time"):
        evaluate_residuals(evaluator("dc_motor"), d)


# ----------------------------------------------------------------------------------
# Int(.) quadrature on the sample grid
# ----------------------------------------------------------------------------------

def _quadrature(y, t):
    import bg_core._residual_evaluator as evaluator_module

    start, weights = evaluator_module._interval_weights(t, evaluator_module.INT_DEGREE)
    return evaluator_module._cumulative_integral(y, start, weights)


@pytest.mark.parametrize("uniform", [True, False])
def test_int_of_a_sinusoid_beats_the_trapezoid(uniform):
    """Int cos(w t) with ten samples per period (100 Hz at 1 kHz, w dt = 2 pi / 10).

    The trapezoidal rule's gain error is 1 - (w dt / 2) / tan(w dt / 2) = 3.3 %; the
    sliding degree-5 interpolant's is 1.9e-4 (W. H. Press et al., *Numerical Recipes*,
    3rd ed., 2007, sec. 4.1).  Over 20 periods the largest error against the exact
    integral, relative to its amplitude 1/w, is below 5e-4 (measured 2.9e-4) and at least
    50 times below the trapezoid's; on a grid jittered by up to 20 % of the step below
    1.5e-3 (measured 7.8e-4), again at least 50 times below the trapezoid's.
    """
    from scipy.integrate import cumulative_trapezoid

    w = 2 * np.pi * 100.0
    t = np.arange(201) / 1000.0
    if not uniform:
        rng = np.random.default_rng(7)
        t = t + np.r_[0.0, rng.uniform(-2e-4, 2e-4, t.size - 2), 0.0]
    exact = np.sin(w * t) / w
    new = np.abs(_quadrature(np.cos(w * t), t) - exact).max() * w
    trap = np.abs(cumulative_trapezoid(np.cos(w * t), t, initial=0.0) - exact).max() * w
    assert trap > 0.02
    assert new < (5e-4 if uniform else 1.5e-3)
    assert new * 50 < trap


@pytest.mark.parametrize("n", [3, 4, 6, 7, 50])
def test_int_is_exact_for_low_degree_polynomials(n):
    """Simpson's rule integrates a cubic exactly over a pair of equal intervals (to
    rounding), a quadratic everywhere; with four or more samples every interval is exact
    for a cubic, with six or more for a quintic.  Uniform and jittered (non-uniform, steps
    within 20 % of the mean) grids, with a batch axis."""
    rng = np.random.default_rng(n)
    step = 2.0 / (n - 1)
    jitter = np.r_[0.0, rng.uniform(-0.2, 0.2, n - 2), 0.0] * step
    grids = (np.linspace(0.0, 2.0, n), np.linspace(0.0, 2.0, n) + jitter)
    for uniform, t in zip((True, False), grids, strict=True):
        y = np.stack([1.0 - 2.0 * t + 0.5 * t**2 - 0.7 * t**3, t**5 - t**4])
        exact = np.stack([t - t**2 + t**3 / 6 - 0.175 * t**4, t**6 / 6 - t**5 / 5])
        got = _quadrature(y, t)
        assert got.shape == y.shape
        if n == 3:  # one quadratic; on a uniform grid Simpson's rule, exact for a cubic
            if uniform:
                assert abs(got[0, -1] - exact[0, -1]) < 1e-12
            quad = _quadrature(np.stack([t**2 - t, 3.0 + 0 * t]), t)
            assert np.allclose(quad, np.stack([t**3 / 3 - t**2 / 2, 3.0 * t]), rtol=0,
                               atol=1e-12)
            continue
        assert np.allclose(got[0], exact[0], rtol=0, atol=1e-12)
        if n >= 6:
            assert np.allclose(got[1], exact[1], rtol=0, atol=1e-11)


def test_int_on_short_records_and_batches():
    """One sample: zero; two: the trapezoid; a batch axis is the same as lane by lane."""
    assert np.array_equal(_quadrature(np.array([[3.0], [4.0]]), np.array([1.0])),
                          np.zeros((2, 1)))
    got = _quadrature(np.array([[1.0, 3.0]]), np.array([0.0, 0.5]))
    assert np.allclose(got, [[0.0, 1.0]])
    t = np.linspace(0.0, 1.0, 31)
    y = np.stack([np.sin(3 * t), np.exp(t), t**2])
    batch = _quadrature(y, t)
    for k in range(3):
        assert np.array_equal(batch[k], _quadrature(y[k], t))


def test_int_on_a_clustered_grid_does_not_amplify_noise():
    """A burst of tiny steps among wide ones: no interval weight exceeds 4 times its step
    (the trapezoid's is 1), so white noise is not amplified, and the integral of a smooth
    signal is still at least as accurate as the trapezoid's."""
    from scipy.integrate import cumulative_trapezoid

    import bg_core._residual_evaluator as evaluator_module

    t = np.unique(np.r_[np.linspace(0.0, 1.0, 20), np.linspace(0.5, 0.5001, 10)])
    start, weights = evaluator_module._interval_weights(t, evaluator_module.INT_DEGREE)
    assert np.all(np.abs(weights).sum(axis=1) <= 4.0 * np.diff(t) * (1 + 1e-12))
    w = 2 * np.pi * 5.0
    exact = np.sin(w * t) / w
    new = np.abs(_quadrature(np.cos(w * t), t) - exact).max()
    trap = np.abs(cumulative_trapezoid(np.cos(w * t), t, initial=0.0) - exact).max()
    assert new <= trap
