"""The compiled batch engine against the reference path, and its contracts.

Accuracy is checked against :func:`bg_core.simulate.simulate` (``solve_ivp``) run at
tight tolerances: with ``rtol=1e-8, atol=1e-10`` the batch engine must stay within
``TOL = 2e-5`` of each signal's range plus ``ABS = 1e-8`` (100 atol, for signals that stay
at noise level) at every sample, on every model shipped in ``data/models`` (whatever is
there), for both methods, and on random parameter sets.  Batch-size and order
independence, isolation of failing scenarios and thread-count independence are checked
*exactly* (bit for bit): every scenario has its own step size control, so nothing about
its neighbours can leak into it.
"""

from __future__ import annotations

import math
import shutil
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bg_core.batch import (
    BatchKernel,
    BatchResult,
    compile_batch,
    simulate_batch,
    stiffness_estimate,
)
from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.exceptions import BondGraphError, BondGraphWarning, SimulationError
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.simulate import compile_numeric, simulate

#: Stated accuracy at ``rtol=1e-8, atol=1e-10``: |error| <= TOL * range + ABS per signal.
TOL = 2e-5
ABS = 1e-8
#: Simulated horizon per shipped model (s); any other model file gets DEFAULT_HORIZON.
#: (emu_traction: the V/f ramp starts at 1 s.)
HORIZON = {"two_tank": 20000.0, "emu_traction": 2.0, "dissertation_emu": 1.2}
DEFAULT_HORIZON = 1.0

MODEL_FILES = sorted(MODEL_DIR.glob("*.toml"))


def _eqs(bg):
    return derive_state_equations(bg, assign_causality(bg))


_EQS: dict[str, object] = {}
_KERNELS: dict[str, BatchKernel] = {}


def eqs_of(name: str):
    """Equations of a shipped model (cached for the module)."""
    if name not in _EQS:
        _EQS[name] = _eqs(load_model(MODEL_DIR / f"{name}.toml"))
    return _EQS[name]


def kernel_of(name: str) -> BatchKernel:
    """Compiled kernel of a shipped model (cached for the module)."""
    if name not in _KERNELS:
        _KERNELS[name] = compile_batch(eqs_of(name))
    return _KERNELS[name]


def _scaled_error(a: np.ndarray, ref: np.ndarray) -> float:
    """max |a - ref| over samples, per column in units of TOL * range + ABS, times TOL.

    Below TOL means: every signal within TOL of its range plus ABS.
    """
    if ref.size == 0:
        return 0.0
    allowed = TOL * np.ptp(ref, axis=0) + ABS
    return float(np.max(np.abs(a - ref) / allowed)) * TOL


def test_every_model_file_is_collected():
    """The shipped-model tests below run on every file in data/models (none skipped)."""
    assert MODEL_FILES, f"no model files in {MODEL_DIR}"
    assert {"dc_motor", "series_rlc", "two_tank"} <= {p.stem for p in MODEL_FILES}


@pytest.mark.parametrize("path", MODEL_FILES, ids=[p.stem for p in MODEL_FILES])
def test_agrees_with_reference_on_shipped_model(path: Path):
    """Both methods match solve_ivp at tight tolerances on every shipped model.

    A model that cannot be simulated must be refused by both paths alike (not skipped).
    """
    bg = load_model(path)
    eqs = _eqs(bg)
    t_end = HORIZON.get(path.stem, DEFAULT_HORIZON)
    te = np.linspace(0.0, t_end, 121)
    if eqs.unsolved_loops():
        with pytest.raises(SimulationError):
            compile_batch(eqs)
        with pytest.raises(SimulationError):
            simulate(eqs, t_end)
        return
    kernel = compile_batch(eqs)
    assert kernel.backend == "c"
    _EQS[path.stem], _KERNELS[path.stem] = eqs, kernel
    tight = (1e-9, 1e-11) if eqs.n_states > 6 else (1e-10, 1e-12)
    ref = simulate(eqs, t_end, t_eval=te, rtol=tight[0], atol=tight[1])
    assert ref.success, ref.message
    for method in ("dopri5", "rodas4"):
        res = simulate_batch(kernel, None, t_end, t_eval=te, method=method, rtol=1e-8,
                             atol=1e-10)
        assert res.status.tolist() == [0], res.message
        assert res.x.shape == (1, te.size, eqs.n_states)
        assert _scaled_error(res.x[0], ref.x) < TOL, method
        assert _scaled_error(res.y[0], ref.y) < TOL, method


def test_compiled_functions_match_the_reference_functions():
    """rhs, Jacobian and outputs of the C kernel equal the lambdified ones at random points."""
    rng = np.random.default_rng(7)
    for name in ("dc_motor", "two_tank", "emu_traction"):
        if not (MODEL_DIR / f"{name}.toml").is_file():
            continue
        eqs, k = eqs_of(name), kernel_of(name)
        nm = compile_numeric(eqs)
        p = np.asarray(eqs.param_values, dtype=float)
        for t in (0.05, 0.7, 1.9):
            x = rng.normal(size=eqs.n_states)
            u = nm.inputs(t, p)
            np.testing.assert_allclose(k.evaluate("rhs", t, x),
                                       np.asarray(nm.rhs(t, x, p, u), dtype=float),
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(k.evaluate("outputs", t, x),
                                       np.asarray(nm.out(t, x, p, u), dtype=float),
                                       rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(k.evaluate("jacobian", t, x), nm.jacobian(t, x, p, u),
                                       rtol=1e-9, atol=1e-9)


def test_breakpoints_come_from_conditions_on_time():
    """dc_motor's load torque steps at t > 0.5: the integrator stops exactly there."""
    k = kernel_of("dc_motor")
    np.testing.assert_array_equal(k.evaluate("breakpoints", 0.0, [0.0, 0.0]), [0.5])


#: A model whose laws and inputs call every function of the expression language.
ALL_FUNCTIONS_MODEL = textwrap.dedent("""
    bonds = ["S -> j", "j -> I1", "j -> R1", "j -> R2", "j -> C1"]
    [parameters]
    a = 0.5
    b = 2.0
    [inputs]
    u = "sat(sin(3*t), -0.5, 0.5) + step(t - 0.3) + where(t > 0.6, 0.2, -0.1) + max(t - 0.8, 0) + min(t, 0.1)"
    [elements]
    S  = { type = "Se", effort = "u" }
    j  = { type = "1" }
    I1 = { type = "I", law = "f = p/(1 + 0.1*tanh(p)^2)" }
    R1 = { type = "R", law = "e = a*f + 0.1*sign(f)*(sqrt(abs(f) + 0.04) - 0.2) + 0.05*atan(f) + 0.01*sinh(f)" }
    R2 = { type = "R", law = "e = 0.01*atan2(f, 2 + tanh(f)) + 0.01*asin(0.5*tanh(f)) + 0.01*acos(0.5*tanh(f)) + 0.01*tan(0.1*tanh(f))" }
    C1 = { type = "C", law = "e = q/b + 0.01*exp(-q*q) + 0.01*log(1 + q*q) + 0.01*cos(q) + 0.001*cosh(q) + 0.01*max(q, 0) + 0.01*min(q, -0.1)" }
    [sensors]
    v = { type = "De", at = "C1" }
    i = { type = "Df", at = "I1" }
""")  # noqa: E501


def test_every_expression_function_compiles_and_matches():
    """Piecewise (comparisons, step, where), min/max/sat, abs, sign and every
    transcendental function of bg_core.expressions.FUNCTIONS: the C right-hand side equals
    sympy's, the Jacobian its central differences, the switching times of t are found,
    and both methods track a tight DOP853 run."""
    import re

    import sympy
    from scipy.integrate import solve_ivp

    from bg_core.equations import T
    from bg_core.expressions import FUNCTIONS

    used = set(re.findall(r"([a-z0-9]+)\(", ALL_FUNCTIONS_MODEL))
    assert set(FUNCTIONS) <= used, f"not covered: {sorted(set(FUNCTIONS) - used)}"
    eqs = _eqs(loads_model(ALL_FUNCTIONS_MODEL))
    k = compile_batch(eqs)
    assert k.backend == "c" and k.symbolic_jacobian
    assert sorted(k.evaluate("breakpoints", 0.0, [0.0, 0.0])) == [0.1, 0.3, 0.6, 0.8]
    inputs = dict(zip(eqs.inputs, eqs.input_exprs, strict=True))
    rhs = [e.xreplace(inputs) for e in eqs.rhs]
    f = sympy.lambdify((T, list(eqs.states), list(eqs.params)), rhs, modules="numpy")
    p = list(eqs.param_values)
    rng = np.random.default_rng(11)
    for t in (0.05, 0.35, 0.7, 0.95):
        x = rng.normal(size=2)
        np.testing.assert_allclose(k.evaluate("rhs", t, x), f(t, x, p), rtol=1e-13, atol=1e-14)
        fd = np.column_stack([(np.array(f(t, x + d, p)) - np.array(f(t, x - d, p))) / 2e-6
                              for d in np.eye(2) * 1e-6])
        np.testing.assert_allclose(k.evaluate("jacobian", t, x), fd, rtol=1e-6, atol=1e-8)
    te = np.linspace(0.0, 1.2, 121)
    ref = solve_ivp(lambda t, x: f(t, x, p), (0.0, 1.2), [0.0, 0.0], method="DOP853",
                    t_eval=te, rtol=1e-11, atol=1e-13)
    for method in ("dopri5", "rodas4"):
        res = simulate_batch(k, None, 1.2, t_eval=te, method=method, rtol=1e-8, atol=1e-10)
        assert res.status[0] == 0
        assert _scaled_error(res.x[0], ref.y.T) < TOL, method


# ----------------------------------------------------------------------------------
# Random parameter sets
# ----------------------------------------------------------------------------------


_NM: dict[str, object] = {}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["dc_motor", "series_rlc", "two_tank"]),
       st.lists(st.lists(st.floats(0.8, 1.2), min_size=5, max_size=5), min_size=1,
                max_size=20),
       st.sampled_from(["dopri5", "rodas4"]))
def test_random_parameter_sets_match_reference(name, factors, method):
    """Parameters scaled by factors in [0.8, 1.2]: each scenario of one batch matches its
    own reference run to TOL."""
    eqs, k = eqs_of(name), kernel_of(name)
    nm = _NM.setdefault(name, compile_numeric(eqs))
    names = [p.name for p in eqs.params]
    nominal = dict(zip(names, eqs.param_values, strict=True))
    sets = [{n: nominal[n] * f for n, f in zip(names, fs, strict=False)} for fs in factors]
    t_end = HORIZON.get(name, DEFAULT_HORIZON)
    te = np.linspace(0.0, t_end, 41)
    res = simulate_batch(k, sets, t_end, t_eval=te, method=method, rtol=1e-8, atol=1e-10)
    assert np.all(res.status == 0), res.message
    for s, pset in enumerate(sets):
        ref = simulate(nm, t_end, t_eval=te, params=pset, rtol=1e-10, atol=1e-12)
        assert _scaled_error(res.x[s], ref.x) < TOL
        assert _scaled_error(res.y[s], ref.y) < TOL


# ----------------------------------------------------------------------------------
# Independence of batch size, order and workers (exact)
# ----------------------------------------------------------------------------------


def _traction_or_motor() -> str:
    return "emu_traction" if (MODEL_DIR / "emu_traction.toml").is_file() else "dc_motor"


def _random_sets(eqs, n: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    names = [p.name for p in eqs.params]
    nominal = dict(zip(names, eqs.param_values, strict=True))
    pick = names[: min(6, len(names))]
    return [{q: nominal[q] * rng.uniform(0.8, 1.2) for q in pick} for _ in range(n)]


@pytest.mark.parametrize("method", ["dopri5", "rodas4"])
def test_results_do_not_depend_on_batch_size_order_or_workers(method):
    name = _traction_or_motor()
    eqs, k = eqs_of(name), kernel_of(name)
    t_end = 1.3
    sets = _random_sets(eqs, 37, seed=1)
    full = simulate_batch(k, sets, t_end, n_points=31, method=method, workers=1)
    assert np.all(full.status == 0), full.message
    perm = np.random.default_rng(2).permutation(len(sets))
    shuffled = simulate_batch(k, [sets[i] for i in perm], t_end, n_points=31, method=method,
                              workers=2)
    np.testing.assert_array_equal(shuffled.x, full.x[perm])
    np.testing.assert_array_equal(shuffled.y, full.y[perm])
    np.testing.assert_array_equal(shuffled.n_steps, full.n_steps[perm])
    for size in (1, 5, 16, 17):
        part = simulate_batch(k, sets[3:3 + size], t_end, n_points=31, method=method)
        np.testing.assert_array_equal(part.x, full.x[3:3 + size])
        np.testing.assert_array_equal(part.y, full.y[3:3 + size])


def test_failing_scenarios_do_not_disturb_their_neighbours():
    """C = 0 (infinite derivative), R = -1e4 (exponential blow-up to overflow) and a NaN
    parameter fail with a reason; every other scenario is bit-for-bit what it is alone."""
    eqs, k = eqs_of("series_rlc"), kernel_of("series_rlc")
    good = _random_sets(eqs, 20, seed=3)
    bad = {4: {"C": 0.0}, 9: {"R": -1.0e4}, 15: {"R": math.nan}}
    mixed = list(good)
    for i, b in bad.items():
        mixed[i] = b
    for method in ("dopri5", "rodas4"):
        res = simulate_batch(k, mixed, 0.5, n_points=51, method=method)
        alone = simulate_batch(k, [g for i, g in enumerate(good) if i not in bad], 0.5,
                               n_points=51, method=method)
        ok = [i for i in range(len(mixed)) if i not in bad]
        np.testing.assert_array_equal(res.x[ok], alone.x)
        np.testing.assert_array_equal(res.y[ok], alone.y)
        assert np.all(res.status[ok] == 0)
        assert res.status[4] == -2 and "non-finite at t = 0 s" in res.message[4]
        assert res.status[9] == -2 and "non-finite" in res.message[9]
        assert res.status[15] == -4 and res.message[15] == "invalid input: parameter 'R' is nan"
        assert np.isnan(res.x[15]).all()
        # the blow-up's trajectory is kept up to where it failed
        assert not np.isnan(res.x[9, 0]).any() and np.isnan(res.x[9, -1]).all()
        assert not res.success[9] and res.success[0]


def test_finite_time_blow_up_is_reported_as_a_step_size_collapse():
    """dq/dt = k q^2, q(0) = 1 blows up at t = 1/k."""
    eqs = _eqs(loads_model(textwrap.dedent("""
        bonds = ["S -> C"]
        [parameters]
        k = 1.0
        [elements]
        S = { type = "MSf", flow = "k*q_C^2" }
        C = { type = "C", c = "1" }
    """)))
    k = compile_batch(eqs)
    res = simulate_batch(k, [{"k": 1.0}, {"k": 0.25}], 2.0, x0={"q_C": 1.0}, n_points=5)
    assert res.status[1] == 0
    np.testing.assert_allclose(res.x[1, -1, 0], 1.0 / (1.0 - 0.25 * 2.0), rtol=1e-6)
    assert res.status[0] in (-2, -3)
    t_fail = float(res.message[0].rsplit("t = ", 1)[1].split()[0])
    assert abs(t_fail - 1.0) < 1e-3


def test_step_budget_is_reported():
    k = kernel_of("series_rlc")
    res = simulate_batch(k, None, 0.5, max_steps=10)
    assert res.status[0] == -1
    assert res.message[0].startswith("more than 10 steps needed")


# ----------------------------------------------------------------------------------
# Parameter changes during the run
# ----------------------------------------------------------------------------------


def _chained_reference(eqs, t_end, t_change, before, after, te, x0=None):
    """Two reference runs: [0, t_change] with `before`, then [t_change, t_end]."""
    nm = compile_numeric(eqs)
    first = te[te <= t_change]
    r1 = simulate(nm, t_change, t_eval=np.unique(np.r_[first, t_change]), params=before,
                  x0=x0, rtol=1e-10, atol=1e-12)
    second = te[te > t_change]
    r2 = simulate(nm, t_end, t_start=t_change, t_eval=np.r_[t_change, second],
                  x0=r1.x[-1], params={**before, **after}, rtol=1e-10, atol=1e-12)
    x = np.vstack([r1.x[np.isin(r1.t, first)], r2.x[1:]])
    y = np.vstack([r1.y[np.isin(r1.t, first)], r2.y[1:]])
    return x, y


@pytest.mark.parametrize("method", ["dopri5", "rodas4"])
def test_mid_run_change_equals_two_chained_reference_runs(method):
    """A fault at t = 0.35 s (armature resistance doubled) on dc_motor, shared by all
    scenarios, and per scenario at different times."""
    eqs, k = eqs_of("dc_motor"), kernel_of("dc_motor")
    te = np.linspace(0.0, 1.0, 101)
    base = {"Ra": 1.52}
    res = simulate_batch(k, [base, {"Ra": 1.3}], 1.0, t_eval=te, method=method,
                         changes=[(0.35, {"Ra": 3.04})], rtol=1e-8, atol=1e-10)
    assert np.all(res.status == 0)
    for s, before in enumerate([base, {"Ra": 1.3}]):
        x, y = _chained_reference(eqs, 1.0, 0.35, before, {"Ra": 3.04}, te)
        assert _scaled_error(res.x[s], x) < TOL
        assert _scaled_error(res.y[s], y) < TOL
    # per-scenario changes, one of them at a sample time and one with no change
    per = [[(0.35, {"Ra": 3.04})], [(0.6, {"Ra": 2.0, "b": 1e-3})], []]
    res2 = simulate_batch(k, [base, base, base], 1.0, t_eval=te, method=method, changes=per,
                          rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(res2.x[0], res.x[0])
    x, y = _chained_reference(eqs, 1.0, 0.6, base, {"Ra": 2.0, "b": 1e-3}, te)
    assert _scaled_error(res2.x[1], x) < TOL
    ref = simulate(eqs, 1.0, t_eval=te, params=base, rtol=1e-10, atol=1e-12)
    assert _scaled_error(res2.x[2], ref.x) < TOL


def test_mid_run_change_on_the_traction_model():
    """A rotor-resistance fault (+50 %) starting at 1.25 s, during the start-up ramp
    (which begins at 1 s), Rosenbrock method."""
    name = _traction_or_motor()
    eqs, k = eqs_of(name), kernel_of(name)
    par = "motor.Rr" if name == "emu_traction" else "Ra"
    nominal = dict(zip([p.name for p in eqs.params], eqs.param_values, strict=True))
    te = np.linspace(0.0, 1.6, 81)
    res = simulate_batch(k, None, 1.6, t_eval=te, method="rodas4",
                         changes=[(1.25, {par: 1.5 * nominal[par]})], rtol=1e-8, atol=1e-10)
    assert res.status[0] == 0
    x, y = _chained_reference(eqs, 1.6, 1.25, {}, {par: 1.5 * nominal[par]}, te)
    assert _scaled_error(res.x[0], x) < TOL
    assert _scaled_error(res.y[0], y) < TOL


# ----------------------------------------------------------------------------------
# Kernel cache, fallback, method choice
# ----------------------------------------------------------------------------------


def test_disk_cache_is_hit_on_the_second_compile(tmp_path, monkeypatch):
    monkeypatch.setenv("BG_PROGNOSIS_CACHE", str(tmp_path))
    eqs = eqs_of("series_rlc")
    first = compile_batch(eqs)
    assert not first.cache_hit and Path(first.path).parent.parent == tmp_path
    # forget the kernels loaded in this process: the second compile must come from disk
    import bg_core._batch_kernel as kernel_module

    monkeypatch.setattr(kernel_module, "LOADED_KERNELS", {})
    t0 = time.perf_counter()
    second = compile_batch(eqs)
    assert second.cache_hit and second.path == first.path and second.key == first.key
    assert time.perf_counter() - t0 < 1.0
    a = simulate_batch(first, None, 0.5)
    b = simulate_batch(second, None, 0.5)
    np.testing.assert_array_equal(a.x, b.x)
    # another model is another library (the integrator object is shared)
    other = compile_batch(eqs_of("dc_motor"))
    assert not other.cache_hit and other.key != first.key and other.path != first.path


def test_falls_back_to_the_reference_path_without_a_compiler():
    eqs = eqs_of("dc_motor")
    with pytest.warns(BondGraphWarning, match="falling back to the reference path"):
        k = compile_batch(eqs, compiler="no-such-compiler-bgp")
    assert k.backend == "reference"
    te = np.linspace(0, 1, 51)
    sets = [{"Ra": 1.52}, {"Ra": 2.0}]
    ref = simulate_batch(k, sets, 1.0, t_eval=te, changes=[(0.3, {"J": 3e-3})], rtol=1e-9,
                         atol=1e-11)
    fast = simulate_batch(kernel_of("dc_motor"), sets, 1.0, t_eval=te,
                          changes=[(0.3, {"J": 3e-3})], rtol=1e-9, atol=1e-11)
    assert ref.backend == "reference" and np.all(ref.status == 0)
    for s in range(2):
        assert _scaled_error(fast.x[s], ref.x[s]) < 1e-4


def test_auto_method_follows_the_stiffness_estimate():
    rlc = kernel_of("series_rlc")
    assert simulate_batch(rlc, None, 0.5, n_points=3).method == "dopri5"
    name = _traction_or_motor()
    if name == "emu_traction":
        k = kernel_of(name)
        rate = stiffness_estimate(k, 0.0, np.zeros(k.eqs.n_states))
        assert rate > 1e3  # wheel-rail creep at standstill
        assert simulate_batch(k, None, 1.0, n_points=3).method == "rodas4"
    assert simulate_batch(rlc, None, 0.5, n_points=3, method="rodas4").method == "rodas4"


def test_model_without_states_evaluates_its_outputs():
    eqs = eqs_of("parallel_resistors")
    res = simulate_batch(eqs, [{"R1": 2.0}, {"R1": 4.0}], 1.0, n_points=3,
                         changes=[(0.5, {"R2": 6.0})])
    assert res.x.shape == (2, 3, 0)
    np.testing.assert_allclose(res.y[:, :, 0], [[3.0, 3.0, 3.0], [1.5, 1.5, 1.5]])
    np.testing.assert_allclose(res.y[:, :, 1], [[2.0, 2.0, 1.0], [2.0, 2.0, 1.0]])


# ----------------------------------------------------------------------------------
# Result object
# ----------------------------------------------------------------------------------


def test_result_is_frozen_and_tidy():
    k = kernel_of("dc_motor")
    res = simulate_batch(k, [{"scenario": "a", "Ra": 1.5}, {"scenario": "b", "Ra": 1.6}],
                         1.0, n_points=11)
    assert isinstance(res, BatchResult) and len(res) == 2
    assert res.scenarios == ("a", "b")
    with pytest.raises(AttributeError):
        res.method = "x"  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.x[0, 0, 0] = 1.0
    df = res.to_frame()
    assert list(df.columns) == ["scenario", "t", "p_L_a", "p_J_r", "i_a", "w", "status",
                                "message"]
    assert len(df) == 22 and set(df["scenario"]) == {"a", "b"}
    one = res.scenario(1)
    np.testing.assert_array_equal(one.x, res.x[1])
    assert one.status == 0 and one["w"].shape == (11,)
    np.testing.assert_array_equal(res.params[:, 0], [1.5, 1.6])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"params": [{"Rx": 1.0}]}, r"unknown parameter 'Rx' \(parameters: Ra, La, Psi, J, b\)"),
    ({"params": [{"Ra": "big"}]}, r"scenario 0, parameter 'Ra': expected a number, found 'big'"),
    ({"t_end": -1.0}, r"t_end must be a finite number greater than t_start"),
    ({"t_eval": [0.0, 0.5, 0.4]}, r"t_eval must be increasing and within \[0.0, 1.0\]"),
    ({"t_eval": [0.0, 2.0]}, r"t_eval must be increasing"),
    ({"x0": {"q": 1.0}}, r"unknown state 'q' in x0 \(states: p_L_a, p_J_r\)"),
    ({"x0": [1.0, 2.0, 3.0]}, r"x0 must hold 2 values or have shape \(1, 2\)"),
    ({"changes": [(0.5, {"Rz": 1.0})]}, r"change at t = 0.5 s names unknown parameter 'Rz'"),
    ({"changes": [(0.5, {"Ra": math.inf})]}, r"change at t = 0.5 s sets 'Ra' to inf"),
    ({"changes": "soon"}, r"changes must be a list of \(time, \{parameter: value\}\) pairs"),
    ({"method": "euler"}, r"method must be one of auto, dopri5, rodas4, found 'euler'"),
    ({"rtol": 0.0}, r"tolerances must be positive"),
])
def test_bad_arguments_raise_one_line_errors(kwargs, match):
    k = kernel_of("dc_motor")
    args = {"params": None, "t_end": 1.0, **kwargs}
    with pytest.raises(SimulationError, match=match) as info:
        simulate_batch(k, args.pop("params"), args.pop("t_end"), **args)
    assert "\n" not in str(info.value)


def test_compile_arguments_are_checked():
    with pytest.raises(SimulationError, match="lanes must be a power of two"):
        compile_batch(eqs_of("dc_motor"), lanes=12)
    with pytest.raises(SimulationError, match="method must be one of"):
        compile_batch(eqs_of("dc_motor"), method="rk4")


# ----------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------


def _cli(argv):
    from prognosis.cli import main

    return main(argv)


def test_cli_batch_writes_one_tidy_parquet_file(tmp_path, capsys):
    import pandas as pd

    csv = tmp_path / "params.csv"
    csv.write_text("scenario,Ra,J\nnominal,1.52,0.00192\nworn,2.0,0.0025\nheavy,1.52,0.004\n")
    out = tmp_path / "res.parquet"
    code = _cli(["simulate", "dc_motor", "--batch", str(csv), "--out", str(out),
                 "--t-end", "1", "--points", "21"])
    assert code == 0
    text = capsys.readouterr().out
    assert "3 scenarios, 3 succeeded, 0 failed" in text and str(out) in text
    df = pd.read_parquet(out)
    assert list(df.columns) == ["scenario", "t", "p_L_a", "p_J_r", "i_a", "w", "status",
                                "message"]
    assert len(df) == 63 and list(df["scenario"].unique()) == ["nominal", "worn", "heavy"]
    assert (df["status"] == 0).all()
    assert not list(tmp_path.glob(".*tmp*"))
    direct = simulate_batch(kernel_of("dc_motor"), [{"Ra": 2.0, "J": 0.0025}], 1.0,
                            n_points=21)
    np.testing.assert_allclose(df[df["scenario"] == "worn"]["w"].to_numpy(),
                               direct.y[0, :, 1], rtol=1e-12)


@pytest.mark.parametrize(("content", "match"), [
    ("", r"params.csv: the file is empty"),
    ("Ra,J\n", r"params.csv: no parameter sets"),
    ("Ra,Lx\n1,2\n", r"params.csv: column 'Lx' is not a parameter of model 'dc_motor'"),
    ("Ra,J\n1.5,abc\n", r"params.csv: line 2, column 'J': 'abc' is not a number"),
    ("Ra,J\n1.5,0.002\n1.5,nan\n", r"params.csv: line 3, column 'J': 'nan' is not a finite"),
    ("Ra,Ra\n1,2\n", r"params.csv: column 'Ra(\.1)?' "),
])
def test_cli_batch_rejects_bad_tables_in_one_line(tmp_path, capsys, content, match):
    csv = tmp_path / "params.csv"
    csv.write_text(content)
    code = _cli(["simulate", "dc_motor", "--batch", str(csv), "--out",
                 str(tmp_path / "r.parquet")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(match, err), err
    assert not (tmp_path / "r.parquet").exists()


def test_cli_batch_reports_failed_scenarios(tmp_path, capsys):
    csv = tmp_path / "params.csv"
    csv.write_text("R,C\n10,0.001\n10,0\n")
    out = tmp_path / "r.parquet"
    code = _cli(["simulate", "series_rlc", "--batch", str(csv), "--out", str(out),
                 "--t-end", "0.2"])
    assert code == 2
    captured = capsys.readouterr()
    assert "1 of 2 scenarios failed" in captured.err
    assert "non-finite" in captured.out
    import pandas as pd

    df = pd.read_parquet(out)
    assert sorted(df["status"].unique()) == [-2, 0]


def test_warnings_are_errors_here():
    """The suite runs with filterwarnings=error; the engine itself emits none."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate_batch(kernel_of("series_rlc"), [{"C": 0.0}], 0.1)
    assert issubclass(BondGraphWarning, UserWarning)
    assert issubclass(SimulationError, BondGraphError)


def test_integer_times_give_the_same_run_as_floats():
    """``t_end=1`` (an int) once made integer segment arrays handed to the double-precision
    kernel, and every step collapsed at t = 0; it must equal ``t_end=1.0``."""
    k = kernel_of("dc_motor")
    a = simulate_batch(k, None, 1, n_points=11)
    b = simulate_batch(k, None, 1.0, n_points=11)
    assert a.success.all() and b.success.all()
    np.testing.assert_array_equal(a.x, b.x)
    with pytest.raises(SimulationError, match="must be numbers"):
        simulate_batch(k, None, "one")


# ----------------------------------------------------------------------------------
# Failing lanes beside good ones, typed errors, clean C
# ----------------------------------------------------------------------------------


def _reference_kernel_of(name: str) -> BatchKernel:
    with pytest.warns(BondGraphWarning, match="falling back to the reference path"):
        return compile_batch(eqs_of(name), compiler="no-such-compiler-bgp")


@pytest.mark.parametrize(("backend", "method"), [
    ("c", "dopri5"), ("c", "rodas4"), ("c", "auto"), ("reference", "auto"),
    ("reference", "rodas4"),
])  # (not reference + dopri5: RK45 has no step budget and would crawl at h ~ 1e-19 s)
def test_absurd_parameter_fails_its_lane_only(backend, method):
    """dc_motor with Ra = 1e19 in one lane: that lane either integrates or fails with a
    status and a message (never an exception); the good lanes beside it are what they
    are alone."""
    k = kernel_of("dc_motor") if backend == "c" else _reference_kernel_of("dc_motor")
    sets = [{"Ra": 1.5}, {"Ra": 1.0e19}, {"Ra": 2.0}]
    res = simulate_batch(k, sets, 1.0, n_points=21, method=method)
    # "auto" chooses one method for the whole batch (here rodas4 for the stiff lane)
    alone = simulate_batch(k, [sets[0], sets[2]], 1.0, n_points=21,
                           method=method if backend == "reference" else res.method)
    assert res.backend == backend and len(res.message) == 3
    np.testing.assert_array_equal(res.status[[0, 2]], [0, 0])
    np.testing.assert_array_equal(res.x[[0, 2]], alone.x)
    assert isinstance(res.message[1], str) and res.message[1]
    if res.status[1] < 0:
        assert not res.success[1]
        assert res.message[1] != "the integration reached the end time"
    one = res.scenario(1)  # a failed lane still gives a result object, with its reason
    assert one.status == res.status[1] and one.message == res.message[1]


def test_dopri5_reports_the_absurd_lane_as_failed():
    res = simulate_batch(kernel_of("dc_motor"), [{"Ra": 1.5}, {"Ra": 1.0e19}], 1.0,
                         n_points=11, method="dopri5")
    assert res.status[0] == 0 and res.status[1] < 0
    assert "t = 0 s" in res.message[1]


def test_reference_solver_on_an_absurd_lane_reports_it():
    """LSODA on Ra = 1e19: the lane fails with a status and a message."""
    k = _reference_kernel_of("dc_motor")
    res = simulate_batch(k, [{"Ra": 1.5}, {"Ra": 1.0e19}], 1.0, n_points=11, method="auto")
    assert res.status[0] == 0 and res.status[1] < 0
    assert "t = 0 s" in res.message[1]


def test_reference_solver_errors_become_the_lanes_status(monkeypatch):
    """An exception from the reference solver of one lane is that lane's status -6 and
    message; the other lanes run."""
    import bg_core._batch_reference as reference

    real = reference.simulate

    def flaky(nm, t_end, **kw):
        if kw["params"]["Ra"] > 1e10:
            raise ZeroDivisionError("float division by zero")
        return real(nm, t_end, **kw)

    monkeypatch.setattr(reference, "simulate", flaky)
    k = _reference_kernel_of("dc_motor")
    res = simulate_batch(k, [{"Ra": 1.5}, {"Ra": 1.0e19}, {"Ra": 2.0}], 1.0, n_points=11,
                         changes=[(0.5, {"La": 0.012})])
    np.testing.assert_array_equal(res.status, [0, -6, 0])
    assert res.message[1] == ("the reference solver stopped at t = 0 s: ZeroDivisionError: "
                              "float division by zero")
    assert np.isnan(res.x[1]).all() and not np.isnan(res.x[[0, 2]]).any()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"x0": {"p_L_a": "hot"}}, r"x0 of state 'p_L_a' must be a number, found 'hot'"),
    ({"x0": "warm"}, r"x0 must be numbers"),
    ({"t_eval": ["a", "b"]}, r"t_eval must be numbers"),
    ({"n_points": 2.5}, r"n_points must be an integer of at least 1, found 2.5"),
    ({"rtol": "tight"}, r"rtol must be a number, found 'tight'"),
    ({"max_step": None}, r"max_step must be a number, found None"),
    ({"max_steps": 0}, r"max_steps must be a positive integer, found 0"),
])
def test_bad_arguments_of_the_whole_call_are_simulation_errors(kwargs, match):
    with pytest.raises(SimulationError, match=match) as info:
        simulate_batch(kernel_of("dc_motor"), None, 1.0, **kwargs)
    assert "\n" not in str(info.value)


def test_compiler_flags_do_not_silence_warnings():
    from bg_core import _batch_c

    assert "-w" not in _batch_c.C_FLAGS


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("name", ["dc_motor", "emu_traction"])
def test_kernel_compiles_without_warnings(name):
    """The driver and the generated code of shipped models compile silently with
    -Wall -Wextra (the engine's own flags do not hide warnings)."""
    from bg_core import _batch_c
    from bg_core._batch_kernel import DEFAULT_LANES
    from bg_core._codegen import generate_model_code

    code = generate_model_code(eqs_of(name), lanes=DEFAULT_LANES)
    said = _batch_c.compiler_diagnostics(code.source, "gcc", DEFAULT_LANES,
                                         warnings=("-Wall", "-Wextra"))
    assert said == ""


def test_kernel_memo_keeps_the_most_recently_used():
    from bg_core._batch_kernel import KernelMemo

    memo = KernelMemo(2)
    memo[("a",)] = "ka"
    memo[("b",)] = "kb"
    assert memo[("a",)] == "ka"  # a is now the most recently used
    memo[("c",)] = "kc"
    assert ("b",) not in memo and ("a",) in memo and ("c",) in memo and len(memo) == 2
    memo.clear()
    assert len(memo) == 0
