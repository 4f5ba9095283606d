"""A learned diagnosis system from a campaign directory, and its report folder.

- :func:`system_from_campaign`: read a campaign directory, rebuild the model, its ARRs,
  fault signature matrix and propagation DAG, and learn (or load) the Bayesian network;
- :func:`report_from_directory`: the same, plus the accuracy on a held-out campaign when
  one is given, written as a report folder (:func:`prognosis.report.write_report`).

The campaign directory records everything needed: the spec (parameters, sensors,
catalogue, seed) and the evaluator's description (model file, sensors, settings,
thresholds), so nothing is recomputed from defaults that may have changed.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

# The stored campaign spec is frozen (tuples, read-only mappings); its catalogue is
# thawed to plain data here, the one place that needs it.
from prognosis.campaign import CampaignResult, load_campaign_results, thaw
from prognosis.catalogue import FaultCatalogue, catalogue_from_dict
from prognosis.exceptions import CampaignError
from prognosis.network import PrognosisNetwork

__all__ = [
    "DEFAULT_HORIZON_HOURS",
    "DiagnosisSystem",
    "failure_rates",
    "model_of_campaign",
    "system_from_campaign",
    "report_from_directory",
]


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
    from bg_core.io import load_model
    from bg_core.resources import MODEL_DIR, shipped_models

    record = dict(result.evaluator)
    model = record.get("model_path") or record.get("model")
    if not model:
        raise CampaignError(f"{result.out_dir}/campaign.json: the evaluator record names no "
                            "model; expected a campaign written by prognosis campaign")
    path = Path(str(model))
    if not path.is_file() and str(model) in shipped_models():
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
    catalogue = catalogue_from_dict(thaw(result.spec["catalogue"]),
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
