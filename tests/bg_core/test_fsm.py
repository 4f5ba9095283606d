"""Fault signature matrices: the API, the component level, the heat map, and the property
that injecting a single fault in a simulation moves exactly the residuals its row marks."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy

from bg_core.equations import T
from bg_core.exceptions import StructuralError
from bg_core.fsm import fault_components, fault_signature_matrix, plot_fsm
from bg_core.residuals import evaluate_residuals
from tests.bg_core.test_arr import MODELS, arrs_of, evaluator, model, simulate_frame


def test_rows_columns_and_contract():
    """The JSON contract of ``prognosis fsm``: residuals, faults, signature (0/1), Mb, Ib."""
    fsm = fault_signature_matrix(arrs_of("dc_motor"))
    assert fsm.faults == ("Ra", "La", "Psi", "J", "b", "U", "TL", "i_a", "w")
    assert fsm.kinds[:5] == ("parameter",) * 5 and fsm.kinds[5:7] == ("input",) * 2
    doc = fsm.to_dict()
    assert {"residuals", "faults", "signature", "Mb", "Ib"} <= set(doc)
    assert doc["signature"]["Psi"] == [1, 1] and doc["Mb"]["J"] == 1 and doc["Ib"]["J"] == 0
    df = fsm.to_frame()
    assert list(df.columns) == ["ARR_j_a", "ARR_j_m", "Mb", "Ib", "kind", "component"]
    assert fsm.matrix.flags.writeable is False


def test_isolability_matrix_convention():
    """im[i, j] = 1 if fault i cannot be isolated from fault j (the toolbox convention)."""
    fsm = fault_signature_matrix(arrs_of("dc_motor"))
    im = fsm.isolability_matrix()
    f = fsm.faults
    assert np.all(np.diag(im) == 1)
    assert im[f.index("Ra"), f.index("J")] == 0        # ARR1 fires for Ra, not for J
    assert im[f.index("Ra"), f.index("Psi")] == 1      # Psi fires everything Ra does
    assert im[f.index("Psi"), f.index("Ra")] == 0
    assert ("Ra", "J") in fsm.isolable_pairs() and ("Ra", "La") not in fsm.isolable_pairs()


def test_component_level():
    """Rows grouped by component tag (OR of the rows); inputs take the component of the
    parameters of their expression, sensors are their own."""
    arrs = arrs_of("two_tank")
    comps = fault_components(arrs)
    assert comps["Qp"] == "pump" and comps["p1"] == "sensor:p1" and comps["R12"] == "valve12"
    by = fault_signature_matrix(arrs, by="component")
    assert by.level == "component" and by.faults[:4] == ("tank1", "tank2", "valve12", "outlet")
    assert by.row("valve12") == (1, 1) and by.members["pump"] == ("Qp",)


def test_subset_and_errors():
    arrs = arrs_of("dc_motor")
    fsm = fault_signature_matrix(arrs, faults=["J", "b"])
    assert fsm.faults == ("J", "b") and not fsm.ib.any()
    with pytest.raises(StructuralError, match="'nope' is not a fault candidate"):
        fault_signature_matrix(arrs, faults=["nope"])
    with pytest.raises(StructuralError, match="by must be"):
        fault_signature_matrix(arrs, by="element")
    with pytest.raises(KeyError, match="no fault 'x'"):
        fsm.row("x")


def test_analytical_and_structural_signatures():
    """A parameter that cancels after elimination marks the ARR structurally only: the
    EMU drive's torque balance, written with the stator flux and current, contains no
    inductance (T_e = n_p psi_s x i_s)."""
    if "emu_traction" not in MODELS:
        pytest.skip("data/models/emu_traction.toml is not there yet")
    arrs = arrs_of("emu_traction")
    a = arrs["ARR_motor.j_w"]
    assert "motor.Lm" in a.structural_faults and "motor.Lm" not in a.faults
    ana = fault_signature_matrix(arrs)
    st = fault_signature_matrix(arrs, signature="structural")
    assert ana.row("motor.Lm")[arrs.names.index("ARR_motor.j_w")] == 0
    assert st.row("motor.Lm")[arrs.names.index("ARR_motor.j_w")] == 1


def test_heat_map(tmp_path):
    fsm = fault_signature_matrix(arrs_of("two_tank"))
    out = tmp_path / "fsm.png"
    plot_fsm(fsm, out)
    assert out.stat().st_size > 1000
    plot_fsm(fsm.by_component(), tmp_path / "fsm.svg", title="by component")
    assert (tmp_path / "fsm.svg").read_text().startswith("<?xml")


def test_importing_the_diagnosis_modules_loads_no_pandas_or_matplotlib():
    """House rule: importing the core leaves pandas, pgmpy and matplotlib unloaded; here for
    the diagnosis modules (the toolbox bridge included)."""
    code = ("import sys, bg_core, bg_core.dbg, bg_core.arr, bg_core.fsm, bg_core.residuals, "
            "bg_core.placement, bg_core.interop.fdt; "
            "print([m for m in ('pandas', 'matplotlib', 'faultdiagnosistoolbox') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


# ----------------------------------------------------------------------------------
# The FSM agrees with simulation
# ----------------------------------------------------------------------------------

#: Parameters of the traction drive whose faults are simulated (one or two per
#: component, and the weakly expressed ones); inputs and sensors are all tested.
TRACTION = ("motor.Rs_a", "motor.Rr", "motor.Lm", "motor_mech.J", "motor_mech.b",
            "gear.k_mesh", "gear.J_g", "wheel.r", "wheel.mu_0", "car.M_c", "car.B_d")


def _inject(name, fault, kind, df, npts, factor):
    bg = model(name)
    if kind == "parameter":
        return simulate_frame(name, {fault: bg.parameters[fault].value * factor}, n=npts)
    t = df["t"].to_numpy()
    if kind == "input":
        pv = {p: v.value for p, v in bg.parameters.items()}
        f = sympy.lambdify([T, *map(sympy.Symbol, pv)], bg.inputs[fault].expr, "numpy")
        base = np.broadcast_to(np.asarray(f(t, *pv.values()), dtype=float), t.shape)
    else:
        base = df[fault].to_numpy()
    size = 0.05 * np.max(np.abs(base)) + 1e-3
    out = df.copy()
    out.attrs = df.attrs
    out[fault] = base + size * (0.5 + (t - t[0]) / (t[-1] - t[0]))  # offset and drift
    return out


@pytest.mark.parametrize("name", [m for m in ("dc_motor", "two_tank", "series_rlc",
                                              "three_tank", "emu_traction") if m in MODELS])
def test_single_faults_move_exactly_their_residuals(name):
    """House property: injecting fault f moves exactly the residuals marked 1 in its
    row.  Parameters are multiplied by 1.5 (3 for the traction drive, whose friction and
    gear inertias are weakly expressed in a short run) and re-simulated; inputs and
    sensors get an offset plus a drift (a constant bias is invisible to an ARR that only
    uses the signal's derivative).  A residual moved if the 99th percentile of its change
    exceeds 30 times its own fault-free 99th percentile (relative to its largest term)."""
    traction = name == "emu_traction"
    npts, factor = (3201, 3.0) if traction else (None, 1.5)
    arrs = arrs_of(name)
    ev = evaluator(name)
    fsm = fault_signature_matrix(arrs)
    df = simulate_frame(name, n=npts)
    r0 = evaluate_residuals(ev, df, scale=True)
    scale = r0.scale.max(axis=0)
    floor = np.quantile(np.abs(r0.values), 0.99, axis=0) / scale
    thr = np.maximum(30 * floor, 1e-9)
    wrong = []
    for fault, kind in zip(fsm.faults, fsm.kinds, strict=True):
        if kind == "parameter" and (traction and fault not in TRACTION
                                    or model(name).parameters[fault].value == 0):
            continue
        rf = evaluate_residuals(ev, _inject(name, fault, kind, df, npts, factor))
        change = np.quantile(np.abs(rf.values - r0.values), 0.99, axis=0) / scale
        moved = tuple(int(c > t) for c, t in zip(change, thr, strict=True))
        if moved != fsm.row(fault):
            wrong.append((fault, fsm.row(fault), moved))
    assert not wrong
