"""Fleet alarm logs streamed in chunks: the same answers as the in-memory batch, bad logs
named by file, row and column, and the maintenance list ranked from the posteriors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from prognosis import engines
from prognosis.batch import diagnose_batch
from prognosis.exceptions import NetworkSpecificationError
from prognosis.fleet import alarm_log_layout, diagnose_log_file, iter_log_chunks


@pytest.fixture(scope="module")
def net(builders):
    return builders.diagnosis_shaped(6, 8, 2, seed=3)


def fleet_log(net, n: int, seed: int = 0) -> pd.DataFrame:
    """Sparse alarms: most rows all-zero, a few signatures, empty cells, late patterns."""
    rng = np.random.default_rng(seed)
    residuals = list(net.residuals)
    alarms = np.zeros((n, len(residuals)), dtype=float)
    hits = rng.random(n) < 0.1
    signatures = rng.random((5, len(residuals))) < 0.3
    alarms[hits] = signatures[rng.integers(5, size=int(hits.sum()))]
    alarms[rng.random((n, len(residuals))) < 0.01] = np.nan
    alarms[n - 3] = 1.0  # a pattern first seen in the last chunk
    alarms[n - 2, :2] = [1.0, np.nan]
    log = pd.DataFrame(alarms, columns=residuals)
    log.insert(0, "train", [f"T{i % 7}" for i in range(n)])
    log.insert(1, "drive_id", (np.arange(n) % 4).astype(np.int32))
    log.insert(2, "timestamp", pd.date_range("2026-01-01", periods=n, freq="min"))
    log.insert(3, "unit", (np.arange(n) % 3 == 0))  # a boolean id column
    return log


def as_written(log: pd.DataFrame, kind: str) -> pd.DataFrame:
    """Alarm columns as a real log stores them: nullable integers (Parquet) or CSV cells."""
    out = log.copy()
    if kind == "parquet":
        for c in out.columns[4:]:
            out[c] = out[c].astype("Int8")
    return out


@pytest.mark.parametrize("kind", ["parquet", "csv"])
@pytest.mark.parametrize("out_kind", ["parquet", "csv"])
def test_chunked_equals_in_memory(net, tmp_path, monkeypatch, kind, out_kind):
    log = fleet_log(net, 2000)
    path = tmp_path / f"log.{kind}"
    written = as_written(log, kind)
    if kind == "parquet":
        pq.write_table(pa.Table.from_pandas(written, preserve_index=False), path,
                       row_group_size=300)
    else:
        written.to_csv(path, index=False)
    reference = diagnose_batch(
        net, pd.read_parquet(path) if kind == "parquet" else pd.read_csv(path),
        id_columns=("train", "drive_id", "timestamp", "unit"),
    )
    calls = []
    original = engines.marginals
    monkeypatch.setattr(engines, "marginals", lambda *a, **k: calls.append(1) or original(*a, **k))
    out = tmp_path / f"post.{out_kind}"
    result = diagnose_log_file(net, path, out, chunk_rows=128)
    assert result.chunks >= 16 and result.rows == len(log)
    distinct = len(log.iloc[:, 4:].fillna(-1).drop_duplicates())
    assert result.patterns == distinct == len(calls)
    got = pd.read_parquet(out) if out_kind == "parquet" else pd.read_csv(out)
    expected = reference
    if out_kind == "csv":  # the in-memory table as the CLI wrote it before, read back
        reference.to_csv(tmp_path / "ref.csv", index=False)
        expected = pd.read_csv(tmp_path / "ref.csv")
    pd.testing.assert_frame_equal(got, expected, check_exact=False, rtol=0, atol=1e-12)
    assert list(got.columns) == ["train", "drive_id", "timestamp", "unit", *net.components]


def test_chunk_boundaries_do_not_change_the_codes(net, tmp_path):
    log = fleet_log(net, 500, seed=4)
    path = tmp_path / "log.csv"
    log.to_csv(path, index=False)
    layout = alarm_log_layout(net, path)
    whole = np.concatenate([c.codes for c in iter_log_chunks(net, layout, chunk_rows=10_000)])
    split = np.concatenate([c.codes for c in iter_log_chunks(net, layout, chunk_rows=7)])
    np.testing.assert_array_equal(whole, split)
    expected = log[list(layout.nodes)].fillna(-1).to_numpy().astype(np.int8)
    np.testing.assert_array_equal(whole, expected)


def test_named_id_columns_and_residuals_output(net, tmp_path):
    r0, r1 = net.residuals[:2]
    log = pd.DataFrame({"fleet_no": ["A", "B", "C"], "when": [0.0, 1.0, 2.0],
                        r0: [0.1, 3.0, np.nan], f"{r0}_alarm": [0, 1, None],
                        f"{r0}_invalid": [False, False, True], r1: [0, 0, 1]})
    path = tmp_path / "log.parquet"
    log.to_parquet(path, index=False)
    layout = alarm_log_layout(net, path, id_columns=["fleet_no", "when"])
    assert layout.id_columns == ("fleet_no", "when")
    assert layout.nodes == (r0, r1) and layout.sources == (f"{r0}_alarm", r1)
    result = diagnose_log_file(net, path, tmp_path / "p.parquet",
                               id_columns=["fleet_no", "when"])
    got = pd.read_parquet(tmp_path / "p.parquet")
    ref = diagnose_batch(net, pd.DataFrame({"fleet_no": ["A", "B", "C"], "when": [0.0, 1.0, 2.0],
                                            r0: [0, 1, None], r1: [0, 0, 1]}),
                         id_columns=("fleet_no", "when"))
    pd.testing.assert_frame_equal(got, ref, check_exact=False, rtol=0, atol=1e-12)
    assert result.id_columns == ("fleet_no", "when")


def test_empty_log_writes_the_header(net, tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("train,timestamp," + ",".join(net.residuals) + "\n")
    diagnose_log_file(net, path, tmp_path / "p.csv")
    assert (tmp_path / "p.csv").read_text().strip() == ",".join(
        ["train", "timestamp", *net.components])


@pytest.mark.parametrize("text, kind, message", [
    ("train,R_x\nT1,0\n", "csv", r"column 'R_x': not a node of the network; expected"),
    ("train,{r}\nT1,0\nT1,1\nT1,2\n", "csv", r"row 2, column '{r}': unknown state 2; expected"),
    ("train,{r}\nT1,0\nT1,0.5\n", "csv", r"row 1, column '{r}': unknown state 0.5; expected"),
    ("train,{r}\nT1,yes\n", "csv", r"row 0, column '{r}': unknown state 'yes'; expected"),
    ("\xff\xfe\x00garbage", "parquet", r"is not a readable Parquet file"),
    ("train,{r}\nT1,0\n", "txt", r"unknown format '\.txt'; expected a \.csv or \.parquet"),
])
def test_bad_logs_give_one_line_errors(net, tmp_path, text, kind, message):
    r = net.residuals[0]
    path = tmp_path / f"log.{kind}"
    path.write_text(text.format(r=r), encoding="latin-1")
    with pytest.raises(NetworkSpecificationError, match=message.format(r=r)) as info:
        diagnose_log_file(net, path, tmp_path / "p.parquet", chunk_rows=1)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    assert not (tmp_path / "p.parquet").exists()


def test_missing_log_and_bad_id_column(net, tmp_path):
    with pytest.raises(NetworkSpecificationError, match=r"^alarm log file '.*none\.parquet' "
                                                        r"does not exist$"):
        diagnose_log_file(net, tmp_path / "none.parquet", tmp_path / "p.parquet")
    path = tmp_path / "log.csv"
    path.write_text(f"train,{net.residuals[0]}\nT1,0\n")
    with pytest.raises(NetworkSpecificationError, match=r"id column 'car' is not a column"):
        diagnose_log_file(net, path, tmp_path / "p.parquet", id_columns=["car"])
    with pytest.raises(NetworkSpecificationError, match=r"expected a file ending in \.csv"):
        diagnose_log_file(net, path, tmp_path / "p.json")


def test_progress_bar_on_request(net, tmp_path, capsys):
    path = tmp_path / "log.csv"
    fleet_log(net, 50).to_csv(path, index=False)
    diagnose_log_file(net, path, tmp_path / "p.csv", progress=True)
    assert "query --log" in capsys.readouterr().err
    diagnose_log_file(net, path, tmp_path / "p.csv")
    assert capsys.readouterr().err == ""


def test_csv_id_column_changing_type_is_named(net, tmp_path):
    r = net.residuals[0]
    path = tmp_path / "log.csv"
    path.write_text(f"train,{r}\n" + "".join(f"{i},0\n" for i in range(10)) + "T9,0\n")
    with pytest.raises(NetworkSpecificationError, match=r"log\.csv', id column 'train': values "
                                                        r"of type \w*string after the first chunk"):
        diagnose_log_file(net, path, tmp_path / "p.parquet", chunk_rows=4)
    # a text id column that looks numeric in a later chunk is kept as text
    path.write_text(f"train,{r}\n" + "".join(f"T{i},0\n" for i in range(10)) + "11,0\n")
    diagnose_log_file(net, path, tmp_path / "p.parquet", chunk_rows=4)
    assert pd.read_parquet(tmp_path / "p.parquet")["train"].tolist()[-1] == "11"


def test_failed_run_leaves_the_output_untouched(net, tmp_path):
    r = net.residuals[0]
    path = tmp_path / "log.csv"
    path.write_text(f"train,{r}\n" + "T1,0\n" * 50 + "T1,7\n")
    out = tmp_path / "p.csv"
    out.write_text("previous\n")
    with pytest.raises(NetworkSpecificationError, match=r"row 50, column"):
        diagnose_log_file(net, path, out, chunk_rows=8)
    assert out.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "p.csv"]


# ---------------------------------------------------------------- command line


@pytest.fixture(scope="module")
def net_file(net, tmp_path_factory):
    from prognosis.network import load_network, save_network

    path = save_network(net, tmp_path_factory.mktemp("net") / "net.bif")
    return path, load_network(path, infer_layers=True)


def run(capsys, *argv):
    from prognosis.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_query_log_out_streams_the_log(capsys, net_file, tmp_path):
    path, loaded = net_file
    log = fleet_log(loaded, 700, seed=2).rename(columns={"train": "fleet_no"})
    written = as_written(log, "parquet")
    log_file = tmp_path / "fleet.parquet"
    pq.write_table(pa.Table.from_pandas(written, preserve_index=False), log_file,
                   row_group_size=100)
    out = tmp_path / "deep" / "post.parquet"
    code, text, err = run(capsys, "query", path, "--log", log_file, "--out", out,
                          "--id-columns", "fleet_no,drive_id,timestamp,unit")
    assert code == 0, err
    assert text.startswith("700 rows of posteriors written to")
    assert err == ""  # stderr is not a terminal: no progress bar
    got = pd.read_parquet(out)
    ref = diagnose_batch(loaded, pd.read_parquet(log_file),
                         id_columns=("fleet_no", "drive_id", "timestamp", "unit"))
    pd.testing.assert_frame_equal(got, ref, check_exact=False, rtol=0, atol=1e-12)
    # without --id-columns the unknown id column is named in a one-line error
    code, _, err = run(capsys, "query", path, "--log", log_file, "--out", out)
    assert code == 2 and "'fleet_no'" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("argv", "needle"), [
    (["--log", "{dir}/bad.csv", "--out", "{dir}/p.parquet"], "row 1, column '{r}'"),
    (["--log", "{dir}/bad.csv", "--out", "{dir}/p.txt"], "--out"),
    (["--log", "{dir}/none.parquet", "--out", "{dir}/p.parquet"], "none.parquet"),
    (["--log", "{dir}/bad.csv", "--out", "{dir}/p.csv", "--id-columns", "car"], "'car'"),
    (["--log", "{dir}/bad.csv", "--id-columns", "car"], "'car'"),
    (["--log", "{dir}/bad.csv", "--out", "{dir}/p.csv", "--id-columns", "a,,b"], "--id-columns"),
])
def test_cli_bad_logs_exit_2_with_one_line(capsys, net_file, tmp_path, argv, needle):
    path, loaded = net_file
    r = loaded.residuals[0]
    (tmp_path / "bad.csv").write_text(f"train,{r}\nT1,0\nT1,3\n")
    argv = [a.format(dir=tmp_path) for a in argv]
    code, _, err = run(capsys, "query", path, *argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert needle.format(r=r) in err


# ---------------------------------------------------------------- maintenance list


def hand_made_posteriors() -> pd.DataFrame:
    """Two trains, two drives; by hand: T2/d1 stator peaks highest (0.9) once; T1/d0 rotor
    and T1/d1 stator both peak at 0.8, the rotor in more windows; T1/d0 stator equals T2/d0
    bearing at 0.6 with one window above, T2/d0 bearing later at 0.55 (latest) vs 0.1."""
    rows = [
        # train, drive, timestamp, stator, rotor, bearing
        ("T1", 0, 0, 0.6, 0.8, 0.0),
        ("T1", 0, 1, 0.1, 0.8, 0.0),
        ("T1", 0, 2, 0.1, 0.7, 0.0),
        ("T1", 1, 0, 0.8, 0.1, 0.0),
        ("T1", 1, 1, 0.2, 0.1, 0.0),
        ("T2", 0, 0, 0.0, 0.0, 0.6),
        ("T2", 0, 1, 0.0, 0.0, 0.55),
        ("T2", 1, 1, 0.9, 0.0, 0.0),
        ("T2", 1, 0, 0.3, 0.0, 0.0),  # out of time order: the latest window is t=1
    ]
    return pd.DataFrame(rows, columns=["train", "drive", "timestamp", "stator", "rotor",
                                       "bearing"])


def test_maintenance_list_ranks_a_hand_made_case(tmp_path):
    from prognosis.fleet_report import maintenance_list

    post = hand_made_posteriors()
    table = maintenance_list(post)
    order = [tuple(r) for r in table[["train", "drive", "component"]].to_numpy().tolist()]
    assert order == [
        ("T2", 1, "stator"),  # 0.9
        ("T1", 0, "rotor"),  # 0.8 in three windows
        ("T1", 1, "stator"),  # 0.8 in one
        ("T2", 0, "bearing"),  # 0.6 in two windows
        ("T1", 0, "stator"),  # 0.6 in one
        ("T1", 1, "rotor"),  # 0.1
        # never above zero: by train, drive, component
        ("T1", 0, "bearing"), ("T1", 1, "bearing"), ("T2", 0, "rotor"), ("T2", 0, "stator"),
        ("T2", 1, "bearing"), ("T2", 1, "rotor"),
    ]
    first = table.iloc[0]
    assert first["probability"] == 0.9 and first["latest_probability"] == 0.9
    assert first["time_of_max"] == 1 and first["row"] == 7 and first["windows"] == 2
    rotor = table.iloc[1]
    assert rotor["windows_above"] == 3 and rotor["latest_probability"] == 0.7
    assert rotor["time_of_max"] == 0 and rotor["latest_time"] == 2
    # equal maxima (0.6): the bearing is still above the threshold in its latest window
    fourth, fifth = table.iloc[3], table.iloc[4]
    assert (fourth["train"], fourth["component"]) == ("T2", "bearing")
    assert (fifth["train"], fifth["drive"], fifth["component"]) == ("T1", 0, "stator")
    assert fourth["windows_above"] == 2 and fifth["windows_above"] == 1
    assert list(table["rank"]) == list(range(1, 13)) and len(table) == 12
    assert table["probability"].is_monotonic_decreasing
    # read in chunks of two rows, from Parquet and from CSV: the same list
    post.to_parquet(tmp_path / "p.parquet", index=False)
    post.to_csv(tmp_path / "p.csv", index=False)
    for source in (tmp_path / "p.parquet", tmp_path / "p.csv"):
        pd.testing.assert_frame_equal(maintenance_list(source, chunk_rows=2), table,
                                      check_dtype=False)
    # a higher threshold counts fewer windows
    assert maintenance_list(post, threshold=0.75).iloc[1]["windows_above"] == 2


def test_maintenance_list_paths_follow_the_pattern_of_the_maximum(net, tmp_path):
    from prognosis.fleet_report import maintenance_list
    from prognosis.paths import propagation_paths

    log = fleet_log(net, 300, seed=5)
    log_file = tmp_path / "log.csv"
    log.to_csv(log_file, index=False)
    diagnose_log_file(net, log_file, tmp_path / "post.parquet")
    table = maintenance_list(tmp_path / "post.parquet", network=net, log=log_file,
                             paths_for=5, chunk_rows=64)
    assert table["path"].head(5).str.len().gt(0).any()
    assert (table["path"].iloc[5:] == "").all()
    for entry in table.head(5).itertuples():
        row = log.iloc[int(entry.row)]
        hard = {r: str(int(row[r])) for r in net.residuals if not pd.isna(row[r])}
        ranked = propagation_paths(net, hard, top=None, prefer_variables=True)
        mine = ranked[ranked["component"] == entry.component]
        assert entry.path == (mine["path"].iloc[0] if len(mine) else "")
        assert entry.train == row["train"]
    # a log that does not match the table row for row is refused
    shuffled = log.iloc[::-1]
    shuffled.to_csv(tmp_path / "other.csv", index=False)
    with pytest.raises(NetworkSpecificationError, match=r"row \d+, column 'train'"):
        maintenance_list(tmp_path / "post.parquet", network=net, log=tmp_path / "other.csv")


def test_cli_report_fleet_end_to_end(capsys, net_file, tmp_path):
    from html.parser import HTMLParser

    path, loaded = net_file
    log = fleet_log(loaded, 400, seed=6)
    log_file = tmp_path / "fleet.parquet"
    as_written(log, "parquet").to_parquet(log_file, index=False)
    post = tmp_path / "post.parquet"
    assert run(capsys, "query", path, "--log", log_file, "--out", post)[0] == 0
    out = tmp_path / "report"
    code, text, err = run(capsys, "report", "--fleet", post, "--out", out, "--network", path,
                          "--log", log_file)
    assert code == 0, err
    assert "maintenance list" in text
    table = pd.read_csv(out / "maintenance.csv")
    assert list(table.columns[:4]) == ["rank", "train", "drive_id", "unit"]
    assert "path" in table.columns and table["probability"].is_monotonic_decreasing

    class Cells(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack, self.rows, self.header = [], [], []

        def handle_starttag(self, tag, attrs):
            if tag in ("meta", "link", "br", "hr", "img", "input"):
                return  # void elements have no end tag
            self.stack.append(tag)
            if tag == "tr":
                self.rows.append([])

        def handle_endtag(self, tag):
            assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
            self.stack.pop()

        def handle_data(self, data):
            if self.stack and self.stack[-1] in ("td", "th"):
                self.rows[-1].append(data)

    page = Cells()
    page.feed((out / "index.html").read_text())
    page.close()
    assert page.stack == []
    assert page.rows[0] == list(table.columns)
    assert len(page.rows) - 1 == min(len(table), 200)
    assert page.rows[1][1] == str(table.iloc[0]["train"])


@pytest.mark.parametrize(("argv", "needle"), [
    (["report", "--out", "{dir}/r"], "--fleet"),
    (["report", "--fleet", "{dir}/none.parquet", "--out", "{dir}/r"], "none.parquet"),
    (["report", "--fleet", "{dir}/post.csv", "--out", "{dir}/r", "--threshold", "2"], "[0, 1]"),
    (["report", "--fleet", "{dir}/post.csv", "--out", "{dir}/r", "--log", "{dir}/post.csv"],
     "--network"),
    (["report", "--fleet", "{dir}/post.csv", "--out", "{dir}/r", "--id-columns", "car"],
     "'car'"),
])
def test_cli_report_fleet_bad_input_exits_2(capsys, tmp_path, argv, needle):
    hand_made_posteriors().to_csv(tmp_path / "post.csv", index=False)
    code, _, err = run(capsys, *[a.format(dir=tmp_path) for a in argv])
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and needle in err
