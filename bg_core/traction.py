"""Traction helpers: equivalent circuit, V/f profile and energy ledger.

The induction machine's equivalent circuit, the V/f profile, and an energy ledger of a
simulated bond graph.

These are the independent references the traction models are validated against
(``tests/reference/test_traction.py``):

- :func:`equivalent_circuit` gives the steady state of a three-phase induction machine
  from its per-phase T equivalent circuit (torque, currents, powers), and
  :func:`steady_state_fluxes` the stationary-frame flux linkages of that steady state
  (the states of the ``induction_motor_electrical`` capsule);
- :func:`vf_frequency` and :func:`vf_voltage` restate the ``vf_inverter`` capsule's
  frequency ramp and voltage law in numpy;
- :func:`energy_ledger` integrates the power of every source and resistor of a simulated
  model and evaluates the energy of every storage element, so that
  supplied = stored + dissipated can be checked on any trajectory.

References
----------
.. [1] P. C. Krause, O. Wasynczuk, S. D. Sudhoff, *Analysis of Electric Machinery and
   Drive Systems*, 2nd ed., IEEE Press/Wiley 2002, ch. 4 (induction machine, steady-state
   equivalent circuit, free acceleration of the 500-hp machine) and ch. 9 (constant
   volts-per-hertz operation).
.. [2] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics*, 5th ed., Wiley
   2012, ch. 7 (energy of storage fields, power conservation of junctions and two-ports).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy

from bg_core.elements import LAW_SYMBOLS, Element, state_name
from bg_core.equations import StateEquations, T
from bg_core.exceptions import SimulationError, StructuralError
from bg_core.graph import BondGraph
from bg_core.types import ElementKind

__all__ = [
    "SteadyState",
    "equivalent_circuit",
    "motor_parameters",
    "steady_state_fluxes",
    "vf_frequency",
    "vf_voltage",
    "EnergyLedger",
    "energy_ledger",
]


@dataclass(frozen=True, slots=True)
class SteadyState:
    """Steady state of a three-phase induction machine on a balanced sinusoidal supply.

    Phasors are rms, per phase, referred to the stator, with the phase-a voltage as the
    zero-angle reference.  ``rotor_current`` flows from the magnetising branch into the
    rotor branch (the textbook ``I'_r``).

    Parameters
    ----------
    slip : float
        Slip ``s = 1 - np*w_m/w_e``.
    torque : float
        Electromagnetic torque, N*m (positive motoring).
    speed : float
        Mechanical speed, rad/s.
    synchronous_speed : float
        ``w_e/np``, rad/s.
    stator_current, rotor_current, magnetising_current : complex
        Phasors, A rms.
    input_power : float
        Electrical power taken from the supply, W.
    airgap_power : float
        Power crossing the air gap, W (``torque * synchronous_speed``).
    """

    slip: float
    torque: float
    speed: float
    synchronous_speed: float
    stator_current: complex
    rotor_current: complex
    magnetising_current: complex
    input_power: float
    airgap_power: float


def equivalent_circuit(
    *,
    Rs: float,
    Lls: float,
    Lm: float,
    Llr: float,
    Rr: float,
    pole_pairs: float,
    V_ll: float,
    f: float,
    slip: float,
) -> SteadyState:
    """Steady state from the per-phase T equivalent circuit.

    ``Z = Rs + jw Lls + (jw Lm) || (Rr/s + jw Llr)`` on the phase voltage ``V_ll/sqrt(3)``;
    the torque is ``3 |I'_r|^2 (Rr/s) / (w_e/np)``.

    Parameters
    ----------
    Rs, Lls, Lm, Llr, Rr : float
        Stator resistance and leakage, magnetising inductance, rotor leakage and
        resistance (stator-referred), ohm and H.
    pole_pairs : float
        Pole pairs ``np``.
    V_ll : float
        Line-to-line rms voltage, V.
    f : float
        Supply frequency, Hz (positive).
    slip : float
        Slip, nonzero (negative for generating/braking).

    Returns
    -------
    SteadyState
        Torque, speed, currents and powers.

    Raises
    ------
    ValueError
        If the slip is zero or the frequency is not positive.

    References
    ----------
    .. [1] Krause, Wasynczuk, Sudhoff, *Analysis of Electric Machinery and Drive Systems*,
       2nd ed., 2002, sec. 4.9 (steady-state operation).

    Examples
    --------
    The Krause 500-hp machine at its rated slip (1773 rpm) gives its rated torque:

    >>> ss = equivalent_circuit(Rs=0.262, Lls=3.199e-3, Lm=0.14329, Llr=3.199e-3,
    ...                         Rr=0.187, pole_pairs=2, V_ll=2300.0, f=60.0, slip=0.015)
    >>> round(ss.torque)
    1999
    """
    if slip == 0:
        raise ValueError(
            "equivalent_circuit: the slip must be nonzero (the rotor branch "
            "is open at synchronous speed: torque 0)"
        )
    if not f > 0:
        raise ValueError(f"equivalent_circuit: the frequency must be positive, found {f}")
    w = 2 * math.pi * f
    v = V_ll / math.sqrt(3)
    zs = complex(Rs, w * Lls)
    zm = complex(0.0, w * Lm)
    zr = complex(Rr / slip, w * Llr)
    i_s = v / (zs + zm * zr / (zm + zr))
    i_r = i_s * zm / (zm + zr)
    i_m = i_s - i_r
    ws = w / pole_pairs
    p_gap = 3 * abs(i_r) ** 2 * Rr / slip
    return SteadyState(
        slip=slip,
        torque=p_gap / ws,
        speed=(1 - slip) * ws,
        synchronous_speed=ws,
        stator_current=i_s,
        rotor_current=i_r,
        magnetising_current=i_m,
        input_power=3 * (v * i_s.conjugate()).real,
        airgap_power=p_gap,
    )


def motor_parameters(params: Mapping[str, float], prefix: str = "motor.") -> dict[str, float]:
    """The equivalent-circuit arguments from the parameters of an assembled model.

    Parameters
    ----------
    params : mapping of str to float
        Parameter values of a model using the ``induction_motor_electrical`` capsule
        (for example ``StateEquations.param_dict()``).
    prefix : str
        The capsule instance prefix.

    Returns
    -------
    dict
        ``Rs, Lls, Lm, Llr, Rr, pole_pairs`` for :func:`equivalent_circuit`.  ``Rs`` is
        the phase-a resistance; the phases must be equal.

    Raises
    ------
    ValueError
        If the three stator resistances differ (the equivalent circuit is per phase of a
        symmetric machine).
    """
    rs = [params[f"{prefix}Rs_{k}"] for k in "abc"]
    if max(rs) - min(rs) > 1e-12 * max(abs(x) for x in rs):
        raise ValueError(
            f"motor_parameters: the stator resistances differ ({rs}); the "
            "equivalent circuit needs a symmetric machine"
        )
    return {
        "Rs": rs[0],
        "Lls": params[f"{prefix}Lls"],
        "Lm": params[f"{prefix}Lm"],
        "Llr": params[f"{prefix}Llr"],
        "Rr": params[f"{prefix}Rr"],
        "pole_pairs": params[f"{prefix}np"],
    }


def steady_state_fluxes(
    ss: SteadyState, *, Lls: float, Lm: float, Llr: float, t: float = 0.0, f: float
) -> dict[str, float]:
    """Stationary-frame flux linkages of a steady state, as the motor capsule's states.

    The capsule uses the power-invariant Clarke transform, so a balanced set of peak
    phase value ``X`` is the space vector ``sqrt(3/2) X e^{j w t}``; its rotor current is
    oriented into the field (``i_r = -I'_r``).

    Parameters
    ----------
    ss : SteadyState
        From :func:`equivalent_circuit`.
    Lls, Lm, Llr : float
        Inductances, H.
    t : float
        Time, s (the supply phase angle is ``2 pi f t``).
    f : float
        Supply frequency, Hz.

    Returns
    -------
    dict
        ``{"p_L_sa", "p_L_sb", "p_L_ra", "p_L_rb"}`` (unprefixed state names), Wb.
    """
    rot = math.sqrt(3.0) * cmath.exp(1j * 2 * math.pi * f * t)  # sqrt(3/2) * sqrt(2) (rms)
    i_s = ss.stator_current * rot
    i_r = -ss.rotor_current * rot
    psi_s = (Lls + Lm) * i_s + Lm * i_r
    psi_r = (Llr + Lm) * i_r + Lm * i_s
    return {"p_L_sa": psi_s.real, "p_L_sb": psi_s.imag, "p_L_ra": psi_r.real, "p_L_rb": psi_r.imag}


def _stage_times(
    t: np.ndarray, f_s: float, a_1: float, a_2: float, f_max: float, t_0: float
) -> tuple[np.ndarray, np.ndarray]:
    t1 = f_s / a_1
    t2 = (f_max - f_s) / a_2
    tt = np.maximum(np.asarray(t, dtype=float) - t_0, 0.0)
    return np.minimum(tt, t1), np.clip(tt - t1, 0.0, t2)


def vf_frequency(
    t: Any, *, f_s: float, a_1: float, a_2: float, f_max: float, t_0: float
) -> np.ndarray:
    """Output frequency of the ``vf_inverter`` capsule.

    Parameters
    ----------
    t : array_like
        Time, s.
    f_s, a_1, a_2, f_max, t_0 : float
        The capsule's parameters: base frequency (Hz), ramp rates below and above it
        (Hz/s), final frequency (Hz), start time (s).

    Returns
    -------
    numpy.ndarray
        Frequency, Hz.

    Examples
    --------
    >>> float(vf_frequency(16.0, f_s=60.0, a_1=4.0, a_2=2.0, f_max=100.0, t_0=1.0))
    60.0
    """
    s1, s2 = _stage_times(np.asarray(t), f_s, a_1, a_2, f_max, t_0)
    return np.asarray(a_1 * s1 + a_2 * s2)


def vf_voltage(
    t: Any, *, V_ll: float, V_0: float, f_s: float, a_1: float, a_2: float, f_max: float, t_0: float
) -> np.ndarray:
    """Line-to-line rms voltage of the ``vf_inverter`` capsule.

    ``V = min(V_0 + (V_ll - V_0) f/f_s, V_ll)``.

    Parameters
    ----------
    t : array_like
        Time, s.
    V_ll, V_0 : float
        Rated and boost voltage, V (line-to-line rms).
    f_s, a_1, a_2, f_max, t_0 : float
        As :func:`vf_frequency`.

    Returns
    -------
    numpy.ndarray
        Voltage, V.
    """
    f = vf_frequency(t, f_s=f_s, a_1=a_1, a_2=a_2, f_max=f_max, t_0=t_0)
    return np.minimum(V_0 + (V_ll - V_0) * f / f_s, V_ll)


@dataclass(frozen=True, eq=False)
class EnergyLedger:
    """Energy accounts of a simulated trajectory.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, s.
    supplied : mapping of str to numpy.ndarray
        Energy delivered into the model by each source element since ``t[0]``, J.
    dissipated : mapping of str to numpy.ndarray
        Energy taken by each resistor since ``t[0]``, J.
    stored : mapping of str to numpy.ndarray
        Energy held by each storage element (fields included) at each sample, J.
    """

    t: np.ndarray
    supplied: Mapping[str, np.ndarray]
    dissipated: Mapping[str, np.ndarray]
    stored: Mapping[str, np.ndarray]

    def total_supplied(self) -> np.ndarray:
        """Energy delivered by all sources since the first sample, J.

        Returns
        -------
        numpy.ndarray
            One value per sample.
        """
        return np.asarray(sum(self.supplied.values(), np.zeros_like(self.t)))

    def total_dissipated(self) -> np.ndarray:
        """Energy dissipated in all resistors since the first sample, J.

        Returns
        -------
        numpy.ndarray
            One value per sample.
        """
        return np.asarray(sum(self.dissipated.values(), np.zeros_like(self.t)))

    def stored_change(self) -> np.ndarray:
        """Change of the stored energy since the first sample, J.

        Returns
        -------
        numpy.ndarray
            One value per sample.
        """
        h = np.asarray(sum(self.stored.values(), np.zeros_like(self.t)))
        change: np.ndarray = h - h[0]
        return change

    def residual(self) -> np.ndarray:
        """``supplied - (stored change + dissipated)``, J: zero for an exact balance.

        Returns
        -------
        numpy.ndarray
            One value per sample.
        """
        res: np.ndarray = self.total_supplied() - self.stored_change() - self.total_dissipated()
        return res


def _into(bg: BondGraph, name: str) -> tuple[str, int]:
    (b,) = bg.bonds_of(name)
    return b.name, (1 if b.head.element == name else -1)


def _law_energy(law_expr: sympy.Expr, var: sympy.Symbol, state: sympy.Symbol) -> sympy.Expr:
    dummy = sympy.Dummy("s", real=True)
    integral = sympy.integrate(law_expr.xreplace({var: dummy}), (dummy, 0, state))
    if integral.has(sympy.Integral):
        raise StructuralError(f"energy_ledger: cannot integrate the law {law_expr} in closed form")
    return integral


def _storage_energy(
    bg: BondGraph,
    eqs: StateEquations,
    el: Element,
    flow: Mapping[str, sympy.Expr],
    effort: Mapping[str, sympy.Expr],
) -> sympy.Expr:
    states = set(eqs.states)
    if el.kind in (ElementKind.IF, ElementKind.CF):
        m = sympy.Matrix(el.matrix)
        xs = sympy.Matrix([sympy.Symbol(state_name(el.name, el.kind, p)) for p in el.ports])
        if all(x in states for x in xs):
            return (xs.T * m.inv() * xs)[0, 0] / 2
        fin = sympy.Matrix(
            [
                sgn * (flow if el.kind is ElementKind.IF else effort)[b]
                for b, sgn in (_port_into(bg, el, p) for p in el.ports)
            ]
        )
        return (fin.T * m * fin)[0, 0] / 2
    x = sympy.Symbol(state_name(el.name, el.kind))
    b, sgn = _into(bg, el.name)
    if x in states:
        if el.law is None:
            k = el.exprs["i" if el.kind is ElementKind.I else "c"]
            return x**2 / (2 * k)
        var = LAW_SYMBOLS["p" if el.kind is ElementKind.I else "q"]
        return _law_energy(el.law.expr, var, x)
    if el.law is not None:
        raise StructuralError(
            f"energy_ledger: storage element {el.name!r} has a nonlinear "
            "law and derivative causality; its energy is not supported"
        )
    if el.kind is ElementKind.I:
        return el.exprs["i"] * (sgn * flow[b]) ** 2 / 2
    return el.exprs["c"] * effort[b] ** 2 / 2


def _port_into(bg: BondGraph, el: Element, port: str) -> tuple[str, int]:
    b = bg.port_bond(el.name, port)
    return b.name, (1 if b.head.element == el.name else -1)


def _vectorised(args: tuple[Any, ...], exprs: list[sympy.Expr]) -> Callable[..., list[Any]]:
    func: Callable[..., list[Any]] = sympy.lambdify(
        args, exprs, modules="numpy", cse=True, docstring_limit=0
    )
    return func


def energy_ledger(
    bg: BondGraph, eqs: StateEquations, result: Any, params: Mapping[str, float] | None = None
) -> EnergyLedger:
    """Integrate source and resistor powers and evaluate stored energies along a trajectory.

    Every one-port source (Se, MSe, Sf, MSf) delivers ``e*f`` along its bond, every
    resistor takes ``e*f``, every storage element holds its energy: ``p^2/(2i)``,
    ``q^2/(2c)``, ``x^T M^-1 x/2`` for fields, the integral of a nonlinear law from 0, or
    ``i f^2/2`` / ``c e^2/2`` for linear storage in derivative causality.  Powers are
    integrated with the cumulative Simpson rule over the result's samples, so sample
    densely (several points per period of the fastest oscillation).

    Parameters
    ----------
    bg : BondGraph
        The model.
    eqs : StateEquations
        Its state equations (integral causality), as simulated.
    result : SimulationResult
        A trajectory of ``eqs``.
    params : mapping of str to float, optional
        The parameter overrides the trajectory was simulated with.

    Returns
    -------
    EnergyLedger
        Supplied, dissipated and stored energy, per element, at every sample.

    Raises
    ------
    SimulationError
        If the result is empty or does not belong to ``eqs``.
    StructuralError
        If a storage element's energy cannot be written in closed form.

    References
    ----------
    .. [1] Karnopp, Margolis, Rosenberg, *System Dynamics*, 5th ed., 2012, sec. 7.1.
    """
    from scipy.integrate import cumulative_simpson

    from bg_core.simulate import parameter_vector

    if tuple(result.states) != tuple(s.name for s in eqs.states) or result.t.size < 3:
        raise SimulationError(
            f"energy_ledger: the result does not hold a trajectory of "
            f"{eqs.name!r} with at least 3 samples"
        )
    effort = {b: eqs.efforts[i, 0] for i, b in enumerate(eqs.bonds)}
    flow = {b: eqs.flows[i, 0] for i, b in enumerate(eqs.bonds)}
    power_names: list[tuple[str, str]] = []
    power_exprs: list[sympy.Expr] = []
    stored_names: list[str] = []
    stored_exprs: list[sympy.Expr] = []
    for name, el in bg.elements.items():
        k = el.kind
        if k in (ElementKind.SE, ElementKind.MSE, ElementKind.SF, ElementKind.MSF):
            b, sgn = _into(bg, name)
            power_names.append(("source", name))
            power_exprs.append(-sgn * effort[b] * flow[b])
        elif k is ElementKind.R:
            b, sgn = _into(bg, name)
            power_names.append(("resistor", name))
            power_exprs.append(sgn * effort[b] * flow[b])
        elif k in (ElementKind.I, ElementKind.C, ElementKind.IF, ElementKind.CF):
            stored_names.append(name)
            stored_exprs.append(_storage_energy(bg, eqs, el, flow, effort))
    p = parameter_vector(eqs, params)
    t = np.asarray(result.t, dtype=float)
    x = np.asarray(result.x, dtype=float).T
    u = []
    for expr in eqs.input_exprs:
        fu = sympy.lambdify((T, list(eqs.params)), expr, modules="numpy")
        u.append(np.broadcast_to(np.asarray(fu(t, p), dtype=float), t.shape))
    args = (T, list(eqs.states), list(eqs.params), list(eqs.inputs))
    with np.errstate(all="ignore"):
        pw = _vectorised(args, power_exprs)(t, list(x), p, u) if power_exprs else []
        hs = _vectorised(args, stored_exprs)(t, list(x), p, u) if stored_exprs else []
    supplied: dict[str, np.ndarray] = {}
    dissipated: dict[str, np.ndarray] = {}
    for (what, name), val in zip(power_names, pw, strict=True):
        arr = np.broadcast_to(np.asarray(val, dtype=float), t.shape)
        acc = cumulative_simpson(arr, x=t, initial=0.0)
        (supplied if what == "source" else dissipated)[name] = acc
    stored = {
        name: np.broadcast_to(np.asarray(val, dtype=float), t.shape).copy()
        for name, val in zip(stored_names, hs, strict=True)
    }
    return EnergyLedger(
        t.copy(), MappingProxyType(supplied), MappingProxyType(dissipated), MappingProxyType(stored)
    )
