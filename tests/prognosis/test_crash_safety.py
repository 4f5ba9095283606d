"""Crash safety of campaigns: SIGKILL at random moments, then resume; Ctrl-C of the CLI.

A killed campaign must resume to exactly the rows of an uninterrupted run (none lost,
none twice) and leave no process behind (forkserver, workers, resource tracker); Ctrl-C
of ``prognosis campaign`` must end with exit code 130 and one line on stderr, from any
moment (worker start-up included).  ``benchmarks/bench_crash_safety.py`` runs the same
checks many more times.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import pandas as pd
import psutil
import pytest

from prognosis.campaign import load_campaign_results, run_campaign
from tests.prognosis._toy_evaluator import toy_evaluate
from tests.prognosis.test_campaign import N_SCENARIOS, make_campaign

ROOT = Path(__file__).resolve().parents[2]

CAMPAIGN_RUN = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    from prognosis.campaign import campaign_from_spec, run_campaign
    from tests.prognosis._toy_evaluator import ToyEvaluator
    spec = json.loads(Path(sys.argv[1]).read_text())
    run_campaign(campaign_from_spec(spec), ToyEvaluator(sleep=0.1), sys.argv[2], chunk_size=2,
                 workers=2, progress=False)
""")


def processes_with(token: str) -> list[psutil.Process]:
    """Live processes started with ``token`` in their environment (all of a run's)."""
    found = []
    for p in psutil.process_iter():
        try:
            if p.environ().get("BG_CRASH_TEST") == token and p.status() != psutil.STATUS_ZOMBIE:
                found.append(p)
        except psutil.Error:
            continue
    return found


def wait_gone(token: str, timeout: float = 10.0) -> list[psutil.Process]:
    deadline = time.monotonic() + timeout
    left = processes_with(token)
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = processes_with(token)
    return left


def lock_text(out: Path) -> str:
    try:
        return (out / ".campaign.lock").read_text()
    except OSError:
        return ""


def kill_all(processes: list[psutil.Process]) -> None:
    for p in processes:
        try:
            p.kill()
        except psutil.Error:
            pass


def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_rows(tmp_path):
    """Four SIGKILLs (seeded moments) of a run with two forkserver workers; each killed run
    leaves whole parts only and no live process; the resumed campaign equals a serial run."""
    campaign = make_campaign()
    reference = run_campaign(campaign, toy_evaluate, tmp_path / "reference", chunk_size=5,
                             workers=0, progress=False)
    spec = tmp_path / "spec.json"
    spec.write_text(campaign.spec_json())
    out = tmp_path / "c"
    rng = random.Random(20261218)
    killed_mid_run = 0
    for _attempt in range(4):
        token = uuid.uuid4().hex
        env = dict(os.environ, PYTHONPATH=str(ROOT), BG_CRASH_TEST=token)
        proc = subprocess.Popen([sys.executable, "-c", CAMPAIGN_RUN, str(spec), str(out)],
                                env=env)
        deadline = time.monotonic() + 60.0  # the moments count from the run's start-up
        while f'"pid": {proc.pid},' not in lock_text(out) and proc.poll() is None:
            assert time.monotonic() < deadline, "the campaign run did not start"
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 1.5))
        proc.send_signal(signal.SIGKILL)
        code = proc.wait()
        left = wait_gone(token)
        kill_all(left)
        assert not left, f"processes of the killed run still alive: {left}"
        if code == -signal.SIGKILL and (out / "campaign.json").exists():
            stored = load_campaign_results(out)
            assert stored.frame["scenario_id"].is_unique
            killed_mid_run += not stored.complete
    assert killed_mid_run >= 1, "no kill fell in the middle of a run; the test checked nothing"
    result = run_campaign(campaign, toy_evaluate, out, chunk_size=2, workers=0, progress=False)
    assert result.complete and len(result.frame) == N_SCENARIOS
    pd.testing.assert_frame_equal(result.frame, reference.frame, check_exact=True)


FAULTS = textwrap.dedent("""
    [catalogue]
    name = "dc_motor"
    horizon_hours = 8760

    [faults.armature_resistance]
    component = "armature"
    parameter = "Ra"
    kind = "multiplicative"
    severity = [0.5, 1.5]
    failure_rate = 20.0

    [faults.speed_sensor]
    sensor = "w"
    kind = "drift"
    severity = [20.0, 60.0]
    failure_rate = 10.0
""")


@pytest.mark.slow
def test_ctrl_c_of_the_cli_exits_130_with_one_line_and_no_traceback(tmp_path):
    """SIGINT to the process group of ``prognosis campaign`` (as a terminal's Ctrl-C sends
    it) at seeded moments from start-up to the middle of the run."""
    faults = tmp_path / "faults.toml"
    faults.write_text(FAULTS)
    rng = random.Random(130)
    for attempt in range(3):
        token = uuid.uuid4().hex
        env = dict(os.environ, PYTHONPATH=str(ROOT), BG_CRASH_TEST=token)
        env.setdefault("BG_PROGNOSIS_DATA", str(ROOT / "data"))
        out = tmp_path / f"c{attempt}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "prognosis", "campaign", "dc_motor", "--faults", str(faults),
             "--out", str(out), "--scenarios", "400", "--workers", "2", "--no-progress",
             "--format", "json"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True,
        )
        time.sleep(rng.uniform(0.2, 3.0) if attempt else 0.2)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
        left = wait_gone(token)
        kill_all(left)
        if proc.returncode == 0:  # finished before the signal (a very fast machine)
            continue
        assert (proc.returncode, err) == (130, "error: interrupted\n")
        assert not left, f"processes of the interrupted run still alive: {left}"


INTERRUPTED_IN_EXEC = textwrap.dedent("""
    import prognosis.cli as cli

    class Parser:
        def parse_args(self, argv):
            exec("raise KeyboardInterrupt")  # as a Ctrl-C inside sympy's lambdify

    cli.build_parser = Parser
    cli.main()
""")


def test_ctrl_c_inside_exec_of_a_string_still_exits_130(tmp_path):
    """CPython marks a KeyboardInterrupt escaping exec() of a string as unhandled, and
    ``python -m`` would end by SIGINT (-2) although the CLI handled it."""
    (tmp_path / "interrupted_cli.py").write_text(INTERRUPTED_IN_EXEC)
    proc = subprocess.run([sys.executable, "-m", "interrupted_cli"], cwd=tmp_path,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True,
                          text=True, timeout=60)
    assert (proc.returncode, proc.stderr) == (130, "error: interrupted\n")
