"""The reference simulation path against analytic solutions and a matrix-exponential
oracle, and its failure behaviour."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
import scipy.linalg

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations, linearize
from bg_core.examples import load_example, rlc_ladder
from bg_core.exceptions import SimulationError
from bg_core.io import loads_model
from bg_core.simulate import compile_numeric, simulate


def _eqs(bg):
    return derive_state_equations(bg, assign_causality(bg))


RC = textwrap.dedent("""
    bonds = ["E -> j", "j -> R", "j -> C"]
    [parameters]
    R = 2.0
    C = 0.5
    E0 = 3.0
    [inputs]
    E = "E0"
    [elements]
    E = { type = "Se", effort = "E" }
    j = { type = "1" }
    R = { type = "R", r = "R" }
    C = { type = "C", c = "C" }
    [sensors]
    v = { type = "De", at = "C", unit = "V" }
""")

LC = textwrap.dedent("""
    bonds = ["j -> L", "j -> C"]
    [parameters]
    L = 0.25
    C = 4.0
    [elements]
    j = { type = "1" }
    L = { type = "I", i = "L" }
    C = { type = "C", c = "C" }
""")


@pytest.mark.parametrize("method", ["auto", "RK45", "Radau", "BDF", "LSODA"])
def test_rc_step_matches_analytic(method):
    """RC step response v(t) = E (1 - exp(-t/RC)) (any circuits textbook)."""
    eqs = _eqs(loads_model(RC))
    t = np.linspace(0, 5, 101)
    res = simulate(eqs, 5.0, t_eval=t, method=method, rtol=1e-9, atol=1e-12)
    assert res.success
    np.testing.assert_allclose(res["v"], 3.0 * (1 - np.exp(-t / 1.0)), atol=2e-6)


def test_lossless_lc_conserves_energy_and_oscillates():
    """Lossless LC: energy is constant and the frequency is 1/sqrt(LC)."""
    eqs = _eqs(loads_model(LC))
    res = simulate(eqs, 20.0, x0={"q_C": 1.0}, n_points=4001, rtol=1e-10, atol=1e-12,
                   method="DOP853")
    q, p = res["q_C"], res["p_L"]
    energy = q**2 / (2 * 4.0) + p**2 / (2 * 0.25)
    assert np.ptp(energy) < 1e-7
    w = 1 / math.sqrt(0.25 * 4.0)
    np.testing.assert_allclose(q, np.cos(w * res.t), atol=1e-6)


def test_ladder_matches_matrix_exponential():
    """Linear ladder: the step response equals x(t) = A^-1 (e^{At} - I) B u, computed with
    scipy.linalg.expm as an independent oracle."""
    bg = rlc_ladder(6)
    eqs = _eqs(bg)
    a, b, _, _ = linearize(eqs)
    vals = {p: v for p, v in zip(eqs.params, eqs.param_values, strict=True)}
    an = np.array(a.xreplace(vals).evalf(), dtype=float)
    bn = np.array(b.xreplace(vals).evalf(), dtype=float)
    ts = np.linspace(0, 0.2, 21)
    res = simulate(eqs, 0.2, t_eval=ts, rtol=1e-10, atol=1e-13, method="Radau")
    for k, t in enumerate(ts):
        x = np.linalg.solve(an, (scipy.linalg.expm(an * t) - np.eye(an.shape[0])) @ bn[:, 0])
        np.testing.assert_allclose(res.x[k], x, atol=1e-8)


def test_shipped_models_simulate():
    for name in ("dc_motor", "two_tank", "series_rlc", "two_inertias", "parallel_resistors",
                 "series_resistors"):
        res = simulate(_eqs(load_example(name)), 1.0)
        assert res.success, (name, res.message)
        df = res.to_frame()
        assert list(df.columns[:1]) == ["t"] and len(df) == 501
        assert np.isfinite(df.to_numpy()).all()


def test_dc_motor_steady_state():
    """DC motor at no load settles at w = Psi U / (Psi^2 + Ra b) (Isermann 2011, 6.1)."""
    eqs = _eqs(load_example("dc_motor"))
    res = simulate(eqs, 0.45, rtol=1e-9, atol=1e-12)  # before the load step at 0.5 s
    ra, psi, b = 1.52, 0.33, 0.36e-3
    assert res["w"][-1] == pytest.approx(psi * 24 / (psi**2 + ra * b), rel=1e-3)
    assert res.to_frame().attrs["units"]["w"] == "rad/s"


def test_failure_is_data_not_an_exception():
    """A state that blows up to non-finite values is reported in status/message."""
    text = RC.replace('r = "R"', 'law = "e = -0.01*f"')  # a negative resistor: e^(200 t)
    eqs = _eqs(loads_model(text))
    res = simulate(eqs, 5.0, method="RK45")
    assert not res.success and res.status < 0
    assert "non-finite" in res.message or "step" in res.message


def test_bad_arguments_raise():
    eqs = _eqs(loads_model(RC))
    with pytest.raises(SimulationError, match="unknown parameter 'Q'"):
        simulate(eqs, 1.0, params={"Q": 1.0})
    with pytest.raises(SimulationError, match="t_end must be"):
        simulate(eqs, -1.0)
    with pytest.raises(SimulationError, match="unknown state 'x'"):
        simulate(eqs, 1.0, x0={"x": 1.0})


def test_compiled_functions_are_reused_and_parameters_override():
    eqs = _eqs(loads_model(RC))
    nm = compile_numeric(eqs)
    r1 = simulate(nm, 2.0, params={"R": 1.0}, rtol=1e-9, atol=1e-12)
    t = r1.t
    np.testing.assert_allclose(r1["v"], 3.0 * (1 - np.exp(-t / 0.5)), atol=1e-6)


def test_laws_with_abs_and_sign_of_a_state_compile():
    """Quadratic drag e = c f |f| and a sign law: the Jacobian must be generated without
    re()/Derivative artefacts, and the stiff solver (which uses it) must run."""
    text = textwrap.dedent("""
        bonds = ["F -> j", "j -> M", "j -> D", "j -> K"]
        [parameters]
        c = 0.5
        [elements]
        F = { type = "Se", effort = 1 }
        j = { type = "1" }
        M = { type = "I", i = 1 }
        D = { type = "R", law = "e = c*f*abs(f)" }
        K = { type = "R", law = "e = 0.01*sign(f)" }
    """)
    eqs = _eqs(loads_model(text))
    res = simulate(eqs, 20.0, method="Radau", rtol=1e-9, atol=1e-12)
    assert res.success, res.message
    # terminal velocity: 1 = c v^2 + 0.01
    assert res["p_M"][-1] == pytest.approx(math.sqrt(0.99 / 0.5), rel=1e-4)


def test_a_law_may_read_the_state_of_a_storage_element_in_derivative_causality():
    """Two rigidly coupled inertias on one 1-junction: J2 takes derivative causality, so
    p_J2 is no state but p_J2 = J2*f = J2*p_J1/J1.  A friction law e = c*p_J2 then gives
    dp_J1/dt = J1*(T - c*J2*p_J1/J1)/(J1 + J2), a first-order lag with the analytic
    solution p_J1(t) = (J1*T/(c*J2))*(1 - exp(-c*J2*t/(J1 + J2)))."""
    bg = loads_model(textwrap.dedent("""
        bonds = ["T -> j", "j -> J1", "j -> J2", "j -> R"]
        [model]
        name = "coupled_inertias"
        [parameters]
        J1 = 1.0
        J2 = 2.0
        c = 0.1
        [inputs]
        T = "1"
        [elements]
        T = { type = "Se", effort = "T" }
        j = { type = "1" }
        J1 = { type = "I", i = "J1" }
        J2 = { type = "I", i = "J2" }
        R = { type = "R", law = "e = c*p_J2" }
    """))
    ca = assign_causality(bg)
    assert ca.derivative == ("J2",)
    eqs = derive_state_equations(bg, ca)
    res = simulate(eqs, 3.0, n_points=31, rtol=1e-10, atol=1e-12)
    assert res.success, res.message
    t = res.t
    k = 0.1 * 2.0 / 3.0
    exact = (1.0 / (0.1 * 2.0)) * (1.0 - np.exp(-k * t))
    np.testing.assert_allclose(res.to_frame()["p_J1"], exact, rtol=1e-7, atol=1e-10)
