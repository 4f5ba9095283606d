"""Physical validation of the traction capsules and of ``data/models/emu_traction.toml``.

Each test states its reference.  The machine is Krause's 500-hp, 2300-V, 4-pole, 60-Hz
induction machine (Krause, Wasynczuk, Sudhoff, *Analysis of Electric Machinery and Drive
Systems*, parameter table); its steady state comes from the per-phase equivalent circuit
(:func:`bg_core.traction.equivalent_circuit`), an independent model of the same physics.
Test variants are assembled from the same capsules as the EMU model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.simulate import compile_numeric, simulate
from bg_core.traction import (
    energy_ledger,
    equivalent_circuit,
    motor_parameters,
    steady_state_fluxes,
    vf_frequency,
)

EMU = MODEL_DIR / "emu_traction.toml"
COMPONENTS = {"stator", "rotor", "bearing", "gearbox", "wheel", "bogie", "car", "supply"}
KRAUSE_500HP = dict(Rs=0.262, Lls=1.206 / (120 * math.pi), Lm=54.02 / (120 * math.pi),
                    Llr=1.206 / (120 * math.pi), Rr=0.187, pole_pairs=2)

#: The motor on a fixed-frequency supply with its shaft driven at a set speed (a flow source).
FIXED_SPEED = """
bonds = ["supply.a -> motor.a", "supply.b -> motor.b", "supply.c -> motor.c",
         "motor.shaft -> W"]
[model]
name = "motor_at_fixed_speed"
[submodels.supply]
capsule = "three_phase_supply"
[submodels.motor]
capsule = "induction_motor_electrical"
[parameters]
w_m = { value = 180.0, unit = "rad/s", component = "rotor", tolerance = 0.0 }
[elements]
W = { type = "Sf", flow = "w_m", unit = "rad/s" }
[outputs]
T_e = { type = "De", at = "motor.shaft", unit = "N*m" }
"""

#: The motor and its rotor on a fixed-frequency supply, no load (direct-on-line start).
NO_LOAD = """
bonds = ["supply.a -> motor.a", "supply.b -> motor.b", "supply.c -> motor.c",
         "motor.shaft -> motor_mech.airgap"]
[model]
name = "motor_no_load"
[submodels.supply]
capsule = "three_phase_supply"
[submodels.motor]
capsule = "induction_motor_electrical"
[submodels.motor_mech]
capsule = "induction_motor_mechanical"
[outputs]
T_e = { type = "De", at = "motor.shaft", unit = "N*m" }
w_m = { type = "Df", at = "motor_mech.shaft", unit = "rad/s" }
"""


def _build(bg):
    return bg, derive_state_equations(bg, assign_causality(bg))


@pytest.fixture(scope="module")
def emu():
    bg, eqs = _build(load_model(EMU))
    return bg, eqs, compile_numeric(eqs)


@pytest.fixture(scope="module")
def fixed_speed():
    bg, eqs = _build(loads_model(FIXED_SPEED, name="motor_at_fixed_speed"))
    return bg, eqs, compile_numeric(eqs)


# --------------------------------------------------------------------------------------
# Model file
# --------------------------------------------------------------------------------------


def test_emu_model_structure(emu):
    """States, sensors and causality of the EMU drive (the dq model of
    Krause, Wasynczuk, Sudhoff, *Analysis of Electric Machinery and Drive Systems*, as a
    bond graph).

    Ten states, all motor states in integral causality (four flux linkages and the rotor
    momentum), the pinion and gear-wheel inertias folded into the rotor and the wheelset
    (rigid connections), no algebraic loop; the default sensors; every parameter with a
    unit, one of the component tags and a tolerance.
    """
    bg, eqs, _nm = emu
    assert [x.name for x in eqs.states] == [
        "motor.p_L_sa", "motor.p_L_sb", "motor.p_L_ra", "motor.p_L_rb", "motor_mech.p_J",
        "wheel.p_J_w", "gear.q_K_m", "car.p_M", "bogie.p_M_s", "bogie.q_K_s"]
    assert set(eqs.derivative_storage) == {"gear.J_p", "gear.J_g"}
    assert not eqs.algebraic_loops
    sensors = sorted(n for n, s in bg.sensors.items() if s.diagnostic)
    assert sensors == ["i_a", "i_b", "i_c", "u_a", "u_b", "u_c", "v", "w_m", "w_w"]
    for name in ("T_e", "T_mesh", "F_t", "w_c"):
        assert not bg.sensors[name].diagnostic
    for name, p in bg.parameters.items():
        assert p.unit, name
        assert p.component in COMPONENTS, (name, p.component)
        assert p.tolerance is not None and p.tolerance >= 0, name
    p = eqs.param_dict()
    assert 10e3 <= p["car.M_c"] <= 15e3
    assert 5.0 <= p["gear.G"] <= 7.5
    assert 0.42 <= p["wheel.r"] <= 0.46


def test_emu_model_takes_derivative_causality(emu):
    """Every storage element of the drive accepts derivative causality (diagnostic BG).

    Samantaray and Ould Bouamama, *Model-based Process Supervision*, ch. 4 (ARRs from the
    bond graph in preferred derivative causality); Krause et al. dq model.  With an isolated
    star point only two phase currents are independent, so two stator resistors go into
    conductance causality and the third into resistance causality.
    """
    bg, _eqs, _nm = emu
    ca = assign_causality(bg, "derivative")
    assert all(f.value == "derivative" for f in ca.storage.values())


def test_phase_currents_are_the_clarke_inverse(emu):
    """Phase currents from the alpha-beta currents, power-invariant Clarke (capsule notes).

    i_a = sqrt(2/3) i_alpha, i_b = -i_alpha/sqrt(6) + i_beta/sqrt(2),
    i_c = -i_alpha/sqrt(6) - i_beta/sqrt(2): they sum to zero (isolated star point).
    """
    _bg, eqs, _nm = emu
    out = dict(zip(eqs.outputs, list(eqs.out), strict=True))
    assert sympy.simplify(out["i_a"] + out["i_b"] + out["i_c"]) == 0
    lm, lls, llr = sympy.symbols("motor.Lm motor.Lls motor.Llr")
    sa, sb, ra, rb = (sympy.Symbol(f"motor.p_L_{k}") for k in ("sa", "sb", "ra", "rb"))
    m = sympy.Matrix([[lls + lm, lm], [lm, llr + lm]]).inv()
    i_alpha = m[0, 0] * sa + m[0, 1] * ra
    i_beta = m[0, 0] * sb + m[0, 1] * rb
    assert sympy.simplify(out["i_a"] - sympy.sqrt(sympy.Rational(2, 3)) * i_alpha) == 0
    assert sympy.simplify(out["i_b"] - (-i_alpha / sympy.sqrt(6) + i_beta / sympy.sqrt(2))) == 0


# --------------------------------------------------------------------------------------
# Steady state against the equivalent circuit
# --------------------------------------------------------------------------------------


def test_equivalent_circuit_reproduces_the_rating():
    """Krause's 500-hp machine: 1.98 kN*m base torque at 1773 rpm, i.e. about 373 kW.

    Krause, Wasynczuk, Sudhoff, *Analysis of Electric Machinery and Drive Systems*, table
    of induction-machine parameters (T_B = 1.98e3 N*m, 1773 rpm): a consistency check of the
    transcribed parameter set and of :func:`equivalent_circuit`.
    """
    s = (1800 - 1773) / 1800
    ss = equivalent_circuit(**KRAUSE_500HP, V_ll=2300.0, f=60.0, slip=s)
    assert ss.torque == pytest.approx(1.98e3, rel=0.02)
    assert ss.torque * ss.speed == pytest.approx(500 * 745.7, rel=0.02)
    assert ss.input_power > ss.airgap_power > ss.torque * ss.speed


@pytest.mark.parametrize("slip", [0.005, 0.02, 0.05, 0.2, -0.01, -0.05])
def test_torque_at_fixed_slip_matches_equivalent_circuit(fixed_speed, slip):
    """Mean electromagnetic torque at a fixed slip = equivalent-circuit torque within 1 %.

    Reference: the per-phase T equivalent circuit (Krause et al., sec. 4.9), motoring
    (s > 0) and braking (s < 0).  The shaft is held at (1 - s) w_e/np by a flow source.
    The simulation starts from the circuit's steady state (its phasors mapped to the
    capsule's stationary-frame flux linkages) and runs 60 periods: if the bond graph's
    steady state were another one, the start would be a transient and the torque would
    move; it stays constant to 1e-4 and its mean agrees to 1 %.  (From rest the model
    settles to the same torque: see the test below.)
    """
    _bg, eqs, nm = fixed_speed
    mp = motor_parameters(eqs.param_dict())
    ss = equivalent_circuit(**mp, V_ll=2300.0, f=60.0, slip=slip)
    x0 = {f"motor.{k}": v for k, v in
          steady_state_fluxes(ss, Lls=mp["Lls"], Lm=mp["Lm"], Llr=mp["Llr"], f=60.0).items()}
    res = simulate(nm, 1.0, t_eval=np.linspace(0.5, 1.0, 3001), x0=x0,
                   params={"w_m": ss.speed}, rtol=1e-8, atol=1e-8)
    assert res.success, res.message
    te = res["T_e"]
    assert te.mean() == pytest.approx(ss.torque, rel=0.01)
    assert np.ptp(te) < 1e-4 * abs(ss.torque)


@pytest.mark.parametrize("slip", [0.02, -0.02])
def test_torque_at_fixed_slip_from_rest(fixed_speed, slip):
    """From zero flux the fixed-slip torque settles to the equivalent-circuit value (1 %).

    Krause et al., sec. 4.9; the rotor time constant L_r/R_r is 0.78 s, so 8 s of
    simulation leave a transient below 1e-4; the mean is taken over the last 0.5 s.
    """
    _bg, eqs, nm = fixed_speed
    ss = equivalent_circuit(**motor_parameters(eqs.param_dict()), V_ll=2300.0, f=60.0,
                            slip=slip)
    res = simulate(nm, 8.0, t_eval=np.linspace(7.5, 8.0, 1501), params={"w_m": ss.speed},
                   rtol=1e-7, atol=1e-8)
    assert res.success, res.message
    assert res["T_e"].mean() == pytest.approx(ss.torque, rel=0.01)


def test_no_load_speed_settles_at_synchronous_speed():
    """Direct-on-line start without load: the rotor runs up to synchronous speed.

    Krause et al., sec. 4.10 (free acceleration of the 500-hp machine from stall).  With no
    friction the speed settles at w_e/np = 188.5 rad/s; with the bearing friction b of the
    capsule it settles at the slip where the equivalent-circuit torque equals b*w.
    """
    from scipy.optimize import brentq

    bg, eqs = _build(loads_model(NO_LOAD, name="motor_no_load"))
    nm = compile_numeric(eqs)
    ws = 2 * math.pi * 60 / 2
    res = simulate(nm, 4.0, t_eval=np.linspace(3.0, 4.0, 201), params={"motor_mech.b": 0.0},
                   rtol=1e-7, atol=1e-8)
    assert res.success, res.message
    assert np.max(np.abs(res["w_m"] / ws - 1)) < 2e-4
    b = eqs.param_dict()["motor_mech.b"]
    mp = motor_parameters(eqs.param_dict())

    def balance(s: float) -> float:
        ss = equivalent_circuit(**mp, V_ll=2300.0, f=60.0, slip=s)
        return ss.torque - b * ss.speed

    s_f = brentq(balance, 1e-9, 0.05)
    res = simulate(nm, 4.0, t_eval=np.linspace(3.0, 4.0, 201), rtol=1e-7, atol=1e-8)
    assert res.success, res.message
    assert res["w_m"].mean() == pytest.approx((1 - s_f) * ws, rel=2e-4)
    assert res["T_e"].mean() == pytest.approx(b * (1 - s_f) * ws, rel=0.05)


# --------------------------------------------------------------------------------------
# Energy
# --------------------------------------------------------------------------------------


def test_energy_balance_over_start_up(emu):
    """Over a V/f start-up the energy supplied equals stored plus dissipated (0.1 %).

    Power conservation of junctions and two-ports (Karnopp, Margolis, Rosenberg, *System
    Dynamics*, sec. 7.1): the inverter's energy (the integral of sum v_k i_k) plus that of
    the other sources (the bogie's weight, the gradient, the track) equals the change of
    the energy in the inductance field, the inertias, the mesh and suspension springs,
    plus the energy dissipated in the winding, bearing, mesh, creep, running-resistance
    and damper resistors.  First 4 s of the start: pre-magnetisation, then 3 s of
    acceleration (0 to about 10 km/h).
    """
    bg, eqs, nm = emu
    res = simulate(nm, 4.0, n_points=8001, rtol=1e-8, atol=1e-8)
    assert res.success, res.message
    led = energy_ledger(bg, eqs, res)
    supplied = led.total_supplied()
    inverter = sum(led.supplied[f"supply.Se_{k}"] for k in "abc")
    assert inverter[-1] > 3e4
    assert abs(supplied[-1] - inverter[-1]) < 1e-6 * inverter[-1]   # level track, no bounce
    assert np.max(np.abs(led.residual())) < 1e-3 * inverter[-1]
    # the kinetic energy of the car is part of the stored energy
    v = res["v"][-1]
    assert led.stored["car.M"][-1] == pytest.approx(0.5 * 12e3 * v**2, rel=1e-9)
    assert led.total_dissipated()[-1] > 0


# --------------------------------------------------------------------------------------
# Start-up from rest to cruising speed
# --------------------------------------------------------------------------------------


def _adhesion_peak_creep(V: float, p: dict[str, float]) -> float:
    """Creep at the maximum of the wheel capsule's creep-force law, at rolling speed V."""
    xi = np.linspace(1e-4, 0.3, 6000)
    w = xi * math.sqrt(V**2 + p["wheel.v_eps"] ** 2)
    mu = np.arctan(xi / p["wheel.xi_0"]) * (p["wheel.A_p"] + (1 - p["wheel.A_p"])
                                            * np.exp(-p["wheel.B_p"] * np.sqrt(w**2 + 1e-6)))
    return float(xi[np.argmax(mu)])


@pytest.mark.slow
def test_start_up_to_cruise(emu):
    """V/f start from rest to cruise: realistic times and effort, no slip runaway.

    Checks against commuter-EMU practice (gear ratio 5-7.5, wheel radius 0.42-0.46 m,
    10-15 t per motor; Krause et al. ch. 9 for constant
    V/f operation): the train reaches 60 km/h in 15-40 s and cruises near 80 km/h; the
    acceleration in the constant-flux range is 0.6-1.2 m/s^2 with a tractive effort per
    driven axle of 5-25 kN (adhesion used below 0.2); the motor's slip frequency stays well
    below its breakdown slip frequency (no pull-out, no runaway); the wheel-rail creep stays
    on the stable, rising side of the adhesion curve (below the creep of its maximum) at
    all times; at cruise the tractive force balances the running resistance.
    """
    bg, eqs, nm = emu
    p = eqs.param_dict()
    t_end = 45.0
    res = simulate(nm, t_end, n_points=4501, rtol=1e-6, atol=1e-6)
    assert res.success, res.message
    t, v = res.t, res["v"]
    kmh = 3.6 * v
    t60 = float(t[np.argmax(kmh >= 60.0)])
    assert kmh.max() >= 60.0 and 15.0 < t60 < 40.0
    assert 75.0 < kmh[-1] < 90.0
    # constant-flux range: acceleration and effort
    ramp = (t > 5.0) & (t < 14.0)
    acc = np.gradient(v, t)[ramp]
    assert 0.6 < acc.min() and acc.max() < 1.2
    force = res["F_t"]
    assert 5e3 < force[ramp].min() and force[ramp].max() < 25e3
    assert np.max(np.abs(force)) / (p["car.M_c"] * p["car.g_n"]) < 0.2
    # motor slip frequency against the breakdown slip frequency of the equivalent circuit
    sup = {k: p[f"supply.{k}"] for k in ("f_s", "a_1", "a_2", "f_max", "t_0")}
    f = vf_frequency(t, **sup)
    f_slip = f - p["motor.np"] * res["w_m"] / (2 * math.pi)
    mp = motor_parameters(p)
    s_grid = np.linspace(0.002, 0.5, 2000)
    f_bd = []
    for fe in (10.0, 30.0, 60.0, 80.0, 100.0):
        v_ll = min(p["supply.V_0"] + (p["supply.V_ll"] - p["supply.V_0"]) * fe / sup["f_s"],
                   p["supply.V_ll"])
        torques = [equivalent_circuit(**mp, V_ll=v_ll, f=fe, slip=s).torque for s in s_grid]
        f_bd.append(s_grid[int(np.argmax(torques))] * fe)
    running = t > sup["t_0"] + 2.0
    assert np.max(np.abs(f_slip[running])) < 0.5 * min(f_bd)
    # creep on the stable side of the adhesion curve
    creep_v = res["w_c"]
    V = p["wheel.r"] * res["w_w"] - creep_v / 2
    xi = creep_v / np.sqrt(V**2 + p["wheel.v_eps"] ** 2)
    peak = np.array([_adhesion_peak_creep(abs(x), p) for x in V[::50]])
    assert np.all(np.abs(xi[::50]) < 0.5 * peak)
    assert np.max(np.abs(creep_v)) < 0.05
    # cruise: constant speed, tractive force = running resistance
    cruise = t > t_end - 5.0
    assert np.ptp(kmh[cruise]) < 0.1
    vc = v[cruise].mean()
    davis = (p["car.A_d"] * math.tanh(vc / p["car.v_d"]) + p["car.B_d"] * vc
             + p["car.C_d"] * vc * math.sqrt(vc**2 + p["car.v_d"] ** 2))
    assert force[cruise].mean() == pytest.approx(davis, rel=0.01)


@pytest.mark.slow
def test_gearbox_with_backlash_runs():
    """The derived gearbox capsule with backlash drops in for the plain one and runs.

    Its mesh law is the plain one offset by half the backlash outside the dead zone, so
    the start-up differs from the plain gearbox's only by the lost motion.
    """
    text = EMU.read_text(encoding="utf-8").replace('capsule = "gearbox"\n',
                                                   'capsule = "gearbox_backlash"\n')
    bg, eqs = _build(loads_model(text, name="emu_traction (backlash)"))
    assert "gear.bl" in eqs.param_dict()
    res = simulate(eqs, 3.0, n_points=301)
    assert res.success, res.message
    assert res["v"][-1] > 0.5
