"""Tests of the report folder (prognosis.report.write_report) on the DC motor."""

from __future__ import annotations

import html.parser
import shutil
from pathlib import Path

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from bg_core.arr import derive_arrs
from bg_core.examples import load_example
from bg_core.fsm import fault_signature_matrix
from prognosis.exceptions import PrognosisError
from prognosis.inference import diagnose, propagation_paths
from prognosis.learning import learn_network
from prognosis.report import (
    ReportError,
    default_examples,
    detection_table,
    write_report,
)
from prognosis.report_data import results_frame as _results_frame

COMPONENTS = ("armature", "bearing", "magnet", "rotor")
RESIDUALS = ("ARR_j_a", "ARR_j_m")
#: Hand-made layered DAG: the magnet acts on the torque, which ARR_j_m sees.
EDGES = (
    ("armature", "ARR_j_a"),
    ("magnet", "ARR_j_a"),
    ("magnet", "T_m"),
    ("T_m", "ARR_j_m"),
    ("rotor", "ARR_j_m"),
    ("bearing", "ARR_j_m"),
)
#: Which residuals each component's faults make alarm (the dc_motor FSM).
SIGNATURE = {"armature": (1, 0), "magnet": (1, 1), "rotor": (0, 1), "bearing": (0, 1)}


def _dag() -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(COMPONENTS, layer="component")
    g.add_node("T_m", layer="variable")
    g.add_nodes_from(RESIDUALS, layer="residual")
    g.add_edges_from(EDGES)
    return g


def _results(seed: int = 0) -> pd.DataFrame:
    """Synthetic campaign results with the contract columns."""
    rng = np.random.default_rng(seed)
    rows = []
    for component in (None, *COMPONENTS):
        for k in range(12):
            row = {
                "scenario_id": len(rows),
                "fault": None if component is None else f"{component}_{'ab'[k % 2]}",
                "component": component,
                "partner_component": None,
                "status": "diverged" if len(rows) == 5 else "ok",
                "message": "solver: step size underflow" if len(rows) == 5 else "",
            }
            for j, r in enumerate(RESIDUALS):
                on = component is not None and SIGNATURE[component][j]
                # 2 scenarios in 12 are missed, 1 nominal in 12 false-alarms
                alarm = bool(on and k % 6 != 0) or (not on and k == 11)
                peak = float(np.exp(rng.normal(1.0 if alarm else -1.5, 0.4)))
                peak = max(peak, 1.01) if alarm else min(peak, 0.99)
                row[f"{r}:alarm"] = alarm
                row[f"{r}:peak"] = peak
                row[f"{r}:rms"] = peak / 2
                row[f"{r}:time_to_alarm"] = 0.2 if alarm else np.nan
            dev = 1.0 if component == "magnet" else 0.0
            row["T_m:dev"] = dev
            row["T_m:state"] = "high" if dev else "normal"
            rows.append(row)
    return pd.DataFrame(rows)


def _training(results: pd.DataFrame) -> pd.DataFrame:
    ok = results[results["status"] == "ok"]
    table = {c: np.where(ok["component"] == c, "faulty", "ok") for c in COMPONENTS}
    table["T_m"] = ok["T_m:state"].to_numpy()
    for r in RESIDUALS:
        table[r] = np.where(ok[f"{r}:alarm"], "1", "0")
    return pd.DataFrame(table)


@pytest.fixture(scope="module")
def setup() -> dict:
    bg = load_example("dc_motor")
    arrs = derive_arrs(bg)
    fsm = fault_signature_matrix(arrs)
    dag = _dag()
    results = _results()
    net = learn_network(
        dag,
        _training(results),
        failure_rates={"armature": 4.0, "bearing": 10.0, "magnet": 1.0, "rotor": 2.0},
        horizon_hours=8760.0,
        residual_model="hybrid",
    )
    return {"bg": bg, "arrs": arrs, "fsm": fsm, "dag": dag, "network": net,
            "results": results}


@pytest.fixture(scope="module")
def report(setup, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "r"
    messages: list[str] = []
    index = write_report(out, **setup, progress=messages.append, title="DC motor study")
    assert messages and all(isinstance(m, str) for m in messages)
    return index


class _Page(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []
        self.ids: list[str] = []
        self.stack: list[str] = []
        self.tables = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        if tag == "a" and "href" in a:
            self.links.append(a["href"])
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "table":
            self.tables += 1


def _parse(index: Path) -> _Page:
    page = _Page()
    page.feed(index.read_text(encoding="utf-8"))
    page.close()
    return page


def test_folder_layout(report):
    out = report.parent
    assert report.name == "index.html"
    assert (out / "README.md").is_file()
    figures = {p.name for p in (out / "figures").glob("*.png")}
    tables = {p.name for p in (out / "tables").glob("*.csv")}
    for name in ("bond_graph.png", "fsm_components.png", "fsm_parameters.png",
                 "propagation_dag.png", "network.png", "priors.png", "detection.png",
                 "residual_peaks.png", "alarm_rates.png", "example_01_posterior.png"):
        assert name in figures
    for name in ("arrs.csv", "fsm_components.csv", "fsm_parameters.csv", "dag_edges.csv",
                 "network_cpds.csv", "priors.csv", "detection.csv", "alarm_rates.csv",
                 "failed_scenarios.csv", "example_01_posterior.csv", "example_01_paths.csv"):
        assert name in tables
    # every PNG is a real image
    for p in (out / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # nothing staged is left behind
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_html_parses_and_every_image_exists(report):
    page = _parse(report)
    assert page.images, "no images in the page"
    for src in page.images:
        assert not src.startswith(("/", "http")), src
        assert (report.parent / src).is_file(), src
    for href in page.links:
        if href.startswith("#"):
            assert href[1:] in page.ids, href
        else:
            assert (report.parent / href).is_file(), href
    text = report.read_text(encoding="utf-8")
    assert "<style>" in text and "DC motor study" in text
    assert "<script" not in text and "<link" not in text  # self-contained


def test_markdown_has_the_same_figures(report):
    md = (report.parent / "README.md").read_text(encoding="utf-8")
    page = _parse(report)
    for src in page.images:
        assert f"]({src})" in md
    assert md.startswith("# DC motor study")


def test_tables_match_inputs(report, setup):
    tables = report.parent / "tables"
    arrs = pd.read_csv(tables / "arrs.csv")
    assert list(arrs["name"]) == [a.name for a in setup["arrs"]]
    assert list(arrs["expression"]) == [f"{a.text()} = 0" for a in setup["arrs"]]

    fsm = pd.read_csv(tables / "fsm_parameters.csv")
    expected = setup["fsm"].to_frame()
    assert list(fsm["fault"]) == list(expected.index)
    for r in setup["fsm"].residuals:
        assert list(fsm[r]) == list(expected[r])

    edges = pd.read_csv(tables / "dag_edges.csv")
    assert set(zip(edges["source"], edges["target"], strict=True)) == set(EDGES)

    priors = pd.read_csv(tables / "priors.csv")
    net = setup["network"]
    for c, p in zip(priors["component"], priors["p_faulty"], strict=True):
        assert p == pytest.approx(net.cpd(c).column()["faulty"], rel=1e-12)

    failed = pd.read_csv(tables / "failed_scenarios.csv")
    assert list(failed["scenario_id"]) == [5]


def test_example_tables_equal_inference(report, setup):
    net = setup["network"]
    tables = report.parent / "tables"
    examples = default_examples(net, setup["results"])
    assert examples, "the synthetic campaign has alarm patterns"
    for i, (_, pattern) in enumerate(examples, start=1):
        posterior = pd.read_csv(tables / f"example_{i:02d}_posterior.csv", dtype={"state": str})
        expected = diagnose(net, pattern).posterior
        pd.testing.assert_frame_equal(posterior, expected, check_dtype=False, rtol=1e-12)
        paths = pd.read_csv(tables / f"example_{i:02d}_paths.csv")
        want = propagation_paths(net, pattern, top=5, prefer_variables=True)
        assert list(paths["path"]) == list(want["path"])
        np.testing.assert_allclose(paths["probability"], want["probability"], rtol=1e-12)


def test_default_examples_are_each_components_commonest_pattern(setup):
    examples = default_examples(setup["network"], setup["results"])
    patterns = [tuple(p[r] for r in RESIDUALS) for _, p in examples]
    # armature -> (1, 0); magnet -> (1, 1); rotor and bearing share (0, 1)
    assert patterns == [(1, 0), (0, 1), (1, 1)]
    assert examples[1][0].startswith("bearing, rotor faults")


def test_detection_table_is_single_fault_query(setup):
    net = setup["network"]
    table = detection_table(net)
    assert list(table["component"]) == ["none faulty", *net.components]
    row = table.set_index("component").loc["magnet"]
    evidence = {c: "faulty" if c == "magnet" else "ok" for c in net.components}
    d = diagnose(net, evidence, targets=list(net.residuals), explanation="none")
    for r in net.residuals:
        assert row[r] == pytest.approx(d.probability(r, "1"), rel=1e-12)
    # brute force over the variable T_m for ARR_j_m given magnet faulty
    t_m = net.cpd("T_m")
    r_cpd = net.cpd("ARR_j_m")
    total = 0.0
    for state in net.states["T_m"]:
        p_state = t_m.column({"magnet": "faulty"})[state]
        given = {"T_m": state, "rotor": "ok", "bearing": "ok"}
        total += p_state * r_cpd.column({p: given[p] for p in r_cpd.parents})["1"]
    assert row["ARR_j_m"] == pytest.approx(total, rel=1e-9)


def test_given_examples_are_used(setup, tmp_path):
    index = write_report(tmp_path / "r", **setup, examples=[{"ARR_j_a": 1}, {"ARR_j_a": 0,
                                                                          "ARR_j_m": True}])
    tables = index.parent / "tables"
    assert sorted(p.name for p in tables.glob("example_*_posterior.csv")) == [
        "example_01_posterior.csv", "example_02_posterior.csv"]
    got = pd.read_csv(tables / "example_02_posterior.csv", dtype={"state": str})
    want = diagnose(setup["network"], {"ARR_j_a": 0, "ARR_j_m": 1}).posterior
    pd.testing.assert_frame_equal(got, want, check_dtype=False, rtol=1e-12)


def test_second_run_replaces_the_report(setup, report, tmp_path):
    out = tmp_path / "r"
    shutil.copytree(report.parent, out)  # a first run, with the default examples
    first = {p.name for p in (out / "tables").glob("example_*")}
    assert len(first) > 2
    (out / "notes.txt").write_text("mine")  # not the report's: must survive
    index = write_report(out, **setup, examples=[{"ARR_j_a": 1}], title="second")
    tables = {p.name for p in (out / "tables").glob("example_*")}
    assert tables == {"example_01_posterior.csv", "example_01_paths.csv"}
    figures = {p.name for p in (out / "figures").glob("example_*")}
    assert figures == {"example_01_posterior.png", "example_01_paths.png"}
    assert "second" in index.read_text(encoding="utf-8")
    assert (out / "notes.txt").read_text() == "mine"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    for src in _parse(index).images:
        assert (out / src).is_file()


def test_failed_run_keeps_the_previous_report(setup, report, tmp_path, monkeypatch):
    out = tmp_path / "r"
    shutil.copytree(report.parent, out)
    index = out / "index.html"
    before = index.read_text(encoding="utf-8")
    figures = sorted(p.name for p in (out / "figures").iterdir())

    import prognosis.report as report_module

    def broken(*args, **kwargs):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(report_module, "draw_peaks", broken)
    with pytest.raises(RuntimeError, match="drawing failed"):
        write_report(out, **setup, title="second")
    assert index.read_text(encoding="utf-8") == before
    assert sorted(p.name for p in (out / "figures").iterdir()) == figures
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"examples": [{"R9": 1}]}, r"examples\[0\]: 'R9' is not a residual of network"),
        ({"examples": [{"ARR_j_a": 2}]}, r"examples\[0\]: residual 'ARR_j_a' = 2; expected 0 or 1"),
        ({"examples": {"ARR_j_a": 1}}, r"examples: expected a list of mappings"),
        ({"results": pd.DataFrame({"a": [1]})}, r"results: no 'status' column"),
        ({"results": [1, 2]}, r"results: expected a CampaignResult or a pandas DataFrame"),
        ({"network": "net"}, r"network: expected a PrognosisNetwork, found str"),
        ({"dag": "dag"}, r"dag: expected a networkx.DiGraph, found str"),
    ],
)
def test_bad_input(setup, tmp_path, change, match):
    with pytest.raises(ReportError, match=match) as info:
        write_report(tmp_path / "r", **{**setup, **change})
    assert "\n" not in str(info.value)
    assert not (tmp_path / "r").exists()  # checked before anything is written


def test_out_dir_is_a_file(setup, tmp_path):
    target = tmp_path / "report.html"
    target.write_text("x")
    with pytest.raises(PrognosisError, match=r"exists and is not a directory") as info:
        write_report(target, **setup)
    assert isinstance(info.value, ReportError)
    assert str(target) in str(info.value) and "\n" not in str(info.value)
    assert target.read_text() == "x"


def test_accuracy_section(setup, tmp_path):
    from prognosis.accuracy import evaluate_accuracy

    accuracy = evaluate_accuracy(setup["network"], setup["results"], fsm=setup["fsm"])
    index = write_report(tmp_path / "r", **setup, accuracy=accuracy, examples=[])
    out = index.parent
    for name in ("confusion.png", "reliability.png", "isolation.png"):
        assert f'src="figures/{name}"' in index.read_text(encoding="utf-8")
        assert (out / "figures" / name).is_file()
    summary = pd.read_csv(out / "tables" / "accuracy_summary.csv")
    got = dict(zip(summary["metric"], summary["value"], strict=True))
    assert float(got["top1"]) == pytest.approx(accuracy.summary["top1"], rel=1e-12)
    per = pd.read_csv(out / "tables" / "accuracy_components.csv")
    assert list(per["component"]) == list(accuracy.per_component.index)


def test_default_examples_skip_silent_scenarios(setup):
    """A component whose faults mostly raise no alarm (a low-severity campaign) still gets
    its commonest *non-empty* pattern: a planner only ever sees patterns with alarms."""
    frame = _results_frame(setup["results"]).copy()
    rows = frame.index[(frame["component"] == "bearing") & frame["partner_component"].isna()]
    for r in RESIDUALS:
        frame.loc[rows, f"{r}:alarm"] = False
    frame.loc[rows[0], f"{RESIDUALS[0]}:alarm"] = True
    frame.loc[rows[0], f"{RESIDUALS[1]}:alarm"] = True
    examples = dict((tuple(p[r] for r in RESIDUALS), label)
                    for label, p in default_examples(setup["network"], frame))
    assert "bearing" in examples[(1, 1)]
    assert f"of {len(rows)} scenarios" in examples[(1, 1)]


def test_report_formats_given_data_without_running_inference(setup, tmp_path, monkeypatch):
    """write_report(data=...) only formats: with every query engine broken it still
    writes the same tables as a report that computed its own data."""
    from prognosis import engines, mpe
    from prognosis.report_data import build_report_data

    data = build_report_data(setup["network"], setup["results"])
    assert data.examples and data.detection is not None

    def refuse(*args, **kwargs):
        raise AssertionError("the report ran a query")

    monkeypatch.setattr(engines, "marginals", refuse)
    monkeypatch.setattr(mpe, "max_product_mpe", refuse)
    index = write_report(tmp_path / "r", **setup, data=data)
    tables = index.parent / "tables"
    assert (tables / "detection.csv").is_file()
    assert (tables / "example_01_paths.csv").is_file()
    np.testing.assert_allclose(pd.read_csv(tables / "detection.csv").iloc[:, 1:].to_numpy(),
                               data.detection.iloc[:, 1:].to_numpy())
    shown = pd.read_csv(tables / "example_01_posterior.csv")
    np.testing.assert_allclose(shown["probability"],
                               data.examples[0].diagnosis.posterior["probability"])


def test_report_module_imports_no_query_module():
    import ast

    source = Path(__file__).resolve().parents[2] / "prognosis" / "report.py"
    names = set()
    for node in ast.walk(ast.parse(source.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    queries = {"prognosis.inference", "prognosis.engines", "prognosis.paths", "prognosis.mpe",
               "prognosis.batch", "prognosis.accuracy", "prognosis.network"}
    assert not names & queries, sorted(names & queries)
