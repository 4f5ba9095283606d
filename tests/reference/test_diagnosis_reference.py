"""Literature and cross-tool reference cases for the diagnosis: DC motor (Isermann 2011,
sec. 6.1), two tanks (Ould Bouamama et al. 2003), the three-tank system of Frisk et al.
(2012), the Fault Diagnosis Toolbox's structural analyses on every shipped model, the
source dissertation's model and the EMU traction drive."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from bg_core.arr import derive_arrs, extended_arrs
from bg_core.dbg import ImplicitRoot
from bg_core.fsm import fault_signature_matrix
from bg_core.interop.fdt import fdt_analysis, fdt_model, isolability_from_fsm, to_fdt
from bg_core.placement import place_sensors
from bg_core.residuals import evaluate_residuals
from bg_core.simulate import simulate
from tests.bg_core.test_arr import MODELS, UNKNOWN, arrs_of, evaluator, model, numeric

fdt = pytest.importorskip("faultdiagnosistoolbox")

WITH_ARRS = [m for m in MODELS if m not in ("two_inertias", "parallel_resistors",
                                            "series_resistors")]


# ----------------------------------------------------------------------------------
# DC motor (Isermann, Fault-Diagnosis Applications, Springer 2011, sec. 6.1)
# ----------------------------------------------------------------------------------

def test_dc_motor_fsm():
    """Isermann 2011 sec. 6.1 by the published procedure: FSM (ARR1 ARR2 | Mb Ib):
    U 10|10, R_A 10|10, L_A 10|10, Psi 11|10, J 01|10, b 01|10, T_L 01|10, Df_i 11|10,
    Df_w 11|10: all detectable, none isolable, three signature classes."""
    fsm = fault_signature_matrix(arrs_of("dc_motor"))
    table = {"U": (1, 0), "Ra": (1, 0), "La": (1, 0), "Psi": (1, 1), "J": (0, 1),
             "b": (0, 1), "TL": (0, 1), "i_a": (1, 1), "w": (1, 1)}
    assert {f: fsm.row(f) for f in fsm.faults} == table
    assert fsm.mb.all() and not fsm.ib.any()
    assert fsm.classes() == (("Ra", "La", "U"), ("Psi", "i_a", "w"), ("J", "b", "TL"))


def test_dc_motor_armature_resistance_step():
    """Isermann 2011, sec. 6.1: a step dR of the armature resistance at t_s moves Isermann's parity
    residual r1 = L_A dI/dt + R_A I + Psi w - U by -dR*i and leaves r2 at zero, on
    simulated data (nominal parameters in the residuals).  Our ARR1 is the junction
    balance U - R_A i - L_A di/dt - Psi w, i.e. -r1, so it moves by +dR*i."""
    nm = numeric("dc_motor")
    ra, dr, ts = 1.52, 0.5, 0.3
    a = simulate(nm, ts, n_points=601, rtol=1e-10, atol=1e-12)
    x0 = dict(zip(a.states, a.x[-1], strict=True))
    b = simulate(nm, 1.0, t_start=ts, n_points=1401, x0=x0, params={"Ra": ra + dr},
                 rtol=1e-10, atol=1e-12)
    import pandas as pd

    df = pd.concat([a.to_frame(), b.to_frame().iloc[1:]], ignore_index=True)
    df.attrs = a.to_frame().attrs
    res = evaluate_residuals(evaluator("dc_motor"), df)
    t, i = df["t"].to_numpy(), df["i_a"].to_numpy()
    # away from the differentiator's window at the start (di/dt jumps to U/L_A), at the
    # resistance step and at the load step of T_L
    far = (t > 0.01) & (np.abs(t - ts) > 0.01) & (np.abs(t - 0.5) > 0.01)
    before, after = far & (t < ts), far & (t > ts)
    assert np.max(np.abs(res["ARR_j_a"][before])) < 1e-4
    r1 = -res["ARR_j_a"]
    assert np.max(np.abs(r1[after] + dr * i[after])) < 1e-3 * np.max(dr * i)
    assert np.max(np.abs(res["ARR_j_m"][far])) < 1e-4


# ----------------------------------------------------------------------------------
# Two tanks (Ould Bouamama et al., ICBGM'03, 2003; CEP 13 (2005) 875-891)
# ----------------------------------------------------------------------------------

def test_two_tank_fsm():
    """By the published procedure: FSM Qp 10, C1 10, R12 11, C2 01, R2 01, De1 11, De2 11;
    Mb all 1, Ib all 0; classes {Qp, C1}, {R12, De1, De2}, {C2, R2}."""
    fsm = fault_signature_matrix(arrs_of("two_tank"))
    table = {"Qp": (1, 0), "C1": (1, 0), "R12": (1, 1), "C2": (0, 1), "R2": (0, 1),
             "p1": (1, 1), "p2": (1, 1)}
    assert {f: fsm.row(f) for f in fsm.faults} == table
    assert fsm.mb.all() and not fsm.ib.any()
    assert {frozenset(c) for c in fsm.classes()} == {
        frozenset({"Qp", "C1"}), frozenset({"R12", "p1", "p2"}), frozenset({"C2", "R2"})}


# ----------------------------------------------------------------------------------
# Frisk et al. 2012: the three-tank system (the Fault Diagnosis Toolbox's example)
# ----------------------------------------------------------------------------------

THREE_TANK_FAULTS = {"fV1": "Rv1", "fV2": "Rv2", "fV3": "Rv3",
                     "fT1": "CT1", "fT2": "CT2", "fT3": "CT3"}


@functools.cache
def _toolbox_three_tank():
    from faultdiagnosistoolbox.models import _three_tank_model

    return _three_tank_model.model


@pytest.mark.parametrize("ours, theirs", [("mixed", "mixed"), ("derivative", "der")])
def test_three_tank_isolability_equals_the_toolbox(ours, theirs):
    """E. Frisk, A. Bregon, J. Aslund, M. Krysander, B. Pulido, G. Biswas, IEEE Trans.
    SMC-A 42(5) (2012) 1216-1229, the three-tank example: the isolability of our extended
    residual set (bond-graph model, q0 unknown and measured by y3) equals the toolbox's
    analysis of its own model, in mixed and in derivative causality; the base ARRs sit at
    the 0-junctions of tanks 2 and 3 (Samantaray et al., SIMPAT 14 (2006))."""
    bg = model("three_tank")
    base = derive_arrs(bg, unknown_inputs=["q0"])
    assert [a.source for a in base] == ["T2", "T3"]
    tb = _toolbox_three_tank()
    ext = extended_arrs(bg, unknown_inputs=["q0"], causality=ours)
    im = isolability_from_fsm(fault_signature_matrix(ext), [THREE_TANK_FAULTS[f]
                                                            for f in tb.f])
    assert np.array_equal(im, tb.IsolabilityAnalysis(causality=theirs))
    assert tb.Redundancy() == base.structural_redundancy == 2
    assert len(tb.MSO()) == len(extended_arrs(bg, unknown_inputs=["q0"])) == 6


# ----------------------------------------------------------------------------------
# The toolbox's structural analyses on the exported equations of every shipped model
# ----------------------------------------------------------------------------------

@functools.cache
def _export(name):
    dbg = derive_arrs(model(name), unknown_inputs=UNKNOWN.get(name, ())).dbg
    ex = to_fdt(dbg)
    mdl = fdt_model(ex)
    return dbg, ex, {c: fdt_analysis(ex, c, model=mdl) for c in ("mixed", "der")}, mdl


@pytest.mark.parametrize("name", WITH_ARRS)
def test_detectability_equals_the_toolbox(name):
    """Our base ARR set detects exactly the faults the toolbox finds structurally
    detectable: in mixed causality, and, with integration forbidden (causality
    "derivative"), in its derivative causality (Frisk et al. 2012)."""
    dbg, ex, an, mdl = _export(name)
    assert mdl.Redundancy() == dbg.structural_redundancy
    mixed = fault_signature_matrix(derive_arrs(dbg), signature="structural")
    assert set(mixed.detectable()) == set(an["mixed"].detectable)
    strict = derive_arrs(model(name), unknown_inputs=UNKNOWN.get(name, ()),
                         causality="derivative")
    der = fault_signature_matrix(strict, signature="structural")
    assert set(der.detectable()) == set(an["der"].detectable)


@pytest.mark.parametrize("name", WITH_ARRS)
def test_extended_set_reaches_the_toolbox_isolability(name):
    """The extended residual set (one residual per MSO set, or an isolating selection of
    them for large redundancies) equals the toolbox's isolability on every shipped model,
    in mixed and in derivative causality (Frisk et al. 2012).

    On the EMU drive the derivative-causality separation of the wheel-speed sensor from
    the wheel, gear and car faults comes from one MSO set: with the w_w sensor removed,
    the toolbox's derivative-causal M+ is the wheelset, gearbox and car relations with the
    motor- and train-speed sensors (27 relations, 26 unknowns).  Its only derivative
    computation finds the creep force from the car's equation of motion and then the
    wheel speed from the creep law, an algebraic loop with the wheel transformer, the
    contact balance and the wheel inertia's storage law (any other route integrates the
    mesh twist or the wheel momentum).  The law has no closed-form inverse, so the loop
    is torn: the creep velocity is the law's implicit root (``root_f_b33_...``, solved
    numerically), and the residual sits at the mesh stiffness's rate relation."""
    dbg, ex, an, _ = _export(name)
    ext = fault_signature_matrix(extended_arrs(dbg), signature="structural")
    assert np.array_equal(isolability_from_fsm(ext, ex.faults), an["mixed"].im)
    arrs = extended_arrs(dbg, causality="derivative")
    der = fault_signature_matrix(arrs, signature="structural")
    assert np.array_equal(isolability_from_fsm(der, ex.faults), an["der"].im)
    if name == "emu_traction":
        (creep,) = [a for a in arrs if a.expr.atoms(ImplicitRoot)]
        assert creep.source == "gear.K_m" and "w_w" not in creep.structural_faults
        assert {"wheel.mu_0", "gear.k_mesh", "car.M_c", "w_m", "v"} <= set(creep.faults)
        (root,) = {type(r) for r in creep.expr.atoms(ImplicitRoot)}
        assert root.__name__.startswith("root_f_b33_")
    else:
        assert not any(a.expr.atoms(ImplicitRoot) for a in arrs)


def test_base_set_isolability_is_the_toolbox_on_the_same_arrs():
    """Cross-check of the FSM itself: the toolbox's IsolabilityAnalysisFSM on our matrix."""
    dbg, ex, an, mdl = _export("two_tank")
    fsm = fault_signature_matrix(derive_arrs(dbg), signature="structural")
    mat = np.array([[fsm.matrix[fsm.faults.index(f), j] for f in ex.faults]
                    for j in range(len(fsm.residuals))], dtype=int)
    assert np.array_equal(mdl.IsolabilityAnalysisFSM(mat), isolability_from_fsm(fsm, ex.faults))


# ----------------------------------------------------------------------------------
# The source dissertation's model (seven De sensors, its section 6.1 ARRs)
# ----------------------------------------------------------------------------------

@pytest.mark.skipif("dissertation_emu" not in MODELS, reason="model not there yet")
def test_dissertation_seven_sensors_seven_arrs():
    """The source dissertation, chapter 4 and section 6.1: seven effort detectors give
    seven ARRs, three of them the trivial supply-versus-sensor checks (Arr4, Arr5, Arr7),
    with both derivatives and integrals of measured signals; Mb = 1 for the stator, rotor,
    gearbox and wheel components, and for every one of their parameters except those of
    the four inert storage elements (their appendix equations: d/dt = 0)."""
    arrs = arrs_of("dissertation_emu")
    assert len(arrs) == 7 == arrs.structural_redundancy and not arrs.incomplete
    assert len(arrs.dbg.sensors) == 7
    trivial = [a for a in arrs if a.causality == "algebraic"]
    assert sorted(a.source for a in trivial) == ["voltage1.SE1", "voltage2.SE1",
                                                 "voltage3.SE1"]
    assert {a.causality for a in arrs} == {"algebraic", "mixed"}
    fsm = fault_signature_matrix(arrs)
    comp = fsm.by_component()
    for c in ("stator", "rotor", "gearbox", "wheel"):
        assert comp.row(c) != (0,) * len(comp.residuals), c
    undetected = {f for f, m in zip(fsm.faults, fsm.mb, strict=True) if not m}
    assert undetected == {"motorel1.M56", "motorel1.M57", "motorme1.C65", "motorme1.C66"}


# ----------------------------------------------------------------------------------
# The EMU traction drive, default sensors
# ----------------------------------------------------------------------------------

@pytest.mark.skipif("emu_traction" not in MODELS, reason="model not there yet")
def test_emu_arrs_isolable_components_and_the_sensor_that_splits_the_rest():
    """ARRs and FSM of the EMU traction drive with its default sensors (phase currents and
    voltages, motor speed, wheel speed, train speed): nine ARRs, the structural
    redundancy.  With the base set every traction component (stator, rotor, bearing,
    gearbox, wheel, car) is detectable but none is isolable; the extended set isolates the
    stator; the bogie is not observed.  Placement then names the single extra sensor
    that splits most of the rest."""
    arrs = arrs_of("emu_traction")
    assert len(arrs) == 9 == arrs.structural_redundancy
    assert [a.source for a in arrs][:4] == ["supply.Se_a", "supply.Se_b", "supply.Se_c",
                                            "motor.n_c"]
    targets = ["stator", "rotor", "bearing", "gearbox", "wheel", "car"]
    base = place_sensors(model("emu_traction"), 1, components=targets)
    st = place_sensors(model("emu_traction"), 1, components=targets,
                       isolability="structural")
    assert base.baseline.detectable == tuple(targets) and base.baseline.isolable == ()
    assert st.baseline.isolable == ("stator",)
    # No single extra sensor isolates another whole component: the wheel's adhesion and
    # the car's mass meet in one relation (the creep force N*mu_0 with N = M_c*g_n), and
    # the motor inductances share the field's relations.  The best sensor is the one that
    # separates the most fault pairs across components.
    for res in (base, st):
        best = res.ranked[0]
        assert best.separated > res.baseline.separated
        assert best.isolable == res.baseline.isolable
    print(f"\nEMU default sensors: detectable {', '.join(base.baseline.detectable)}; "
          f"isolable components: base set none, extended set "
          f"{', '.join(st.baseline.isolable)}.  Best extra sensor: base set "
          f"{base.ranked[0].sensors[0]} (separated fault pairs {base.baseline.separated} -> "
          f"{base.ranked[0].separated}), extended set {st.ranked[0].sensors[0]} "
          f"({st.baseline.separated} -> {st.ranked[0].separated})")
