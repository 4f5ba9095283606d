"""run_campaign on a real dask.distributed cluster (LocalCluster on loopback, over TCP)."""

from __future__ import annotations

import pandas as pd
import pytest

from prognosis.campaign import load_campaign_results, run_campaign
from prognosis.exceptions import CampaignError
from tests.prognosis._toy_evaluator import ToyEvaluator, toy_evaluate
from tests.prognosis.test_campaign import N_SCENARIOS, make_campaign

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes; closed before the module's tests end, so no
    'unclosed' or 'still running' warnings escape (filterwarnings=error catches them)."""
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        yield c


@pytest.fixture(scope="module")
def campaign():
    return make_campaign()


def test_dask_run_is_identical_to_the_local_process_run(cluster, campaign, tmp_path):
    address = cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    local = run_campaign(
        campaign, toy_evaluate, tmp_path / "local", chunk_size=4, workers=2, progress=False
    )
    on_dask = run_campaign(
        campaign, toy_evaluate, tmp_path / "dask", chunk_size=3, scheduler=address, progress=False
    )
    assert on_dask.complete and len(on_dask.frame) == N_SCENARIOS
    pd.testing.assert_frame_equal(on_dask.frame, local.frame, check_exact=True)
    assert on_dask.n_failed == local.n_failed > 0


def test_dask_with_a_client_records_failures_and_resumes(cluster, campaign, tmp_path):
    reference = run_campaign(campaign, toy_evaluate, tmp_path / "ref", workers=0, progress=False)
    out = tmp_path / "dask"
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        first = run_campaign(
            campaign,
            ToyEvaluator(raise_on=frozenset({0})),
            out,
            chunk_size=5,
            scheduler=client,
            progress=False,
        )
        assert client.status == "running"  # a client passed in is left open
    assert (first.frame.loc[:4, "status"] == "failed").all()
    assert first.frame.loc[:4, "message"].str.startswith("RuntimeError: toy solver").all()
    # drop the failed chunk's part, resume on the cluster with a healthy evaluator
    (out / "parts" / "part-00000.parquet").unlink()
    assert load_campaign_results(out).missing == tuple(range(5))
    resumed = run_campaign(
        campaign,
        toy_evaluate,
        out,
        chunk_size=5,
        scheduler=cluster.scheduler_address,
        progress=False,
    )
    pd.testing.assert_frame_equal(resumed.frame, reference.frame, check_exact=True)


def test_unreachable_scheduler_is_a_campaign_error(campaign, tmp_path):
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(
            CampaignError, match=r"cannot connect to the Dask scheduler 'tcp://127\.0\.0\.1:9'"
        ):
            run_campaign(
                campaign, toy_evaluate, tmp_path, scheduler="tcp://127.0.0.1:9", progress=False
            )


def test_the_real_evaluator_on_dask_equals_the_in_process_run(cluster, tmp_path):
    """``prognosis campaign --scheduler ADDRESS`` with the compiled evaluator (DC motor,
    Isermann 2011, sec. 6.1) stores exactly the rows of an in-process run with the same seed:
    the evaluator is pickled to the workers, which compile (or load) the kernel there."""
    from prognosis.cli import main
    from tests.prognosis.test_cli_pipeline import FAULTS

    faults = tmp_path / "faults.toml"
    faults.write_text(FAULTS)
    common = ["campaign", "dc_motor", "--faults", str(faults), "--scenarios", "40",
              "--seed", "11", "--no-progress", "--format", "json"]
    assert main([*common, "--out", str(tmp_path / "local"), "--workers", "0"]) == 0
    assert main([*common, "--out", str(tmp_path / "dask"),
                 "--scheduler", cluster.scheduler_address]) == 0
    local = load_campaign_results(tmp_path / "local")
    on_dask = load_campaign_results(tmp_path / "dask")
    assert local.complete and on_dask.complete and local.n_ok == len(local.frame) > 0
    pd.testing.assert_frame_equal(on_dask.frame, local.frame, check_exact=True)
