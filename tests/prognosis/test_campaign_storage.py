"""Tests of campaign directories on disk: the parts as one dataset, the first layout, the lock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from prognosis._campaign_store import CampaignLock
from prognosis.campaign import load_campaign_results, run_campaign
from prognosis.exceptions import CampaignError
from tests.prognosis._toy_evaluator import ToyEvaluator, toy_evaluate
from tests.prognosis.test_campaign import N_SCENARIOS, make_campaign

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def campaign():
    return make_campaign()


@pytest.fixture(scope="module")
def reference(campaign, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    return run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)


def sorted_frame(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.sort_values("scenario_id").reset_index(drop=True)


def test_parts_folder_reads_as_one_dataset(reference):
    """pandas and pyarrow open DIR/parts without a glob; the rows are load_campaign_results'."""
    parts = reference.out_dir / "parts"
    frame = sorted_frame(pd.read_parquet(parts))
    assert len(frame) == N_SCENARIOS and list(frame.columns) == list(reference.frame.columns)
    pd.testing.assert_frame_equal(
        frame.drop(columns="r1_alarm"), reference.frame.drop(columns="r1_alarm"), check_exact=True
    )
    assert frame["r1_alarm"].tolist() == reference.frame["r1_alarm"].tolist()
    table = ds.dataset(parts, format="parquet").to_table()
    assert table.num_rows == N_SCENARIOS and table.column_names == list(reference.frame.columns)
    try:
        import duckdb
    except ImportError:  # optional: checked where it is installed
        duckdb = None
    if duckdb is not None:
        rows = duckdb.sql(f"select count(*) from read_parquet('{parts}/*.parquet')").fetchone()
        assert rows == (N_SCENARIOS,)


def test_a_failed_chunk_part_has_the_schema_of_the_good_ones(campaign, tmp_path):
    """A chunk that raised holds only labels and status; stored, it carries every column."""
    out = tmp_path / "c"
    result = run_campaign(campaign, ToyEvaluator(raise_on=frozenset({0, 12})), out,
                          chunk_size=5, workers=0, progress=False)
    assert result.n_failed >= 10
    schemas = [pq.read_schema(p) for p in sorted((out / "parts").glob("part-*.parquet"))]
    assert all(s.equals(schemas[0]) for s in schemas)  # the first part failed, too
    assert schemas[0].names == list(result.frame.columns)
    assert str(schemas[0].field("r1_peak").type) == "double"
    assert str(schemas[0].field("r1_alarm").type) == "bool"
    # a dataset reader that takes the schema from the first part sees every column
    frame = sorted_frame(ds.dataset(out / "parts").to_table().to_pandas())
    assert frame["r1_peak"].iloc[:5].isna().all() and frame["r1_peak"].iloc[5:7].notna().all()


def test_a_directory_of_the_first_layout_reads_and_resumes_into_parts(
    campaign, reference, tmp_path
):
    """Parts beside campaign.json (the first layout): read as they are, moved on resume."""
    out = tmp_path / "old"
    run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    for part in (out / "parts").glob("part-*.parquet"):
        part.rename(out / part.name)
    (out / "parts").rmdir()
    (out / "part-00003.parquet").unlink()
    old = load_campaign_results(out)
    assert old.missing == tuple(range(15, 20))
    result = run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    assert not list(out.glob("part-*.parquet"))
    assert sorted(p.name for p in (out / "parts").iterdir()) == [
        f"part-{i:05d}.parquet" for i in (0, 1, 2, 4, 5, 6)
    ]
    pd.testing.assert_frame_equal(result.frame, reference.frame, check_exact=True)


def test_a_part_in_both_layouts_is_refused(campaign, tmp_path):
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    (out / "part-00000.parquet").write_bytes((out / "parts" / "part-00000.parquet").read_bytes())
    with pytest.raises(CampaignError, match=r"part-00000\.parquet: scenario_id 0 is also stored"):
        load_campaign_results(out)


RACER = textwrap.dedent("""
    import sys
    from pathlib import Path
    from prognosis._campaign_store import CampaignLock
    from prognosis.exceptions import CampaignError
    held = None
    for line in sys.stdin:
        command, _, arg = line.strip().partition(" ")
        if command == "try":
            try:
                held = CampaignLock(Path(arg)).__enter__()
                print("got", flush=True)
            except CampaignError as err:
                print("busy " + str(err), flush=True)
        elif command == "release":
            if held is not None:
                held.__exit__(None, None, None)
                held = None
            print("released", flush=True)
""")


def test_racing_runs_for_one_directory_exactly_one_proceeds(tmp_path):
    """Processes racing for a directory whose lock file a dead run left (its pid, or
    nothing): in every trial exactly one takes the lock, the others name it."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    racers = [
        subprocess.Popen([sys.executable, "-c", RACER], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env=env)
        for _ in range(4)
    ]
    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)
    try:
        for trial in range(40):
            out = tmp_path / f"t{trial}"
            out.mkdir()
            stale = json.dumps({"pid": dead, "host": os.uname().nodename}) if trial % 2 else ""
            (out / ".campaign.lock").write_text(stale)
            for r in racers:
                r.stdin.write(f"try {out}\n")
                r.stdin.flush()
            answers = [r.stdout.readline().strip() for r in racers]
            winners = [i for i, a in enumerate(answers) if a == "got"]
            assert len(winners) == 1, (trial, answers)
            winner = racers[winners[0]].pid
            for a in answers:
                if a != "got":
                    assert a.startswith(f"busy campaign {out} is being written by pid {winner} on ")
            for r in racers:
                r.stdin.write("release\n")
                r.stdin.flush()
            assert [r.stdout.readline().strip() for r in racers] == ["released"] * 4
            assert not (out / ".campaign.lock").exists()
    finally:
        for r in racers:
            r.stdin.close()
            r.wait(10)
            r.stdout.close()


def test_a_lock_released_while_another_run_opens_it_still_admits_one(tmp_path):
    """The holder removes the lock file on leaving; a run that opened the old file meanwhile
    must not proceed next to one that creates a new file."""
    out = tmp_path / "c"
    out.mkdir()
    first = CampaignLock(out).__enter__()
    fd = os.open(out / ".campaign.lock", os.O_RDWR)  # a racer that opened the file in time
    first.__exit__(None, None, None)
    with CampaignLock(out) as second:
        assert second.held
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the removed file: lockable, but...
        with pytest.raises(CampaignError, match=r"is being written by pid "):
            CampaignLock(out).__enter__()  # ...the file at the path is held
    os.close(fd)
