"""The diagnosis and prognosis pipeline on the source dissertation's EMU traction bond graph.

The model (``data/models/dissertation_emu.toml``) rebuilds the bond graph of the source
dissertation (three constant 240 V supply phases, motor electrical and mechanical
capsules, gearbox, two wheels, bogie; table 5.1 parameters; the seven effort sensors
De1-De7 of its chapter 6); ``dissertation_emu_sensors.toml`` adds the phase-1 current
and the axle torque.  These tests check that

* the fault catalogue and the campaign specification validate against the model;
* the library main job, with small settings, gives the probabilities of the stator,
  rotor, gearbox and wheel and ranked propagation paths;
* the added sensors split the stator windings from the core and the wheel from the
  gearbox in the fault signature matrix (isolability classes), while the seven sensors
  of the source already split the stator windings from the rotor circuits;
* every evaluated ARR is zero on fault-free noise-free trajectories to within 1e-6 of
  its largest term.  The time derivatives of the measured signals are taken exactly
  (the model is linear with constant coefficients: ``dy/dt = C (A x + b)``), so the
  check is of the relations, not of a numerical differentiator (the bogie relation
  included, with its fourth derivatives).

The table 5.1 windings (200 turns, a 0.3 ohm core resistance in conductance causality,
1 H winding inertances) give eigenvalues down to -3.2e5 1/s, so the campaigns need an
implicit solver: the campaign specification says ``method = "rodas4"`` in its window.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import sympy

from bg_core._operators import D, Int
from bg_core.arr import derive_arrs
from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.fsm import fault_signature_matrix
from bg_core.io import MODEL_DIR, load_model
from bg_core.residuals import compile_residuals

DATA = Path(os.environ.get("BG_PROGNOSIS_DATA", Path(__file__).resolve().parents[2] / "data"))
BASE = MODEL_DIR / "dissertation_emu.toml"
VARIANT = MODEL_DIR / "dissertation_emu_sensors.toml"
FAULTS = DATA / "faults" / "dissertation_emu.toml"
SPEC = DATA / "campaigns" / "dissertation_emu.toml"


def catalogue_components(path: Path = FAULTS) -> dict[str, list[str]]:
    """Parameter faults of the catalogue by component."""
    from prognosis.catalogue import load_catalogue

    out: dict[str, list[str]] = {}
    for f in load_catalogue(path).faults:
        if f.parameter:
            out.setdefault(f.component, []).append(f.parameter)
    return out


def component_classes(arrs, components: dict[str, list[str]]) -> list[list[str]]:
    """Isolability classes of catalogue components (rows OR-ed within a component)."""
    faults = [p for ps in components.values() for p in ps]
    fsm = fault_signature_matrix(arrs, faults=faults)
    rows = {c: frozenset(j for p in ps for j in np.flatnonzero(fsm.matrix[fsm.faults.index(p)]))
            for c, ps in components.items()}
    groups: dict[frozenset, list[str]] = {}
    for c, r in rows.items():
        if r:
            groups.setdefault(r, []).append(c)
    return sorted(sorted(g) for g in groups.values())


def exact_residuals(model: Path, times=(3.0, 7.0, 15.0, 30.0)
                    ) -> dict[str, tuple[float, float]]:
    """Each ARR on the fault-free power-on trajectory: (largest |residual|, largest |term|).

    A term is a product ``w_k v_k`` of the relation written as ``w.v + c`` in the states
    and integrals ``v``, or a reading of one of the relation's sensors (a relation such
    as ``De7 - T_axle/TF`` cancels symbolically, leaving only rounding in ``w``).

    The model is linear, ``dx/dt = A x + b`` from ``x(0) = 0``.  A measured signal is an
    output ``y = C x + d``; ``D^k`` of a signal expression ``g = w.x + c`` is
    ``w A^(k-1) (A x + b)``; ``Int(g)`` is carried as an extra state ``dz/dt = w.x + c``,
    ``z(0) = 0``; observer states are the model's states.  The trajectory is the matrix
    exponential of the augmented system, so no step of the check is numerical
    integration or differentiation.
    """
    from scipy.linalg import expm

    bg = load_model(model)
    eqs = derive_state_equations(bg, assign_causality(bg))
    xs = list(eqs.states)
    n = len(xs)
    pvals = {sympy.Symbol(p.name): v
             for p, v in zip(eqs.params, eqs.param_values, strict=True)}
    pvals |= {u: sympy.sympify(e).subs(pvals)
              for u, e in zip(eqs.inputs, eqs.input_exprs, strict=True)}
    f = eqs.rhs.subs(pvals)
    A = np.array(f.jacobian(xs).evalf(), dtype=float)
    b = np.array(f.subs({x: 0 for x in xs}).evalf(), dtype=float).ravel()
    outs = dict(zip(eqs.outputs, eqs.out.subs(pvals), strict=True))
    # Derivatives act on the slow subspace: the winding modes (|lambda| > 1e3 1/s) have
    # died out (exp(-8e4 t)) long before the first sample, and A^k would amplify the
    # rounding left in them by up to (3e5)^k.  P_f = sum v u^T over those simple
    # eigenvalues (right and left eigenvectors, u.v = 1).
    lam, V = np.linalg.eig(A)
    lam_l, U = np.linalg.eig(A.T)
    Pf = np.zeros_like(A)
    for i in np.flatnonzero(np.abs(lam) > 1e3):
        j = int(np.argmin(np.abs(lam_l - lam[i])))
        v, u = V[:, i], U[:, j]
        Pf += np.real(np.outer(v, u) / (u @ v))
    As, bs = A - Pf @ A, b - Pf @ b
    arrs = derive_arrs(bg)
    ev = compile_residuals(arrs)
    known = {sympy.Symbol(k): v for k, v in ev.values.items()}
    known |= {sympy.Symbol(k): sympy.sympify(e).subs(known) for k, e in ev.input_exprs.items()}
    known |= {sympy.Symbol(k): 0 for k in ev.initial}
    by_name = {x.name: x for x in xs}
    to_states = {sympy.Symbol(k): e for k, e in outs.items()}
    to_states |= {sympy.Symbol(k): by_name[k] for k in by_name}

    def linear(g: sympy.Expr, over: list[sympy.Symbol]) -> tuple[np.ndarray, float]:
        fn = sympy.lambdify(over, g, "numpy")
        c = float(fn(*np.zeros(len(over))))
        w = np.array([float(fn(*row)) - c for row in np.eye(len(over))])
        return w, c

    prepared = []
    zsyms: list[sympy.Symbol] = []          # integral states, innermost first
    integrands: list[tuple[np.ndarray, float]] = []
    for arr in arrs:
        expr = arr.expr.subs(known)
        exact = {}
        for atom in expr.atoms(D):
            order, g = 0, atom
            while isinstance(g, D):
                order, g = order + 1, g.args[0]
            assert not g.has(Int), f"{arr.name}: derivative of an integral"
            w, _ = linear(g.subs(to_states), xs)
            for _ in range(order - 1):
                w = w @ As
            wa = w @ As
            exact[atom] = (sum(float(v) * x for v, x in zip(wa, xs, strict=True) if v)
                           + float(w @ bs))
        expr = expr.xreplace(exact).subs(to_states)
        while expr.has(Int):
            inner = [a for a in expr.atoms(Int) if not a.args[0].has(Int)]
            for atom in sorted(inner, key=sympy.count_ops):
                z = sympy.Symbol(f"_z{len(zsyms)}")
                integrands.append(linear(atom.args[0], [*xs, *zsyms]))
                zsyms.append(z)
                expr = expr.xreplace({atom: z})
        extra = expr.free_symbols - set(xs) - set(zsyms)
        assert not extra, f"{arr.name}: unresolved symbols {sorted(map(str, extra))}"
        prepared.append((arr.name, expr, arr.sensors))
    m = len(integrands)
    M = np.zeros((n + m + 1, n + m + 1))
    M[:n, :n], M[:n, -1] = A, b
    for k, (w, c) in enumerate(integrands):
        M[n + k, :n + len(w) - n] = w
        M[n + k, -1] = c
    z0 = np.zeros(n + m + 1)
    z0[-1] = 1.0
    Z = np.array([expm(M * tk) @ z0 for tk in times])
    X, Zint = Z[:, :n], Z[:, n:n + m]
    result = {}
    V = np.hstack([X, Zint])
    for name, body, sensors in prepared:
        # the relation is affine in the states: r = w.v + c; its terms are the w_k v_k
        w, c = linear(body, [*xs, *zsyms])
        r = V @ w + c
        reading = 0.0
        for sname in sensors:
            ws, cs = linear(outs[sname], xs)
            reading = max(reading, float(np.abs(X @ ws + cs).max()))
        result[name] = (float(np.abs(r).max()), max(float(np.abs(V * w).max()), reading))
    return result


# ----------------------------------------------------------------------------- tests


def test_catalogue_and_spec_validate_against_the_model():
    from prognosis.campaign_spec import check_spec, load_campaign_spec
    from prognosis.catalogue import load_catalogue, validate_catalogue

    bg = load_model(BASE)
    cat = load_catalogue(FAULTS)
    sensors = [n for n, s in bg.sensors.items() if s.diagnostic]
    validate_catalogue(cat, bg.parameters, sensors)
    spec = load_campaign_spec(SPEC)
    check_spec(spec, bg, BASE, cat, FAULTS)
    assert {"stator", "rotor", "gearbox", "wheel", "bogie", "core", "bearing"} <= set(
        cat.components)
    assert {f"sensor_De{i}" for i in range(1, 8)} <= set(cat.components)
    # the motor survey split: bearings > stator > rotor (EPRI 1983; IEEE MRWG 1985)
    rate = {c: sum(f.failure_rate for f in cat.faults_of(c)) for c in cat.components}
    assert rate["bearing"] > rate["stator"] > rate["rotor"]
    assert rate["stator"] / (rate["bearing"] + rate["stator"] + rate["rotor"]
                             + rate["core"]) == pytest.approx(0.365, abs=0.01)
    # the variant keeps every parameter and sensor of the base model
    var = load_model(VARIANT)
    validate_catalogue(cat, var.parameters, [n for n, s in var.sensors.items() if s.diagnostic])
    assert set(sensors) < {n for n, s in var.sensors.items() if s.diagnostic}


def test_seven_sensors_split_stator_from_rotor_not_wheel_from_gearbox():
    classes = component_classes(derive_arrs(load_model(BASE)), catalogue_components())
    assert ["bearing", "gearbox", "wheel"] in classes
    assert ["core", "stator"] in classes
    assert ["rotor"] in classes and ["bogie"] in classes


def test_added_sensors_split_stator_from_rotor_and_wheel_from_gearbox():
    classes = component_classes(derive_arrs(load_model(VARIANT)), catalogue_components())
    assert classes == [["bearing", "gearbox"], ["bogie"], ["core"], ["rotor"], ["stator"],
                       ["wheel"]]


@pytest.mark.slow
@pytest.mark.parametrize("model", [BASE, VARIANT], ids=["seven_sensors", "added_sensors"])
def test_fault_free_residuals_vanish(model):
    res = exact_residuals(model)
    assert len(res) == (7 if model == BASE else 9)
    for name, (r, scale) in res.items():
        assert scale > 0, name
        assert r <= 1e-6 * scale, f"{name}: |r| = {r:.3g}, largest term {scale:.3g}"


@pytest.mark.slow
def test_small_main_job_gives_component_probabilities_and_paths(tmp_path):
    from prognosis.pipeline import run_main_job

    job = run_main_job(tmp_path / "report", BASE, train_scenarios=150,
                       test_scenarios=60, workers=1, progress_bars=False)
    summary = job.summary()
    probs = summary["example"]["posterior_faulty"]
    for c in ("stator", "rotor", "gearbox", "wheel"):
        assert 0.0 <= probs[c] <= 1.0, (c, probs[c])
    paths = summary["example"]["paths"]
    assert paths and all(p["path"].startswith(p["component"]) for p in paths)
    assert [p["rank"] for p in paths] == list(range(1, len(paths) + 1))
    acc = summary["accuracy"]
    assert acc["n_scenarios"] > 0 and 0.0 <= acc["top1"] <= 1.0
    assert job.index.exists()
