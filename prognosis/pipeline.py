"""The main job (``prognosis run``): campaigns, network, accuracy and report of one model.

:func:`run_main_job` runs a training and a held-out campaign as the model's campaign
specification (:mod:`prognosis.campaign_spec`, ``data/campaigns/<model>.toml``, found by
the model file's stem; the generic one for a model without a file) describes them, learns
the network (:func:`prognosis.diagnosis_system.system_from_campaign`), scores it and
writes the report folder.  :func:`held_out_catalogue` gives the held-out severities and
:func:`example_pattern` the summary's example alarm pattern.  The diagnosis-system
functions are re-exported from :mod:`prognosis.diagnosis_system`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prognosis import DEFAULT_MODEL
from prognosis.campaign import CampaignResult
from prognosis.campaign_spec import CampaignSpec
from prognosis.catalogue import FaultCatalogue, catalogue_from_dict, catalogue_to_dict
from prognosis.diagnosis_system import (
    DEFAULT_HORIZON_HOURS,
    DiagnosisSystem,
    failure_rates,
    model_of_campaign,
    report_from_directory,
    system_from_campaign,
)
from prognosis.exceptions import CampaignError
from prognosis.network import PrognosisNetwork

__all__ = [
    "DEFAULT_MODEL",
    "DEFAULT_HORIZON_HOURS",
    "DiagnosisSystem",
    "failure_rates",
    "held_out_catalogue",
    "model_of_campaign",
    "system_from_campaign",
    "report_from_directory",
    "MainJob",
    "example_pattern",
    "resolve_spec",
    "run_main_job",
]

logger = logging.getLogger(__name__)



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
                    component: str | None = None, prefer: Sequence[str] = ()
                    ) -> dict[str, Any]:
    """The most frequent non-empty alarm pattern of one component's faults.

    Parameters
    ----------
    network : PrognosisNetwork
        The network (its residual nodes name the ``R:alarm`` columns).
    results : CampaignResult or pandas.DataFrame
        Campaign results.
    component : str, optional
        Whose single-fault scenarios to look at (default: the first component of
        ``prefer`` that the network has and whose faults raised an alarm, else any faulty
        scenario).
    prefer : sequence of str
        Preferred components (the campaign specification's
        ``report.example_components``).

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
    choices = [component] if component else [c for c in prefer if c in network.components]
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


def resolve_spec(model_path: str | os.PathLike[str],
                 spec: str | os.PathLike[str] | CampaignSpec | None = None) -> CampaignSpec:
    """The campaign specification of a run: given, read from a file, or the model's own.

    Parameters
    ----------
    model_path : str or path-like
        The model file (its stem names the shipped specification).
    spec : path-like or CampaignSpec, optional
        A specification or its file; default
        :func:`prognosis.campaign_spec.spec_for_model`.

    Returns
    -------
    CampaignSpec
        The specification (not yet checked against the model).

    Raises
    ------
    CampaignError
        On a malformed specification file.

    Examples
    --------
    >>> resolve_spec("elsewhere/my_model.toml").source
    '<generic>'
    """
    from prognosis.campaign_spec import load_campaign_spec, spec_for_model

    if isinstance(spec, CampaignSpec):
        return spec
    if spec is not None:
        return load_campaign_spec(spec)
    return spec_for_model(model_path)


def run_main_job(
    out_dir: str | os.PathLike[str] = "prognosis-report",
    model: str | os.PathLike[str] | None = None,
    faults: str | os.PathLike[str] | None = None,
    *,
    spec: str | os.PathLike[str] | CampaignSpec | None = None,
    train_scenarios: int | None = None,
    test_scenarios: int | None = None,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
    progress_bars: bool = True,
) -> MainJob:
    """The whole job: campaigns, network, accuracy, report (``prognosis run``).

    Runs a training campaign and a held-out campaign (the specification's held-out
    variant: another seed, by default severities halfway between the trained ones, its
    operating points, the training thresholds) into ``out_dir/campaigns/``, learns the
    network (``out_dir/network.bif`` and ``.xmlbif``), scores it on the held-out campaign
    and writes the report folder; then diagnoses an example alarm pattern.  Campaign
    directories are reused when they hold the same campaign (a killed run resumes) and
    replaced when the campaign changed.

    Parameters
    ----------
    out_dir : path-like
        Report folder (default ``./prognosis-report``).
    model : path-like, optional
        Model file (default: the shipped :data:`DEFAULT_MODEL`).
    faults : path-like, optional
        Fault catalogue (default: the specification's ``faults``, else
        ``data/faults/<model file stem>.toml``).
    spec : path-like or CampaignSpec, optional
        Campaign specification (default: ``data/campaigns/<model file stem>.toml``, else
        the generic one; :func:`resolve_spec`).
    train_scenarios, test_scenarios : int, optional
        Approximate campaign sizes (default: the specification's ``scenarios`` and its
        held-out ``scenario_share`` of them, at least 10).
    seed : int
        Seed of the training campaign (the held-out one adds the specification's
        held-out seed offset).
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
        On a missing catalogue, a bad model or a specification that does not fit them.
    """
    import json
    import time

    from bg_core.fileio import atomic_write_text
    from bg_core.io import DATA_DIR, MODEL_DIR, load_model
    from prognosis.campaign import run_campaign, warm_up_workers
    from prognosis.campaign_spec import check_spec
    from prognosis.catalogue import load_catalogue
    from prognosis.evaluator import default_campaign, prime_start_states
    from prognosis.inference import diagnose, propagation_paths
    from prognosis.network import save_network

    say = progress or (lambda _msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    out = Path(out_dir)
    model_path = Path(model) if model is not None else MODEL_DIR / f"{DEFAULT_MODEL}.toml"
    bg = load_model(model_path)
    spec = resolve_spec(model_path, spec)
    fault_path = Path(faults) if faults is not None else (
        spec.faults or DATA_DIR / "faults" / f"{model_path.stem}.toml")
    if not fault_path.is_file():
        raise CampaignError(f"{fault_path}: no fault catalogue for model '{bg.name}'; give "
                            "one with --faults")
    catalogue = load_catalogue(fault_path)
    check_spec(spec, bg, model_path, catalogue, fault_path)
    n_train = spec.scenarios if train_scenarios is None else train_scenarios
    n_test = (max(10, int(spec.held_out.scenario_share * n_train)) if test_scenarios is None
              else test_scenarios)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CampaignError(f"{out}: cannot create the report folder ({err.strerror})") from None
    levels = spec.severity_levels
    if scheduler is None and workers != 0:
        # the forkserver sets the model up on the other core while this one calibrates
        warm_up_workers([str(model_path.resolve())])
    if spec.needs_start_states:
        say("start states of the operating points (reference start-ups from standstill)")
        prime_start_states(model_path, [*spec.operating_points,
                                        *spec.held_out.operating_points], spec=spec)
    say(f"model {bg.name!r}: preparing the training campaign (ARRs, compiled kernel, "
        "thresholds from nominal runs)")
    doubles = list(spec.double_faults)
    train_c, train_ev = default_campaign(model_path, catalogue, scenarios=n_train,
                                         seed=seed, severities_per_fault=levels,
                                         nominal_share=spec.nominal_share,
                                         double_faults=doubles, spec=spec)
    timings["prepare"] = time.perf_counter() - t0
    if spec.held_out.severities == "midpoints":
        held, held_levels = held_out_catalogue(catalogue, levels), max(1, levels - 1)
    else:
        held, held_levels = catalogue, levels
    test_c, test_ev = default_campaign(model_path, held, scenarios=n_test,
                                       seed=seed + spec.held_out.seed_offset,
                                       severities_per_fault=held_levels,
                                       operating_points=spec.held_out.operating_points,
                                       nominal_share=spec.nominal_share,
                                       double_faults=doubles,
                                       calibration=train_ev.calibration, spec=spec)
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
    example = example_pattern(system.network, runs["test"],
                              prefer=spec.report.example_components)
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
    atomic_write_text(out / "summary.json", json.dumps(job.summary(), indent=2, default=str)
                      + "\n")
    return job
