"""Calibrating a campaign evaluator on nominal Monte Carlo runs: noise, thresholds, bands.

:func:`default_sensor_noise` applies a specification's noise rule
(:class:`prognosis.campaign_spec.NoiseRule`) to a model's nominal reference windows;
:func:`calibrate` sets the residual thresholds and the deviation bands of every profile
from nominal scenarios and returns the frozen :class:`~prognosis.calibration.Calibration`
(see :mod:`prognosis.evaluator` for the statistics).  Settings a caller leaves out come
from the model's campaign specification (:func:`prognosis.campaign_spec.spec_for_model`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from os import PathLike

import numpy as np

from prognosis._model_setup import (
    THRESHOLD_FLOOR,
    Settings,
    load_param,
    model_setup,
    nominal_vector,
    profile_start,
    reference_run,
    settle_index,
    window_times,
)
from prognosis._scenario_batch import group_scenarios, persistent, simulate_group
from prognosis.calibration import Calibration, Reference, reference_key
from prognosis.campaign import OperatingPoint, build_campaign
from prognosis.campaign_spec import CampaignSpec, spec_for_model
from prognosis.catalogue import FaultCatalogue, FaultMode
from prognosis.exceptions import CampaignError

__all__ = ["default_sensor_noise", "calibrate"]


def default_sensor_noise(model: str | PathLike[str], *, profiles: Iterable[str] = ("nominal",),
                         duration: float = 0.5, n_points: int = 501,
                         spec: CampaignSpec | None = None) -> dict[str, float]:
    """Default white measurement noise per sensor, by the specification's noise rule.

    The generic rule (:class:`prognosis.campaign_spec.NoiseRule`), by the sensor's unit:
    currents (A): 0.5 % of the largest absolute reading over the nominal reference
    windows of ``profiles``; voltages (V): 0.1 % of it (phase voltages are sensed per PWM
    period by the inverter's own voltage measurement, far less noisy than a sampled
    current, and integrated in the flux ARRs, where their noise is a random walk);
    rotational speeds (rad/s): 0.05 rad/s; train speed (m/s): 0.002 m/s (a Doppler
    radar's resolution); any other unit: 0.5 % of the largest reading.

    Parameters
    ----------
    model : str or path-like
        The model file.
    profiles : iterable of str
        Profiles (of the specification) whose reference windows give the ranges.
    duration : float
        Window length, s.
    n_points : int
        Samples per window.
    spec : CampaignSpec, optional
        The model's campaign specification (profiles, load parameter, noise rule);
        default :func:`prognosis.campaign_spec.spec_for_model`.

    Returns
    -------
    dict of str to float
        Standard deviation per sensor, in sensor units.

    Raises
    ------
    CampaignError
        On an unknown profile or a missing model file.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> noise = default_sensor_noise(MODEL_DIR / "dc_motor.toml")
    >>> noise["w"]
    0.05
    """
    from bg_core.batch import simulate_batch

    setup = model_setup(model)
    spec = spec if spec is not None else spec_for_model(model)
    st = Settings(duration, n_points, 0.0, duration, load_param(setup, spec.load_parameter),
                  1e-6, 1e-6, "auto", 1, 1_000_000)
    peak = np.zeros(len(setup.sensors))
    for prof in profiles:
        t_start = profile_start(prof, spec.profiles)
        ref = reference_run(setup, st, prof, t_start, 1.0, {})
        r = simulate_batch(setup.kernel, nominal_vector(setup, st, 1.0, "noise")[None, :],
                           t_start + duration, t_start=t_start, n_points=n_points,
                           x0=np.asarray(ref.x0), workers=1)
        peak = np.maximum(peak, np.nanmax(np.abs(r.y[0][:, setup.sensor_index]), axis=0))
    return {name: spec.noise.value(name, (setup.bg.sensors[name].unit or ""), float(peak[i]))
            for i, name in enumerate(setup.sensors)}


def calibrate(
    model: str | PathLike[str],
    *,
    operating_points: Sequence[OperatingPoint] = (OperatingPoint(),),
    n_nominal: int = 64,
    seed: int = 0,
    duration: float | None = None,
    n_points: int | None = None,
    settle: float | None = None,
    persistence: int | None = None,
    false_alarm: float | None = None,
    margin: float | None = None,
    drift_step: float | None = None,
    sensor_noise: Mapping[str, float] | None = None,
    profiles: Mapping[str, float] | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    method: str = "dopri5",
    spec: CampaignSpec | None = None,
) -> Calibration:
    """Calibrate thresholds and deviation bands on nominal Monte Carlo scenarios.

    The nominal scenarios are those of :func:`~prognosis.campaign.build_campaign` with an
    empty catalogue (same tolerance draw rule, seed streams and noise), ``n_nominal`` per
    operating point.  Thresholds and bands are pooled per *profile* over its operating
    points (load factors), so a held-out campaign on other loads of the same profiles can
    reuse them; the references of the given operating points are stored.

    Parameters
    ----------
    model : str or path-like
        The model file.
    operating_points : sequence of OperatingPoint
        Operating points; every profile must be in ``profiles``.
    n_nominal : int
        Nominal scenarios per operating point.
    seed : int
        Seed of the calibration campaign (use another than the training campaign's).
    duration : float, optional
        Window length, s.
    n_points : int, optional
        Samples per window.
    settle : float, optional
        Seconds after the window start before samples count.
    persistence : int, optional
        Consecutive samples above threshold that raise an alarm.
    false_alarm : float, optional
        Target per-scenario false-alarm probability per residual, in (0, 1).
    margin : float, optional
        Factor >= 1 on the quantile and on the band half-width.
    drift_step : float, optional
        Step of the parameter-drift staircase, s.
    sensor_noise : mapping of str to float, optional
        Noise per sensor; default :func:`default_sensor_noise`.
    profiles : mapping of str to float, optional
        Window start per profile.
    rtol, atol : float
        Solver tolerances (the evaluator uses the same).
    method : str
        Batch method (``"dopri5"`` is fastest on the traction windows).
    spec : CampaignSpec, optional
        The model's campaign specification: the default of every optional setting
        above (window, calibration settings, profiles, noise rule) and the load
        parameter; default :func:`prognosis.campaign_spec.spec_for_model` (generic
        values: 0.5 s, 501 points, settle 0.05 s, persistence 3, false alarm 0.01,
        margin 1.2, drift step 0.05 s).

    Returns
    -------
    Calibration
        Frozen, JSON-able.

    Raises
    ------
    CampaignError
        On an unknown profile, a bad option, a missing model file or a failed reference
        run.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> cal = calibrate(MODEL_DIR / "dc_motor.toml", n_nominal=8, duration=0.2,
    ...                 n_points=201, settle=0.02)
    >>> cal.residuals, sorted(cal.thresholds["nominal"]) == sorted(cal.residuals)
    (('ARR_j_a', 'ARR_j_m'), True)
    """
    spec = spec if spec is not None else spec_for_model(model)
    cs = spec.calibration
    duration = spec.window.duration if duration is None else duration
    n_points = spec.window.n_points if n_points is None else n_points
    settle = spec.window.settle if settle is None else settle
    persistence = cs.persistence if persistence is None else persistence
    false_alarm = cs.false_alarm if false_alarm is None else false_alarm
    margin = cs.margin if margin is None else margin
    drift_step = cs.drift_step if drift_step is None else drift_step
    profiles = spec.profiles if profiles is None else profiles
    if not 0.0 < false_alarm < 1.0:
        raise CampaignError(f"calibrate: false_alarm must be in (0, 1), found {false_alarm!r}")
    if not margin >= 1.0:
        raise CampaignError(f"calibrate: margin must be >= 1, found {margin!r}")
    if not isinstance(persistence, int) or persistence < 1:
        raise CampaignError(f"calibrate: persistence must be an integer >= 1, found "
                            f"{persistence!r}")
    if not (duration > 0 and 0 <= settle < duration and drift_step > 0):
        raise CampaignError(f"calibrate: need duration > 0, 0 <= settle < duration and "
                            f"drift_step > 0, found {duration!r}, {settle!r}, {drift_step!r}")
    from bg_core.residuals import fixed_thresholds

    setup = model_setup(model)
    for op in operating_points:
        profile_start(op.profile, profiles)
    st = Settings(float(duration), int(n_points), float(settle), float(drift_step),
                   load_param(setup, spec.load_parameter), float(rtol), float(atol), method, 1,
                   1_000_000)
    if int(n_points) - settle_index(window_times(st, 0.0), settle) < max(persistence, 7):
        raise CampaignError(f"calibrate: too few samples after the settle time "
                            f"({n_points} points over {duration} s, settle {settle} s)")
    noise = dict(sensor_noise) if sensor_noise is not None else default_sensor_noise(
        model, profiles=sorted({op.profile for op in operating_points}), duration=duration,
        n_points=n_points, spec=spec)
    # The nominal scenarios of a campaign (same draw rule and seed streams); a catalogue
    # must hold a fault, so a placeholder one is given and its scenarios are dropped.
    placeholder = FaultCatalogue((FaultMode("_calibration", "_none", "multiplicative",
                                            (0.0, 1.0), 0.0,
                                            parameter=next(iter(setup.bg.parameters))),))
    campaign = build_campaign(setup.bg.parameters, setup.sensors, placeholder,
                              n_monte_carlo=n_nominal, severities_per_fault=1, seed=seed,
                              operating_points=operating_points, sensor_noise=noise)
    nominal = [s for s in campaign.scenarios if not s.faults]
    levels: dict[str, list[np.ndarray]] = {}
    devs: dict[str, list[np.ndarray]] = {}
    references: dict[str, Reference] = {}
    for (prof, lf), idx in group_scenarios(nominal).items():
        t_start = profile_start(prof, profiles)
        ref = reference_run(setup, st, prof, t_start, lf, {})
        references[reference_key(prof, lf)] = ref
        g = simulate_group(setup, st, [nominal[k] for k in idx], t_start, ref, lf)
        if not g.ok.all():
            k = int(np.flatnonzero(~g.ok)[0])
            raise CampaignError(f"calibrate: nominal scenario at {prof!r}, load {lf:g} failed "
                                f"({g.messages[k]}); loosen the tolerances or shorten the "
                                f"window")
        lev = persistent(np.abs(g.residuals), persistence).max(axis=-1)  # (n_arr, n)
        levels.setdefault(prof, []).append(lev.T)
        scale = np.array([ref.scale[o] for o in setup.outputs])
        mean = np.array([ref.mean[o] for o in setup.outputs])
        devs.setdefault(prof, []).append((g.outputs_mean - mean) / scale)
    thresholds: dict[str, dict[str, float]] = {}
    bands: dict[str, dict[str, tuple[float, float]]] = {}
    for prof in levels:
        lev = np.concatenate(levels[prof], axis=0)
        th = fixed_thresholds(lev, false_alarm_rate=false_alarm, names=setup.ev.names)
        thresholds[prof] = {n: max(float(v) * margin, THRESHOLD_FLOOR)
                            for n, v in th.to_dict().items()}
        d = np.concatenate(devs[prof], axis=0)
        b: dict[str, tuple[float, float]] = {}
        for i, o in enumerate(setup.outputs):
            lo, hi = np.quantile(d[:, i], [false_alarm / 2, 1 - false_alarm / 2])
            w = (margin - 1.0) * (hi - lo) / 2 + 1e-12
            b[o] = (float(lo - w), float(hi + w))
        bands[prof] = b
    used = {op.profile for op in operating_points}
    return Calibration(
        model=setup.name, model_sha256=setup.sha256, residuals=tuple(setup.ev.names),
        sensors=setup.sensors, outputs=setup.outputs,
        profiles={p: float(v) for p, v in profiles.items() if p in used},
        duration=float(duration), n_points=int(n_points), settle=float(settle),
        persistence=int(persistence), false_alarm=float(false_alarm), margin=float(margin),
        drift_step=float(drift_step), load_parameter=st.load_parameter,
        thresholds=thresholds, bands=bands, references=references, n_nominal=int(n_nominal),
        sensor_noise={k: float(v) for k, v in sorted(noise.items())},
    )
