"""The campaign evaluator: compiled batch simulation, residuals, alarms, deviations.

:class:`ScenarioEvaluator` is the ``evaluate_chunk`` of :func:`prognosis.campaign.run_campaign`
for any shipped model with sensors.  One call simulates a whole chunk of
:class:`~prognosis.campaign.FaultScenario` as lanes of one
:func:`bg_core.batch.simulate_batch` call per operating point, corrupts the sampled
sensor readings (sensor faults, white noise), evaluates every ARR on all scenarios at
once (:class:`bg_core.residuals.ResidualEvaluator` on arrays of shape
``(n_scenarios, n_samples)``) and summarises each scenario in one row (the columns of
:meth:`ScenarioEvaluator.columns`).  :func:`calibrate` sets the thresholds and the
deviation bands from nominal Monte Carlo scenarios; the value it returns,
:class:`Calibration`, is frozen and JSON-able, is stored in ``campaign.json`` through
:meth:`ScenarioEvaluator.record`, and must be reused unchanged for a held-out campaign.

Operating points and the simulation window
------------------------------------------
An :class:`~prognosis.campaign.OperatingPoint` names a *profile*, a window of the model's
default run, and a *load factor*.  The model's campaign specification
(:mod:`prognosis.campaign_spec`, ``data/campaigns/<model>.toml``) gives the window start
per profile (``nominal``, t = 0, in the generic specification) and the model's *load
parameter*, which the load factor multiplies in the simulation and, as a known quantity,
in the ARRs (on the EMU traction drive ``car.M_c``, the car mass per driven axle, known
from the air-spring pressure; the wheel's normal load ``wheel.N = car.M_c*car.g_n`` is
substituted into the equations when the model is loaded, so it follows the override).
A model without a load parameter accepts only load factor 1.

For each (profile, load factor) one *reference run* with nominal parameters from t = 0
to the window start (rtol 1e-8) gives the start state ``x0``; every scenario simulates
only ``[t_start, t_start + duration]`` from that ``x0``.  Monte Carlo draws therefore
start with a small transient; the ARRs hold on any trajectory, so the residuals do not
care.  The reference run is continued over the window to give the nominal mean of
every model output (for the deviation statistic).  Calibrated references are stored in
the calibration; others are computed once per process when first needed.

Faults
------
``FaultScenario.onset`` is in seconds *after the window start*.  Abrupt parameter faults
(``multiplicative``, ``additive``) change the parameter at the onset (a
``simulate_batch`` change).  A parameter ``drift`` is a staircase: the value is
piecewise constant over steps of :attr:`Calibration.drift_step` seconds from the onset,
each step holding the drift law's value at the step's midpoint.  Sensor faults act on the
sampled reading (:meth:`~prognosis.campaign.FaultInjection.apply`), before the white
measurement noise (standard deviations ``FaultScenario.sensor_noise``, drawn from
``numpy.random.default_rng(scenario.seed)``, one ``(n_sensors, n_samples)`` standard
normal matrix per scenario, sensors in sorted order) is added.  The parameters of the
known inputs (the inverter's command: ``supply.*`` on the traction drive) keep their
nominal values: the monitor knows the command it sent, and a Monte Carlo phase error on
an integrated frequency would otherwise throw the window's start state away.

Residual statistics and alarms
------------------------------
Only samples after ``settle`` seconds from the window start count (the Savitzky-Golay
edge and the Monte Carlo start transient).  With ``a = |r| / threshold``:
``R:peak = max a``, ``R:rms = sqrt(mean r^2) / threshold``.  *Persistence rule*: an alarm
is raised when ``a > 1`` on ``persistence`` consecutive samples; ``R:time_to_alarm`` is
the time of the last of them minus the onset (negative when the alarm precedes the onset,
i.e. a false alarm; for nominal scenarios it is counted from the window start).  The
threshold of residual ``R`` for a profile is ``margin`` times the ``1 - false_alarm``
quantile, over the nominal calibration scenarios, of the persistent level
``max_t min(|r(t)|, ..., |r(t + persistence - 1)|)`` (:func:`bg_core.residuals.fixed_thresholds`
on these per-scenario levels), so a nominal scenario alarms with probability at most
``false_alarm``.

Deviation of a model output ``V`` (``T_e``, ``T_mesh``, ``F_t``, ``w_c`` on the drive):
``V:dev = (mean V - mean V_ref) / rms(V_ref)`` over the samples after the settle time,
``V_ref`` the reference run of the scenario's operating point; ``V:state`` is ``"low"``
or ``"high"`` outside the band ``[lo, hi]`` (the ``false_alarm/2`` and
``1 - false_alarm/2`` quantiles of the nominal calibration deviations, widened by
``(margin - 1)`` half-widths on each side), else ``"normal"``.

References
----------
.. [1] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision*, Springer
   2008, ch. 5 (ARR residuals, fixed thresholds, coherence vector).
.. [2] A. Savitzky, M. J. E. Golay, *Analytical Chemistry* 36(8) (1964) 1627-1639.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from prognosis._model_setup import (
    ModelSetup,
    Settings,
    model_setup,
    prime_start_states,
    reference_run,
)
from prognosis._scenario_batch import group_scenarios, persistent, simulate_group
from prognosis.calibration import FORMAT_VERSION, Calibration, Reference, reference_key
from prognosis.campaign import (
    STATUS_FAILED,
    STATUS_OK,
    Campaign,
    CampaignResult,
    FaultScenario,
    OperatingPoint,
    build_campaign,
)
from prognosis.campaign_spec import CampaignSpec, spec_for_model
from prognosis.catalogue import FaultCatalogue, load_catalogue
from prognosis.exceptions import CampaignError
from prognosis.nominal_calibration import calibrate, default_sensor_noise

__all__ = [
    "Reference",
    "Calibration",
    "ScenarioEvaluator",
    "calibrate",
    "with_references",
    "default_sensor_noise",
    "prime_start_states",
    "default_campaign",
    "training_table",
]


# --------------------------------------------------------------------------- evaluator


@dataclass(frozen=True)
class ScenarioEvaluator:
    """Evaluate chunks of campaign scenarios (the ``evaluate_chunk`` of ``run_campaign``).

    Picklable: holds the model path, the calibration and solver options; the model is
    loaded, derived and compiled lazily once per process (the batch kernel comes from the
    disk cache).  The window, sampling, settle time, persistence and drift step come from
    the calibration.

    Parameters
    ----------
    model_path : str
        The model file (the one calibrated: its hash is checked).
    calibration : Calibration
        From :func:`calibrate`.
    rtol, atol : float
        Solver tolerances.
    method : str
        Batch method: ``"dopri5"`` (default), ``"rodas4"`` or ``"auto"``.
    threads : int
        Threads of the batch engine per call (1: run_campaign's processes use the cores).
    max_steps : int
        Step budget per scenario.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> from prognosis.campaign import FaultScenario
    >>> path = str(MODEL_DIR / "dc_motor.toml")
    >>> cal = calibrate(path, n_nominal=8, duration=0.2, n_points=201, settle=0.02)
    >>> ev = ScenarioEvaluator(path, cal)
    >>> row = ev([FaultScenario(0, (), {}, {"i_a": 0.01}, OperatingPoint(), 0, 1)]).iloc[0]
    >>> row["status"], bool(row["ARR_j_a:alarm"])
    ('ok', False)
    """

    model_path: str
    calibration: Calibration
    rtol: float = 1e-6
    atol: float = 1e-6
    method: str = "dopri5"
    threads: int = 1
    max_steps: int = 1_000_000

    def _settings(self, setup: ModelSetup) -> Settings:
        c = self.calibration
        return Settings(c.duration, c.n_points, c.settle, c.drift_step, c.load_parameter,
                         float(self.rtol), float(self.atol), self.method, int(self.threads),
                         int(self.max_steps))

    def columns(self) -> list[str]:
        """The result columns, in order.

        Returns
        -------
        list of str
            ``scenario_id``, ``status``, ``message``, then per residual ``R:alarm``,
            ``R:time_to_alarm``, ``R:peak``, ``R:rms``, then per output ``V:dev``,
            ``V:state``.

        Examples
        --------
        >>> ScenarioEvaluator.columns.__name__
        'columns'
        """
        cols = ["scenario_id", "status", "message"]
        for r in self.calibration.residuals:
            cols += [f"{r}:alarm", f"{r}:time_to_alarm", f"{r}:peak", f"{r}:rms"]
        for v in self.calibration.outputs:
            cols += [f"{v}:dev", f"{v}:state"]
        return cols

    def _check(self, setup: ModelSetup) -> None:
        c = self.calibration
        if setup.sha256 != c.model_sha256:
            raise CampaignError(
                f"{self.model_path}: the model file differs from the one calibrated "
                f"(model {c.model!r}); calibrate again")

    def __call__(self, chunk: Sequence[FaultScenario]) -> pd.DataFrame:
        """Simulate and summarise a chunk of scenarios.

        Parameters
        ----------
        chunk : sequence of FaultScenario
            The scenarios (any operating points of calibrated profiles).

        Returns
        -------
        pandas.DataFrame
            One row per scenario, columns :meth:`columns`.  A scenario whose solver fails
            has status ``"failed"``, its reason in ``message``, NaN statistics and no
            alarm.

        Raises
        ------
        CampaignError
            On a profile the calibration does not know, a load factor on a model without
            load parameter, or a model file that differs from the calibrated one.
        """
        setup = model_setup(self.model_path)
        self._check(setup)
        st = self._settings(setup)
        c = self.calibration
        scenarios = list(chunk)
        n = len(scenarios)
        nr, nv = len(c.residuals), len(c.outputs)
        alarm = np.zeros((nr, n), dtype=bool)
        tta = np.full((nr, n), np.nan)
        peak = np.full((nr, n), np.nan)
        rms = np.full((nr, n), np.nan)
        dev = np.full((nv, n), np.nan)
        state = np.full((nv, n), None, dtype=object)
        status = [STATUS_OK] * n
        message = [""] * n
        for (prof, lf), idx in group_scenarios(scenarios).items():
            if prof not in c.thresholds:
                raise CampaignError(
                    f"operating point profile {prof!r} is not calibrated; the calibration "
                    f"knows {', '.join(sorted(c.thresholds))}")
            t_start = c.profiles[prof]
            ref = reference_run(setup, st, prof, t_start, lf, c.references)
            group = [scenarios[k] for k in idx]
            g = simulate_group(setup, st, group, t_start, ref, lf)
            thr = np.array([c.thresholds[prof][r] for r in c.residuals])
            a = np.abs(g.residuals) / thr[:, None, None]
            with np.errstate(invalid="ignore"):
                pk = a.max(axis=-1)
                rm = np.sqrt(np.mean(g.residuals ** 2, axis=-1)) / thr[:, None]
                above = persistent(a, c.persistence) > 1.0
            fired = above.any(axis=-1)
            first = np.argmax(above, axis=-1) + c.persistence - 1
            t_alarm = g.t_post[first]
            onset = np.array([s.onset if s.onset is not None else 0.0 for s in group])
            cols = np.asarray(idx)
            alarm[:, cols] = fired & g.ok[None, :]
            tta[:, cols] = np.where(fired & g.ok[None, :], t_alarm - onset[None, :], np.nan)
            peak[:, cols] = pk
            rms[:, cols] = rm
            mean = np.array([ref.mean[o] for o in c.outputs])
            scale = np.array([ref.scale[o] for o in c.outputs])
            d = ((g.outputs_mean - mean) / scale).T  # (nv, n_group)
            dev[:, cols] = d
            lo = np.array([c.bands[prof][o][0] for o in c.outputs])[:, None]
            hi = np.array([c.bands[prof][o][1] for o in c.outputs])[:, None]
            lab = np.where(d < lo, "low", np.where(d > hi, "high", "normal")).astype(object)
            lab[:, ~g.ok] = None
            state[:, cols] = lab
            for j, k in enumerate(idx):
                if not g.ok[j]:
                    status[k] = STATUS_FAILED
                    message[k] = g.messages[j] or "simulation failed"
        data: dict[str, Any] = {
            "scenario_id": np.array([s.id for s in scenarios], dtype=np.int64),
            "status": status,
            "message": message,
        }
        for i, r in enumerate(c.residuals):
            data[f"{r}:alarm"] = alarm[i]
            data[f"{r}:time_to_alarm"] = tta[i]
            data[f"{r}:peak"] = peak[i]
            data[f"{r}:rms"] = rms[i]
        for i, v in enumerate(c.outputs):
            data[f"{v}:dev"] = dev[i]
            data[f"{v}:state"] = state[i]
        return pd.DataFrame(data, columns=self.columns())

    @property
    def preload_models(self) -> tuple[str, ...]:
        """Model files a campaign's forkserver sets up once before forking workers.

        Returns
        -------
        tuple of str
            The model path (see :func:`prognosis.campaign.run_campaign`).

        Examples
        --------
        >>> ScenarioEvaluator.preload_models.__doc__.split(".")[0]
        "Model files a campaign's forkserver sets up once before forking workers"
        """
        return (str(self.model_path),)

    def record(self) -> dict[str, Any]:
        """The JSON-able description for ``run_campaign(evaluator=...)``.

        Returns
        -------
        dict
            Evaluator name and version, model name and path, sensors, solver settings and
            the calibration.

        Examples
        --------
        >>> ScenarioEvaluator.record.__name__
        'record'
        """
        c = self.calibration
        return {
            "evaluator": "prognosis.evaluator.ScenarioEvaluator",
            "version": FORMAT_VERSION,
            "model": c.model,
            "model_path": str(self.model_path),
            "sensors": list(c.sensors),
            "settings": {
                "rtol": float(self.rtol), "atol": float(self.atol), "method": self.method,
                "max_steps": int(self.max_steps), "duration": c.duration,
                "n_points": c.n_points, "settle": c.settle, "persistence": c.persistence,
                "drift_step": c.drift_step, "false_alarm": c.false_alarm,
                "margin": c.margin, "load_parameter": c.load_parameter,
            },
            "calibration": c.to_dict(),
        }


# --------------------------------------------------------------------------- setup helpers


def with_references(model: str | PathLike[str], calibration: Calibration,
                    operating_points: Iterable[OperatingPoint], *,
                    method: str = "dopri5") -> Calibration:
    """Add the nominal references of more operating points to a calibration.

    Thresholds and bands are unchanged (they are per profile); only the start state and
    output means of each new (profile, load factor) are computed, so that worker
    processes need not run the reference runs themselves.

    Parameters
    ----------
    model : str or path-like
        The calibrated model file.
    calibration : Calibration
        The calibration.
    operating_points : iterable of OperatingPoint
        Operating points of calibrated profiles.
    method : str
        Batch integration method of the reference runs (the campaign's).

    Returns
    -------
    Calibration
        The same calibration when nothing is new, else a copy with the new references.

    Raises
    ------
    CampaignError
        On a profile the calibration does not know or a model file that differs.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> path = MODEL_DIR / "dc_motor.toml"
    >>> cal = calibrate(path, n_nominal=4, duration=0.2, n_points=201, settle=0.02)
    >>> with_references(path, cal, [OperatingPoint()]) is cal
    True
    """
    setup = model_setup(model)
    ScenarioEvaluator(str(model), calibration, method=method)._check(setup)
    st = ScenarioEvaluator(str(model), calibration, method=method)._settings(setup)
    refs = dict(calibration.references)
    for op in operating_points:
        if op.profile not in calibration.thresholds:
            raise CampaignError(
                f"operating point {op.name!r}: profile {op.profile!r} is not calibrated; "
                f"the calibration knows {', '.join(sorted(calibration.thresholds))}")
        key = reference_key(op.profile, op.load_factor)
        if key not in refs:
            refs[key] = reference_run(setup, st, op.profile, calibration.profiles[op.profile],
                                   float(op.load_factor), {})
    if len(refs) == len(calibration.references):
        return calibration
    return dataclasses.replace(calibration, references=refs)


def default_campaign(
    model: str | PathLike[str],
    faults: str | PathLike[str] | FaultCatalogue,
    *,
    scenarios: int | None = None,
    n_monte_carlo: int | None = None,
    severities_per_fault: int = 3,
    seed: int = 0,
    operating_points: Sequence[OperatingPoint] | None = None,
    onset: float | Sequence[float] | None = None,
    double_faults: bool | Sequence[Sequence[str]] = False,
    sensor_noise: Mapping[str, float] | None = None,
    calibration: Calibration | None = None,
    n_nominal: int | None = None,
    calibration_seed: int | None = None,
    duration: float | None = None,
    n_points: int | None = None,
    nominal_share: float | None = None,
    spec: CampaignSpec | None = None,
) -> tuple[Campaign, ScenarioEvaluator]:
    """Build a campaign and its calibrated evaluator for a model and a fault catalogue.

    Parameters
    ----------
    model : str or path-like
        The model file.
    faults : str, path-like or FaultCatalogue
        The fault catalogue (file or loaded).
    scenarios : int, optional
        Approximate number of scenarios: sets ``n_monte_carlo`` to
        ``max(1, round(scenarios / cells))`` (cells: nominal plus fault x severity x onset
        x operating point).  Give this or ``n_monte_carlo`` (default 1).
    n_monte_carlo : int, optional
        Monte Carlo replicates per cell.
    severities_per_fault : int
        Severity levels per fault.
    seed : int
        Campaign seed.
    operating_points : sequence of OperatingPoint, optional
        Default: the specification's training operating points.
    onset : float or sequence of float, optional
        Fault onset(s), s after the window start (default: the specification's).
    double_faults : bool or sequence of pairs
        As in :func:`~prognosis.campaign.build_campaign`.
    sensor_noise : mapping of str to float, optional
        Default :func:`default_sensor_noise` (or the calibration's).
    calibration : Calibration, optional
        Reuse this calibration (a held-out campaign must); else :func:`calibrate` on the
        operating points with ``calibration_seed``.
    n_nominal : int, optional
        Nominal scenarios per operating point of a new calibration (default: the
        specification's, 32 in the generic one).
    calibration_seed : int, optional
        Default ``seed`` plus the specification's calibration seed offset (1,000,003).
    duration : float, optional
        Window length of a new calibration, s (default: the specification's).
    n_points : int, optional
        Samples per window of a new calibration (default: the specification's).
    nominal_share : float, optional
        Fraction of the ``scenarios`` that are nominal (fault-free), in [0, 1): the
        network learns its false-alarm rates from them.  Default: one Monte Carlo cell
        per operating point, like every fault cell.
    spec : CampaignSpec, optional
        The model's campaign specification (defaults above, profiles, load parameter,
        noise rule and calibration settings); default
        :func:`prognosis.campaign_spec.spec_for_model`.

    Returns
    -------
    (Campaign, ScenarioEvaluator)
        The campaign and its evaluator.

    Raises
    ------
    CampaignError, CatalogueError
        On bad options, an unknown profile or a catalogue that names unknown parameters.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("ra", "armature", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Ra"),))
    >>> c, ev = default_campaign(MODEL_DIR / "dc_motor.toml", cat, n_monte_carlo=2,
    ...                          severities_per_fault=2, n_nominal=8, duration=0.2,
    ...                          n_points=201)
    >>> len(c.scenarios), ev.calibration.model
    (6, 'dc_motor')
    """
    cat = faults if isinstance(faults, FaultCatalogue) else load_catalogue(faults)
    setup = model_setup(model)
    spec = spec if spec is not None else spec_for_model(model)
    ops = list(spec.operating_points if operating_points is None else operating_points)
    onset = spec.onset if onset is None else onset
    if calibration is None:
        calibration = calibrate(
            model, operating_points=ops,
            n_nominal=spec.calibration.n_nominal if n_nominal is None else n_nominal,
            seed=(seed + spec.calibration.seed_offset if calibration_seed is None
                  else calibration_seed),
            duration=duration, n_points=n_points, sensor_noise=sensor_noise, spec=spec,
            method=spec.window.method)
    for op in ops:
        if op.profile not in calibration.thresholds:
            raise CampaignError(
                f"operating point {op.name!r}: profile {op.profile!r} is not calibrated; "
                f"the calibration knows {', '.join(sorted(calibration.thresholds))}")
    calibration = with_references(model, calibration, ops, method=spec.window.method)
    noise = dict(calibration.sensor_noise) if sensor_noise is None else dict(sensor_noise)
    n_onsets = 1 if not isinstance(onset, Sequence) else len(onset)
    if n_monte_carlo is None:
        if scenarios is None:
            n_monte_carlo = 1
        else:
            cells = len(ops) * (1 + len(cat.faults) * severities_per_fault * n_onsets)
            n_monte_carlo = max(1, round(scenarios / cells))
    nominal_mc = None
    if nominal_share is not None:
        if not (isinstance(nominal_share, int | float) and 0.0 <= nominal_share < 1.0):
            raise CampaignError(f"nominal_share must be in [0, 1), found {nominal_share!r}")
        if scenarios is None:
            raise CampaignError("nominal_share needs scenarios (the campaign size)")
        nominal_mc = max(1, round(nominal_share * scenarios / len(ops)))
        faulty = len(ops) * len(cat.faults) * severities_per_fault * n_onsets
        n_monte_carlo = max(1, round((1.0 - nominal_share) * scenarios / max(faulty, 1)))
    campaign = build_campaign(
        setup.bg.parameters, setup.sensors, cat, n_monte_carlo=n_monte_carlo,
        severities_per_fault=severities_per_fault, seed=seed, double_faults=double_faults,
        onset=onset, operating_points=ops, sensor_noise=noise,
        nominal_monte_carlo=nominal_mc)
    return campaign, ScenarioEvaluator(str(Path(model).resolve()), calibration,
                                       method=spec.window.method)


def training_table(results: CampaignResult | pd.DataFrame, structure: Any) -> pd.DataFrame:
    """The network's training table: one column per structure node, one row per ok scenario.

    Component nodes (``layer == "component"``) are ``"faulty"`` when the scenario's
    ``component`` or ``partner_component`` is the node, else ``"ok"``; variable nodes
    take ``V:state``; residual nodes are ``"1"``/``"0"`` from ``R:alarm``.  Only rows with
    ``status == "ok"`` are kept.

    Parameters
    ----------
    results : CampaignResult or pandas.DataFrame
        Campaign results (``load_campaign_results(dir)`` or its ``frame``).
    structure : networkx.DiGraph
        Nodes with attribute ``layer`` in {component, variable, residual}.

    Returns
    -------
    pandas.DataFrame
        String columns named by node, in the structure's node order.

    Raises
    ------
    CampaignError
        If a node has no or an unknown layer, or the results lack its column.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph()
    >>> g.add_node("rotor", layer="component"); g.add_node("R1", layer="residual")
    >>> g.add_edge("rotor", "R1")
    >>> df = pd.DataFrame({"status": ["ok", "ok", "failed"], "component": ["rotor", None, None],
    ...                    "partner_component": [None, None, None],
    ...                    "R1:alarm": [True, False, False]})
    >>> training_table(df, g).to_dict("list")
    {'rotor': ['faulty', 'ok'], 'R1': ['1', '0']}
    """
    frame = results.frame if isinstance(results, CampaignResult) else results
    if "status" not in frame.columns:
        raise CampaignError("training_table: the results have no 'status' column")
    rows = frame[frame["status"] == STATUS_OK]
    out: dict[str, Any] = {}
    for node, attrs in structure.nodes(data=True):
        layer = attrs.get("layer")
        if layer == "component":
            for col in ("component", "partner_component"):
                if col not in rows.columns:
                    raise CampaignError(f"training_table: the results have no {col!r} column "
                                        f"(needed for component node {node!r})")
            faulty = (rows["component"] == node).fillna(False).to_numpy(bool) | (
                rows["partner_component"] == node).fillna(False).to_numpy(bool)
            out[str(node)] = np.where(faulty, "faulty", "ok")
        elif layer == "variable":
            col = f"{node}:state"
            if col not in rows.columns:
                raise CampaignError(f"training_table: the results have no column {col!r} "
                                    f"for variable node {node!r}")
            vals = rows[col]
            if vals.isna().any():
                raise CampaignError(f"training_table: column {col!r} is missing on an ok row")
            out[str(node)] = vals.astype(str).to_numpy()
        elif layer == "residual":
            col = f"{node}:alarm"
            if col not in rows.columns:
                raise CampaignError(f"training_table: the results have no column {col!r} "
                                    f"for residual node {node!r}")
            vals = rows[col]
            if vals.isna().any():
                raise CampaignError(f"training_table: column {col!r} is missing on an ok row")
            out[str(node)] = np.where(vals.astype(bool).to_numpy(), "1", "0")
        else:
            raise CampaignError(f"training_table: node {node!r} has layer {layer!r}; expected "
                                f"component, variable or residual")
    return pd.DataFrame(out, index=pd.RangeIndex(len(rows)))
