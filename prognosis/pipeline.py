"""From a campaign directory to a learned diagnosis system, its accuracy and its report.

The steps of DESIGN.md's pipeline after the campaign, as free functions on files:

- :func:`system_from_campaign`: read a campaign directory, rebuild the model, its ARRs,
  fault signature matrix and propagation DAG, and learn (or load) the Bayesian network;
- :func:`report_from_directory`: the same, plus the accuracy on a held-out campaign when
  one is given, written as a report folder (:func:`prognosis.report.write_report`);
- :func:`held_out_catalogue`: the catalogue of a held-out campaign, whose severities lie
  between the trained ones.

The campaign directory records everything needed: the spec (parameters, sensors,
catalogue, seed) and the evaluator's description (model file, sensors, settings,
thresholds), so nothing is recomputed from defaults that may have changed.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

from prognosis.campaign import CampaignResult, _thaw, load_campaign_results
from prognosis.catalogue import FaultCatalogue, catalogue_from_dict, catalogue_to_dict
from prognosis.exceptions import CampaignError
from prognosis.network import PrognosisNetwork

__all__ = [
    "DEFAULT_HORIZON_HOURS",
    "NOMINAL_SHARE",
    "SEVERITY_LEVELS",
    "DOUBLE_FAULTS",
    "DiagnosisSystem",
    "failure_rates",
    "held_out_catalogue",
    "model_of_campaign",
    "system_from_campaign",
    "report_from_directory",
    "MainJob",
    "example_pattern",
    "run_main_job",
]

logger = logging.getLogger(__name__)

#: Severity levels per fault of a training campaign (a held-out campaign runs the
#: midpoints between them, :func:`held_out_catalogue`).
SEVERITY_LEVELS: int = 3

#: Share of nominal (fault-free) scenarios in the main job's campaigns: the network learns
#: its false-alarm rates from them, and the held-out false-alarm rate is measured on them.
NOMINAL_SHARE: float = 0.15

#: Double faults of the main job on the EMU drive (when the catalogue has these faults):
#: neighbours on the drive train whose effects meet in the same balances, so that the
#: network sees some two-fault parent configurations instead of extrapolating them all.
DOUBLE_FAULTS: tuple[tuple[str, str], ...] = (
    ("stator_winding", "rotor_bars"),
    ("bearing_lubrication", "gear_mesh"),
    ("gear_mesh", "wheel_wear"),
    ("bearing_lubrication", "wheel_wear"),
)

#: Prior horizon when neither the caller nor the catalogue gives one: one year of
#: operation (8,760 h).
DEFAULT_HORIZON_HOURS: float = 8760.0


@dataclass(frozen=True)
class DiagnosisSystem:
    """A learned diagnosis system and everything it was built from.

    Parameters
    ----------
    bg : bg_core.graph.BondGraph
        The model.
    arrs : bg_core.arr.ARRSet
        Its ARRs for the campaign's sensors.
    fsm : bg_core.fsm.FaultSignatureMatrix
        The fault signature matrix of ``arrs``.
    catalogue : FaultCatalogue
        The campaign's fault catalogue.
    dag : networkx.DiGraph
        The fault-propagation DAG (network structure).
    network : PrognosisNetwork
        The learned (or loaded) Bayesian network.
    results : CampaignResult
        The training campaign.
    horizon_hours : float
        Horizon of the component priors, operating hours.
    """

    bg: Any
    arrs: Any
    fsm: Any
    catalogue: FaultCatalogue
    dag: nx.DiGraph
    network: PrognosisNetwork
    results: CampaignResult
    horizon_hours: float


def failure_rates(catalogue: FaultCatalogue) -> dict[str, float]:
    """Failure rate of every component: the sum of its fault modes' rates.

    Parameters
    ----------
    catalogue : FaultCatalogue
        The catalogue.

    Returns
    -------
    dict
        Component to failures per 1e6 operating hours (competing exponential modes add).

    Examples
    --------
    >>> from prognosis.catalogue import FaultMode
    >>> cat = FaultCatalogue((
    ...     FaultMode("a", "rotor", "multiplicative", (0.1, 0.5), 1.0, parameter="Rr"),
    ...     FaultMode("b", "rotor", "additive", (0.1, 0.5), 0.5, parameter="Lm")))
    >>> failure_rates(cat)
    {'rotor': 1.5}
    """
    return {c: float(sum(f.failure_rate for f in catalogue.faults_of(c)))
            for c in catalogue.components}


def held_out_catalogue(catalogue: FaultCatalogue, levels: int) -> FaultCatalogue:
    """A catalogue whose ``levels - 1`` severity levels fall halfway between the trained ones.

    A campaign built with ``severities_per_fault=levels`` runs each fault at ``levels``
    evenly spaced severities from ``lo`` to ``hi``.  With the returned catalogue and
    ``severities_per_fault=levels - 1``, the held-out campaign runs each fault at the
    midpoints between consecutive trained levels (the midpoint of the range when
    ``levels`` is 1 or 2).

    Parameters
    ----------
    catalogue : FaultCatalogue
        The training catalogue.
    levels : int
        Severity levels per fault of the training campaign (>= 1).

    Returns
    -------
    FaultCatalogue
        Same faults and rates, narrowed severity ranges.

    Raises
    ------
    CampaignError
        If ``levels`` is not a positive integer.

    Examples
    --------
    >>> from prognosis.catalogue import FaultMode
    >>> cat = FaultCatalogue((FaultMode("a", "rotor", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Rr"),))
    >>> held_out_catalogue(cat, 3).faults[0].severity   # trained 0.1, 0.3, 0.5
    (0.2, 0.4)
    """
    if not isinstance(levels, int) or isinstance(levels, bool) or levels < 1:
        raise CampaignError(f"held_out_catalogue: levels must be a positive integer, "
                            f"found {levels!r}")
    data = catalogue_to_dict(catalogue)
    for fault in data["faults"].values():
        lo, hi = (float(v) for v in fault["severity"])
        if levels <= 2:
            mid = 0.5 * (lo + hi)
            span = max(abs(hi - lo) * 1e-6, 1e-12)
            fault["severity"] = [mid - span, mid + span]
        else:
            step = (hi - lo) / (levels - 1)
            fault["severity"] = [round(lo + step / 2, 12), round(hi - step / 2, 12)]
    return catalogue_from_dict(data, source=f"{catalogue.source} (held out)")


def model_of_campaign(result: CampaignResult) -> tuple[Any, Any]:
    """The model and ARRs a campaign was run on, from its evaluator record.

    Parameters
    ----------
    result : CampaignResult
        From :func:`prognosis.campaign.load_campaign_results`.

    Returns
    -------
    tuple
        ``(bg, arrs)``: the BondGraph and its ARRs for the recorded sensors.

    Raises
    ------
    CampaignError
        If the record names no model, or its model file no longer exists.
    """
    from bg_core.arr import derive_arrs
    from bg_core.io import MODEL_DIR, load_model

    record = dict(result.evaluator)
    model = record.get("model_path") or record.get("model")
    if not model:
        raise CampaignError(f"{result.out_dir}/campaign.json: the evaluator record names no "
                            "model; expected a campaign written by prognosis campaign")
    path = Path(str(model))
    if not path.is_file() and (MODEL_DIR / f"{model}.toml").is_file():
        path = MODEL_DIR / f"{model}.toml"
    if not path.is_file():
        raise CampaignError(f"{result.out_dir}/campaign.json: model file '{model}' not found")
    bg = load_model(path)
    sensors = record.get("sensors")
    arrs = derive_arrs(bg, sensors=list(sensors)) if sensors else derive_arrs(bg)
    return bg, arrs


def system_from_campaign(
    campaign: str | os.PathLike[str] | CampaignResult,
    *,
    network: str | os.PathLike[str] | PrognosisNetwork | None = None,
    horizon_hours: float | None = None,
    residual_model: str = "hybrid",
    equivalent_sample_size: float = 5.0,
    progress: Callable[[str], None] | None = None,
) -> DiagnosisSystem:
    """Learn (or load) the diagnosis system of a campaign directory.

    Parameters
    ----------
    campaign : path-like or CampaignResult
        The training campaign.
    network : path-like or PrognosisNetwork, optional
        Use this network instead of learning one (a BIF/XMLBIF file or a network).
    horizon_hours : float, optional
        Horizon of the component priors; default the catalogue's ``horizon_hours``, else
        :data:`DEFAULT_HORIZON_HOURS`.
    residual_model : {"table", "noisy-or", "hybrid"}
        CPD model of the residual nodes (:func:`prognosis.learning.learn_network`);
        ``"hybrid"`` (default) keeps the counts where the campaign ran a parent
        configuration and the noisy-OR extrapolation where it did not.
    equivalent_sample_size : float
        Prior strength of the tables.
    progress : callable, optional
        Called with a short message before each step.

    Returns
    -------
    DiagnosisSystem
        Model, ARRs, FSM, catalogue, DAG, network and the campaign.

    Raises
    ------
    CampaignError
        If the campaign has no successful scenario or its record is incomplete.
    """
    from bg_core.fsm import fault_signature_matrix
    from prognosis.evaluator import training_table
    from prognosis.learning import learn_network
    from prognosis.network import load_network
    from prognosis.propagation import propagation_dag

    say = progress or (lambda _msg: None)
    result = campaign if isinstance(campaign, CampaignResult) else load_campaign_results(campaign)
    if result.n_ok == 0:
        raise CampaignError(f"{result.out_dir}: the campaign has no successful scenario "
                            f"({result.n_failed} failed, {len(result.missing)} not run)")
    say("rebuilding the model, ARRs and fault signature matrix")
    bg, arrs = model_of_campaign(result)
    fsm = fault_signature_matrix(arrs)
    # the stored spec is frozen (tuples, read-only mappings): thaw it to plain data
    catalogue = catalogue_from_dict(_thaw(result.spec["catalogue"]),
                                    source=f"{result.out_dir}/campaign.json")
    dag = propagation_dag(arrs, catalogue, fsm_edges=True)
    horizon = horizon_hours if horizon_hours is not None else (
        catalogue.horizon_hours or DEFAULT_HORIZON_HOURS)
    if isinstance(network, PrognosisNetwork):
        net = network
    elif network is not None:
        net = load_network(Path(network), infer_layers=True)
    else:
        say(f"learning the network from {result.n_ok} scenarios")
        net = learn_network(dag, training_table(result.frame, dag),
                            failure_rates=failure_rates(catalogue), horizon_hours=horizon,
                            residual_model=residual_model,  # type: ignore[arg-type]
                            variable_model="hybrid",
                            equivalent_sample_size=equivalent_sample_size,
                            name=f"{bg.name}_prognosis")
    return DiagnosisSystem(bg, arrs, fsm, catalogue, dag, net, result, float(horizon))


def report_from_directory(
    campaign: str | os.PathLike[str] | CampaignResult,
    out_dir: str | os.PathLike[str],
    *,
    network: str | os.PathLike[str] | PrognosisNetwork | None = None,
    test: str | os.PathLike[str] | CampaignResult | None = None,
    examples: list[Mapping[str, int]] | None = None,
    engine: str = "pyagrum-ss",
    progress: Callable[[str], None] | None = None,
    system: DiagnosisSystem | None = None,
) -> tuple[Path, Any]:
    """Write the report folder of a campaign (and its accuracy on a held-out campaign).

    Parameters
    ----------
    campaign : path-like or CampaignResult
        The training campaign.
    out_dir : path-like
        Report folder.
    network : path-like or PrognosisNetwork, optional
        The network to report on (default: learned from ``campaign``).
    test : path-like or CampaignResult, optional
        A held-out campaign; adds the accuracy section.
    examples : list of mapping, optional
        Alarm patterns to diagnose in the report (default: the most frequent ones).
    engine : str
        Inference engine.
    progress : callable, optional
        Called with a short message before each step.
    system : DiagnosisSystem, optional
        An already built system (skips :func:`system_from_campaign`).

    Returns
    -------
    tuple
        ``(index_path, accuracy)``; ``accuracy`` is None without ``test``.
    """
    from prognosis.accuracy import evaluate_accuracy
    from prognosis.report import write_report

    say = progress or (lambda _msg: None)
    sysm = system or system_from_campaign(campaign, network=network, progress=progress)
    accuracy = None
    if test is not None:
        held = test if isinstance(test, CampaignResult) else load_campaign_results(test)
        say(f"scoring the network on {held.n_ok} held-out scenarios")
        accuracy = evaluate_accuracy(sysm.network, held.frame, fsm=sysm.fsm,
                                     engine=engine)  # type: ignore[arg-type]
    index = write_report(out_dir, bg=sysm.bg, arrs=sysm.arrs, fsm=sysm.fsm, dag=sysm.dag,
                         network=sysm.network, results=sysm.results, accuracy=accuracy,
                         examples=examples, progress=progress)
    return index, accuracy


@dataclass(frozen=True)
class MainJob:
    """What :func:`run_main_job` did and found.

    Parameters
    ----------
    out_dir : pathlib.Path
        The report folder.
    index : pathlib.Path
        Its ``index.html``.
    network_path : pathlib.Path
        The learned network (BIF; an XMLBIF copy sits beside it).
    system : DiagnosisSystem
        The learned system.
    test : CampaignResult
        The held-out campaign.
    accuracy : prognosis.accuracy.AccuracyReport
        Accuracy on the held-out campaign.
    example : dict
        The example alarm pattern (residual to 0/1) and where it comes from.
    diagnosis : prognosis.inference.Diagnosis
        Its posterior.
    paths : pandas.DataFrame
        Its ranked propagation paths.
    timings : dict
        Wall seconds per step.
    """

    out_dir: Path
    index: Path
    network_path: Path
    system: DiagnosisSystem
    test: CampaignResult
    accuracy: Any
    example: dict[str, Any]
    diagnosis: Any
    paths: Any
    timings: dict[str, float]

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (written as ``summary.json``).

        Returns
        -------
        dict
            Model, campaigns, network, accuracy, the example's posteriors and paths,
            timings.
        """
        train = self.system.results
        comp = {str(n): float(p) for n, s, p in zip(
            self.diagnosis.posterior["node"], self.diagnosis.posterior["state"],
            self.diagnosis.posterior["probability"], strict=True) if s == "faulty"}
        return {
            "model": self.system.bg.name,
            "sensors": [s.name for s in self.system.arrs.dbg.sensors],
            "arrs": list(self.system.arrs.names),
            "campaigns": {
                "train": {"dir": str(train.out_dir), "scenarios": train.n_scenarios,
                          "ok": train.n_ok, "failed": train.n_failed},
                "test": {"dir": str(self.test.out_dir), "scenarios": self.test.n_scenarios,
                         "ok": self.test.n_ok, "failed": self.test.n_failed},
            },
            "network": {"path": str(self.network_path),
                        "nodes": len(self.system.network.nodes),
                        "components": list(self.system.network.components),
                        "horizon_hours": self.system.horizon_hours},
            "accuracy": {k: (float(v) if isinstance(v, int | float) else v)
                         for k, v in self.accuracy.summary.items()},
            "example": {"evidence": self.example["evidence"],
                        "source": self.example["source"],
                        "posterior_faulty": comp,
                        "map": dict(self.diagnosis.map),
                        "paths": self.paths.to_dict(orient="records")},
            "report": str(self.index),
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
        }


def example_pattern(network: PrognosisNetwork, results: CampaignResult | Any,
                    component: str | None = None) -> dict[str, Any]:
    """The most frequent non-empty alarm pattern of one component's faults.

    Parameters
    ----------
    network : PrognosisNetwork
        The network (its residual nodes name the ``R:alarm`` columns).
    results : CampaignResult or pandas.DataFrame
        Campaign results.
    component : str, optional
        Whose single-fault scenarios to look at (default: the first of ``wheel``,
        ``gearbox``, ``rotor`` present, else any faulty scenario).

    Returns
    -------
    dict
        ``{"evidence": {residual: 0|1}, "source": text, "count": n}``.

    Raises
    ------
    CampaignError
        If no scenario raised any alarm.
    """
    frame = results.frame if isinstance(results, CampaignResult) else results
    frame = frame[frame["status"].astype(str) == "ok"]
    residuals = list(network.residuals)
    cols = [f"{r}:alarm" for r in residuals]
    missing = [c for c in cols if c not in frame.columns]
    if missing:
        raise CampaignError(f"campaign results: no column '{missing[0]}'")
    single = frame[frame["partner_component"].isna()] if "partner_component" in frame else frame
    choices = [component] if component else [c for c in ("wheel", "gearbox", "rotor")
                                             if c in network.components]
    for comp in [*choices, None]:
        rows = single[single["component"] == comp] if comp else single[
            single["component"].notna()]
        alarms = rows[cols].astype("boolean").fillna(False).astype(int)
        alarms = alarms[alarms.sum(axis=1) > 0]
        if len(alarms):
            counts = alarms.value_counts()
            pattern = counts.index[0]
            evidence = {r: int(v) for r, v in zip(residuals, pattern, strict=True)}
            what = f"{comp} faults" if comp else "faulty scenarios"
            return {"evidence": evidence, "count": int(counts.iloc[0]),
                    "source": f"the most frequent alarm pattern of the {what} "
                              f"({int(counts.iloc[0])} of {len(rows)} scenarios)"}
    raise CampaignError("campaign results: no scenario raised an alarm; no example pattern")


def run_main_job(
    out_dir: str | os.PathLike[str] = "prognosis-report",
    model: str | os.PathLike[str] | None = None,
    faults: str | os.PathLike[str] | None = None,
    *,
    train_scenarios: int = 12000,
    test_scenarios: int = 4800,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
    progress_bars: bool = True,
) -> MainJob:
    """The whole job: campaigns, network, accuracy, report (``prognosis run``).

    Runs a training campaign and a held-out campaign (another seed, severities halfway
    between the trained ones, the held-out operating points, the training thresholds)
    into ``out_dir/campaigns/``, learns the network (``out_dir/network.bif`` and
    ``.xmlbif``), scores it on the held-out campaign and writes the report folder; then
    diagnoses an example alarm pattern.  Campaign directories are reused when they hold
    the same campaign (a killed run resumes) and replaced when the campaign changed.

    Parameters
    ----------
    out_dir : path-like
        Report folder (default ``./prognosis-report``).
    model : path-like, optional
        Model file (default: the shipped EMU traction drive).
    faults : path-like, optional
        Fault catalogue (default: ``data/faults/<model name>.toml``).
    train_scenarios, test_scenarios : int
        Approximate campaign sizes.
    seed : int
        Seed of the training campaign (the held-out one uses ``seed + 1``).
    workers : int, optional
        Local worker processes (default one per core).
    scheduler : str, optional
        Dask scheduler address instead of local workers.
    progress : callable, optional
        Called with a short message before each step.
    progress_bars : bool
        Show the campaigns' progress bars.

    Returns
    -------
    MainJob
        Paths, the system, accuracy, the example diagnosis and timings.

    Raises
    ------
    CampaignError, CatalogueError, ModelFileError
        On a missing catalogue or a bad model.
    """
    import json
    import time

    from bg_core.io import DATA_DIR, MODEL_DIR, load_model
    from prognosis.campaign import run_campaign, warm_up_workers
    from prognosis.catalogue import load_catalogue
    from prognosis.evaluator import (
        HELD_OUT_OPERATING_POINTS,
        TRACTION_OPERATING_POINTS,
        default_campaign,
        prime_start_states,
    )
    from prognosis.inference import diagnose, propagation_paths
    from prognosis.network import save_network

    say = progress or (lambda _msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    out = Path(out_dir)
    model_path = Path(model) if model is not None else MODEL_DIR / "emu_traction.toml"
    bg = load_model(model_path)
    fault_path = Path(faults) if faults is not None else DATA_DIR / "faults" / f"{bg.name}.toml"
    if not fault_path.is_file():
        raise CampaignError(f"{fault_path}: no fault catalogue for model '{bg.name}'; give "
                            "one with --faults")
    catalogue = load_catalogue(fault_path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CampaignError(f"{out}: cannot create the report folder ({err.strerror})") from None
    levels = SEVERITY_LEVELS
    traction = bg.name == "emu_traction"
    if scheduler is None and workers != 0:
        # the forkserver sets the model up on the other core while this one calibrates
        warm_up_workers([str(model_path.resolve())])
    if traction:
        say("start states of the operating points (reference start-ups from standstill)")
        prime_start_states(model_path, [*TRACTION_OPERATING_POINTS,
                                        *HELD_OUT_OPERATING_POINTS])
    say(f"model {bg.name!r}: preparing the training campaign (ARRs, compiled kernel, "
        "thresholds from nominal runs)")
    names = {f.name for f in catalogue.faults}
    doubles = [pair for pair in DOUBLE_FAULTS if set(pair) <= names]
    train_c, train_ev = default_campaign(model_path, catalogue, scenarios=train_scenarios,
                                         seed=seed, severities_per_fault=levels,
                                         nominal_share=NOMINAL_SHARE, double_faults=doubles)
    timings["prepare"] = time.perf_counter() - t0
    held = held_out_catalogue(catalogue, levels)
    ops = HELD_OUT_OPERATING_POINTS if traction else None
    test_c, test_ev = default_campaign(model_path, held, scenarios=test_scenarios,
                                       seed=seed + 1, severities_per_fault=levels - 1,
                                       operating_points=ops, nominal_share=NOMINAL_SHARE,
                                       double_faults=doubles,
                                       calibration=train_ev.calibration)
    runs = {}
    for name, (camp, ev) in {"train": (train_c, train_ev), "test": (test_c, test_ev)}.items():
        t = time.perf_counter()
        say(f"{name} campaign: {len(camp.scenarios)} scenarios")
        kwargs: dict[str, Any] = {"scheduler": scheduler} if scheduler else {"workers": workers}
        runs[name] = run_campaign(camp, ev, out / "campaigns" / name, progress=progress_bars,
                                  overwrite=True, evaluator=ev.record(), **kwargs)
        timings[f"campaign_{name}"] = time.perf_counter() - t
        if not runs[name].complete:
            raise CampaignError(f"{out / 'campaigns' / name}: {len(runs[name].missing)} "
                                "scenarios were not run")
    t = time.perf_counter()
    system = system_from_campaign(runs["train"], progress=progress)
    net_path = out / "network.bif"
    save_network(system.network, net_path)
    save_network(system.network, out / "network.xmlbif")
    timings["learn"] = time.perf_counter() - t
    t = time.perf_counter()
    example = example_pattern(system.network, runs["test"])
    diag = diagnose(system.network, example["evidence"])
    paths = propagation_paths(system.network, example["evidence"], top=5,
                              prefer_variables=True)
    # the report shows every component's commonest alarm pattern (the example among them)
    index, accuracy = report_from_directory(runs["train"], out, test=runs["test"],
                                            system=system, progress=progress)
    timings["report"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    job = MainJob(out, index, net_path, system, runs["test"], accuracy, example, diag,
                  paths, timings)
    tmp = out / ".summary.json.tmp"
    tmp.write_text(json.dumps(job.summary(), indent=2, default=str) + "\n", encoding="utf-8")
    tmp.replace(out / "summary.json")
    return job
