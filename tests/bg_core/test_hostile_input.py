"""Hostile input: limits checked before the work, values validated where they enter,
solver failures and failed writes reported in one line.

Every case here was once a traceback, a hang, unbounded memory or a silently wrong
result; each must now be a typed error with a one-line message that names the file,
key or option at fault, and (through the command line) exit code 2.
"""

from __future__ import annotations

import errno
import math
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.examples import load_example
from bg_core.exceptions import (
    BondGraphError,
    DataError,
    ExpressionError,
    ModelFileError,
    OutputError,
    SimulationError,
)
from bg_core.expressions import parse_expression
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.limits import MAX_POINTS, check_csv_table, read_text_file
from bg_core.simulate import simulate
from prognosis.cli import main
from prognosis.cli._common import check_output_path, write_output

ROOT = Path(__file__).resolve().parents[2]
DC = MODEL_DIR / "dc_motor.toml"

GOOD = textwrap.dedent("""
    bonds = ["U -> j", "j -> R", "j -> L"]
    [parameters]
    Rv = 1.0
    Lv = 0.1
    [inputs]
    U = "1"
    [elements]
    U = { type = "Se", effort = "U" }
    j = { type = "1" }
    R = { type = "R", r = "Rv" }
    L = { type = "I", i = "Lv" }
""")


def _one_line(err: BaseException) -> str:
    msg = str(err)
    assert "\n" not in msg, msg
    return msg


@pytest.fixture(scope="module")
def dc_eqs():
    bg = load_example("dc_motor")
    return derive_state_equations(bg, assign_causality(bg))


# -- model files: limits before parsing ----------------------------------------------

@pytest.mark.parametrize("digits", [401, 5001])
def test_huge_toml_integer_is_refused_naming_the_limit(digits):
    text = GOOD.replace("Rv = 1.0", "Rv = " + "9" * digits)
    with pytest.raises(ModelFileError, match=rf"m.toml: line \d+: a number of {digits} "
                                             r"digits, more than the 100 allowed"):
        loads_model(text, name="m.toml")


def test_deeply_nested_toml_arrays_do_not_recurse():
    text = "bonds = " + "[" * 1000 + "]" * 1000 + "\n"
    with pytest.raises(ModelFileError, match="nested deeper than 32 levels") as exc:
        loads_model(text, name="m.toml")
    _one_line(exc.value)


def test_brackets_inside_strings_and_comments_do_not_count():
    text = GOOD.replace('U = "1"', 'U = "1" # ' + "[" * 50) + '\n[model]\ndescription = "' \
        + "{" * 50 + '"\n'
    loads_model(text, name="m.toml")


def test_device_fifo_and_directory_are_refused_before_reading(tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(ModelFileError, match="is not a regular file"):
        load_model("/dev/zero")
    with pytest.raises(ModelFileError, match="is a directory"):
        load_model(tmp_path)
    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    result: list[BaseException] = []

    def load() -> None:
        try:
            load_model(fifo)
        except BaseException as err:  # noqa: BLE001 - handed to the main thread
            result.append(err)

    th = threading.Thread(target=load, daemon=True)
    th.start()
    th.join(10)
    if th.is_alive():  # unblock the reader so the test process can end
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        pytest.fail("reading a FIFO as a model file blocked")
    assert isinstance(result[0], ModelFileError) and "not a regular file" in str(result[0])
    assert time.perf_counter() - t0 < 5


def test_oversized_file_is_refused_by_size(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * 5_000_000 + "\n")
    with pytest.raises(ModelFileError, match="more than the 4194304 allowed for a model file"):
        load_model(big)


def test_binary_garbage_is_a_model_file_error(tmp_path):
    f = tmp_path / "g.toml"
    f.write_bytes(b"\xff\xfe\x00bonds = [")
    with pytest.raises(ModelFileError, match="not UTF-8"):
        load_model(f)


# -- expressions ---------------------------------------------------------------------

def test_unary_chain_within_the_length_limit_is_refused():
    with pytest.raises(ExpressionError, match="unary operators, more than the 16 allowed"):
        parse_expression("-" * 3990 + "x", {"x": __import__("sympy").Symbol("x")})


@pytest.mark.parametrize("text", [
    "((((9**64)**64)**64)**64)",
    "(((((9**64)**64)**64)**64)**64)",
    "(10**64)**64*(10**64)**64",
    "((2/3)**64)**64",
    "(1/10**64)**64",
    "1e300*1e300",
    "9" * 3999,
])
def test_constant_growth_is_refused_in_milliseconds(text):
    t0 = time.perf_counter()
    with pytest.raises(ExpressionError, match=r"larger than 1e300|more than the 300 allowed"):
        parse_expression(text, {})
    assert time.perf_counter() - t0 < 0.5


def test_bracket_nesting_is_bounded():
    with pytest.raises(ExpressionError, match="expression nesting deeper than 100 levels"):
        parse_expression("(" * 150 + "1" + ")" * 150, {})


@pytest.mark.parametrize("text, what", [
    ("1/0", "division by zero"),
    ("Rv/(Rv-Rv)", "division by zero"),
    ("log(0)", "division by zero or an infinite value"),
    ("sqrt(-1)*Rv", "complex value"),
    ("log(-1)", "complex value"),
    ("0**-1", "division by zero"),
])
def test_undefined_constants_are_refused_at_load(text, what):
    with pytest.raises(ExpressionError, match=what) as exc:
        loads_model(GOOD.replace('r = "Rv"', f'r = "{text}"'), name="m.toml")
    assert str(exc.value).startswith("m.toml: element 'R', key 'r'")


@pytest.mark.parametrize("text", [
    "exp(1000)*Rv", "exp(exp(exp(100)))", "min(exp(exp(exp(100))), 1)",
    "exp(exp(exp(100))) > 1", "step(1 - exp(exp(exp(100))))",
])
def test_values_that_overflow_at_evaluation_are_refused_quickly(text):
    t0 = time.perf_counter()
    with pytest.raises(ExpressionError, match="beyond the floating-point range"):
        loads_model(GOOD.replace('r = "Rv"', f'r = "{text}"'), name="m.toml")
    assert time.perf_counter() - t0 < 1


def test_overflow_through_parameter_values_is_refused_quickly():
    t0 = time.perf_counter()
    text = GOOD.replace("Rv = 1.0", "Rv = 100.0").replace('i = "Lv"',
                                                          'i = "Lv*exp(exp(exp(Rv)))"')
    with pytest.raises(ExpressionError, match="key 'i': the value .* is not a finite"):
        loads_model(text, name="m.toml")
    text = GOOD.replace("Rv = 1.0", "Rv = 100.0").replace(
        'i = "Lv"', 'i = "where(exp(exp(exp(Rv))) > 1, Lv, 1)"')
    loads_model(text, name="m.toml")  # its value is Lv: comparing never evaluates sympy
    assert time.perf_counter() - t0 < 2


# -- values --------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "{ value = nan }"])
def test_non_finite_parameter_values_are_refused(value):
    with pytest.raises(ModelFileError, match="expected a finite number") as exc:
        loads_model(GOOD.replace("Rv = 1.0", f"Rv = {value}"), name="m.toml")
    assert "parameters.Rv" in str(exc.value)


@pytest.mark.parametrize("old, new, match", [
    ('i = "Lv"', "i = 0", r"element 'L': key 'i': expected a positive value, found 0"),
    ('i = "Lv"', "i = -2", r"key 'i': expected a positive value, found -2"),
    ("Lv = 0.1", "Lv = 0.0", r"key 'i': expected a positive value, found 0 \(Lv\)"),
])
def test_storage_elements_need_positive_constants(old, new, match):
    with pytest.raises(ModelFileError, match=match):
        loads_model(GOOD.replace(old, new), name="m.toml")


@pytest.mark.parametrize("kind, key, value", [
    ("I", "i", 0), ("C", "c", -1.0), ("R", "r", math.nan), ("R", "r", math.inf),
])
def test_make_element_refuses_bad_constants(kind, key, value):
    from bg_core.elements import make_element
    from bg_core.exceptions import ElementError

    with pytest.raises(ElementError, match=rf"element 'X', key '{key}': expected a"):
        make_element("X", kind, **{key: value})


def test_capacitance_must_be_positive():
    text = GOOD.replace('L = { type = "I", i = "Lv" }', 'L = { type = "C", c = "-Lv" }')
    with pytest.raises(ModelFileError, match="key 'c': expected a positive value"):
        loads_model(text, name="m.toml")


@pytest.mark.parametrize("table, name", [
    ("parameters", "sin"), ("parameters", "exp"), ("parameters", "lambda"),
    ("inputs", "max"), ("inputs", "pi"),
])
def test_reserved_names_are_refused(table, name):
    if table == "parameters":
        text = GOOD.replace("Rv = 1.0", f"Rv = 1.0\n{name} = 2.0")
    else:
        text = GOOD.replace('U = "1"', f'U = "1"\n{name} = "2"')
    with pytest.raises(ModelFileError, match=rf"name '{name}' is reserved"):
        loads_model(text, name="m.toml")


def test_element_may_still_share_a_function_name():
    loads_model(GOOD.replace('"j -> R"', '"j -> exp"').replace("R = {", "exp = {"))


@pytest.mark.parametrize("key, value, found", [
    ("parameters", '"x"', "str 'x'"),
    ("inputs", "5", "int 5"),
])
def test_submodel_tables_must_be_tables(tmp_path, key, value, found):
    (tmp_path / "cap.toml").write_text(GOOD + '[ports]\np = "j"\n')
    m = tmp_path / "m.toml"
    m.write_text(f'[submodels.m]\ncapsule = "cap"\n{key} = {value}\n')
    with pytest.raises(ModelFileError, match=rf"submodel 'm': key '{key}': expected a table "
                                             rf"such as .*, found {found}") as exc:
        load_model(m)
    assert str(exc.value).startswith(str(m))


def test_capsule_name_too_long_for_the_file_system(tmp_path):
    m = tmp_path / "m.toml"
    m.write_text(f'[submodels.m]\ncapsule = "{"(" * 300}x{")" * 300}"\n')
    with pytest.raises(ModelFileError, match=r"capsule .*cannot be looked up: File name too long"):
        load_model(m)


# -- simulation ----------------------------------------------------------------------

def test_first_step_solver_failure_is_a_failed_result(dc_eqs):
    res = simulate(dc_eqs, 1.0, params={"Ra": 1e19})
    assert res.status < 0 and not res.success
    assert "\n" not in res.message and res.message
    assert res.t.size == res.x.shape[0]


@pytest.mark.parametrize("kwargs, match", [
    ({"atol": math.nan}, "atol must be a positive finite number"),
    ({"atol": -1e-9}, "atol must be a positive finite number"),
    ({"rtol": 0.0}, "rtol must be a positive finite number"),
    ({"n_points": 10**9}, "MAX_POINTS"),
    ({"method": "Euler"}, "method 'Euler'"),
    ({"max_step": 0.0}, "max_step must be a positive number"),
    ({"x0": {"p_L_a": math.nan}}, "expected a finite number"),
])
def test_bad_solver_options_are_refused_before_work(dc_eqs, kwargs, match):
    with pytest.raises(SimulationError, match=match):
        simulate(dc_eqs, 1.0, **kwargs)


def test_too_many_sample_times_are_refused(dc_eqs):
    import numpy as np

    with pytest.raises(SimulationError, match="more than the 1000000 allowed"):
        simulate(dc_eqs, 1.0, t_eval=np.linspace(0, 1, MAX_POINTS + 1))


@pytest.mark.parametrize("t_end", [1e-300, 5e-324])
def test_vanishing_time_span_is_refused(dc_eqs, t_end):
    with pytest.raises(SimulationError, match="shorter than the 1e-100 s allowed"):
        simulate(dc_eqs, t_end)


def test_evaluation_limit_stops_the_integration(dc_eqs):
    res = simulate(dc_eqs, 1.0, max_evaluations=50, method="RK45")
    assert res.status == -4 and "50 right-hand-side evaluations" in res.message


def test_correct_answer_with_default_tolerances(dc_eqs):
    """The value the nan-tolerance run got wrong (70.97 rad/s at 1 s on the shipped motor)."""
    res = simulate(dc_eqs, 1.0)
    assert res.success
    w = res["p_J_r"][-1] / 1.92e-3
    assert abs(w - 70.97) < 0.1


# -- batch tables ----------------------------------------------------------------------

@pytest.mark.parametrize("text, match", [
    ("scenario,J\na,1e-3,5\n", r"line 2 has 3 fields, expected 2"),
    ("scenario,J\na,1e-3\nb\n", r"line 3 has 1 fields, expected 2"),
    ("scenario,J\na,1e-3\na,2e-3\n", r"line 3, column 'scenario': 'a' appears twice "
                                     r"\(first on line 2\)"),
    ("scenario,J\na,\n", r"line 2, column 'J': the value is empty"),
])
def test_batch_csv_rows_must_line_up(tmp_path, text, match):
    f = tmp_path / "b.csv"
    f.write_text(text)
    with pytest.raises(DataError, match=match):
        check_csv_table(f, f"--batch {f}")


def test_batch_csv_from_a_device_is_refused():
    with pytest.raises(DataError, match="not a regular file"):
        read_text_file("/dev/zero", "--batch /dev/zero", error=DataError, what="CSV table")


# -- the command line ----------------------------------------------------------------

def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("argv, match", [
    (["simulate", "dc_motor", "--t-end", "1e-300"], "--t-end 1e-300: the time span"),
    (["simulate", "dc_motor", "--points", "1000000000"], f"at most {MAX_POINTS} samples"),
    (["simulate", "dc_motor", "--atol", "nan"], "--atol must be a positive finite number"),
    (["simulate", "dc_motor", "--atol", "0"], "--atol must be a positive finite number"),
    (["simulate", "dc_motor", "--rtol=-1e-6"], "--rtol must be a positive finite number"),
    (["simulate", "dc_motor", "--method", "euler"], "--method euler: expected one of"),
    (["check", "/dev/zero"], "/dev/zero: '/dev/zero' is not a regular file"),
])
def test_cli_refuses_bad_numbers_and_files_with_exit_2(capsys, argv, match):
    t0 = time.perf_counter()
    code, err = _cli(capsys, *argv)
    assert code == 2, err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err
    assert time.perf_counter() - t0 < 20


def test_cli_solver_failure_is_one_line_exit_2(capsys):
    code, err = _cli(capsys, "simulate", "dc_motor", "--set", "Ra=1e19")
    assert code == 2 and err.startswith("error: dc_motor: simulation failed")
    assert err.count("\n") == 1, err


def test_cli_batch_ragged_row(capsys, tmp_path):
    f = tmp_path / "b.csv"
    f.write_text("scenario,J\na,1e-3,5\n")
    code, err = _cli(capsys, "simulate", "dc_motor", "--batch", str(f))
    assert code == 2 and "line 2 has 3 fields" in err


def test_out_onto_a_directory_fails_before_the_work(capsys, tmp_path, monkeypatch):
    (tmp_path / "r.csv").mkdir()
    import bg_core.simulate as sim

    monkeypatch.setattr(sim, "simulate", lambda *a, **k: pytest.fail("simulated anyway"))
    code, err = _cli(capsys, "simulate", "dc_motor", "--out", str(tmp_path / "r.csv"))
    assert code == 2 and "is a directory, expected a file name" in err


def test_out_under_a_file_fails_before_the_work(capsys, tmp_path):
    (tmp_path / "f").write_text("")
    code, err = _cli(capsys, "draw", "dc_motor", "--out", str(tmp_path / "f" / "g.png"))
    assert code == 2 and "--out" in err and "folder" in err


def test_check_output_path_refuses_an_unwritable_folder(tmp_path, monkeypatch):
    real_open = os.open

    def deny(path, flags, *a):  # a read-only folder, as seen by an unprivileged user
        if flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, "Permission denied")
        return real_open(path, flags, *a)

    monkeypatch.setattr(os, "open", deny)
    with pytest.raises(OutputError, match="is not writable \\(Permission denied\\)"):
        check_output_path(tmp_path / "r.csv", "--out")


def test_full_disk_keeps_the_result_in_a_fallback_file(capsys, tmp_path, monkeypatch):
    import prognosis.cli._model as model_cli

    real = model_cli._write_frame
    target = tmp_path / "r.csv"

    def full(df, out):
        if out == target:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(df, out)

    monkeypatch.setattr(model_cli, "_write_frame", full)
    code, err = _cli(capsys, "simulate", "dc_motor", "--t-end", "0.1", "--out", str(target))
    assert code == 2 and err.count("\n") == 1
    assert "No space left on device" in err and "the result was kept in" in err
    kept = Path(err.rsplit("kept in ", 1)[1].strip())
    try:
        assert kept.is_file() and kept.read_text().startswith("t,")
        assert not target.exists()
    finally:
        kept.unlink(missing_ok=True)


def test_write_output_says_when_the_result_is_lost(tmp_path):
    def never(_target):
        raise OSError(errno.EROFS, "Read-only file system")

    with pytest.raises(OutputError, match="the result is lost"):
        write_output(tmp_path / "x.csv", never)


def test_fifo_model_through_the_real_cli_does_not_block(tmp_path):
    fifo = tmp_path / "m.toml"
    os.mkfifo(fifo)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "prognosis", "check", str(fifo)],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2
    assert "not a regular file" in proc.stderr and "Traceback" not in proc.stderr


def test_analysis_errors_name_the_model_file(capsys, tmp_path):
    f = tmp_path / "conflict.toml"
    f.write_text('bonds = ["E1 -> j", "E2 -> j", "j -> R"]\n[elements]\n'
                 'E1 = { type = "Se", effort = 1 }\nE2 = { type = "Se", effort = 2 }\n'
                 'j = { type = "0" }\nR = { type = "R", r = 1 }\n')
    code, err = _cli(capsys, "check", str(f))
    assert code == 2 and err.startswith(f"error: {f}: ") and err.count("\n") == 1, err


def test_equations_too_long_to_print_is_exit_2(capsys, monkeypatch):
    import prognosis.cli._model as model_cli

    def too_long(*_a):
        raise ValueError("Exceeds the limit (4300 digits) for integer string conversion")

    monkeypatch.setattr(model_cli, "_equation_lines", too_long)
    code, err = _cli(capsys, "equations", "dc_motor")
    assert code == 2 and "a number too long to print" in err and err.count("\n") == 1


def test_model_text_size_is_bounded():
    with pytest.raises(ModelFileError, match="more than the 4194304 allowed"):
        loads_model("#" * 5_000_000, name="m.toml")


def test_every_error_raised_here_is_a_bond_graph_error():
    for cls in (ModelFileError, ExpressionError, SimulationError, DataError, OutputError):
        assert issubclass(cls, BondGraphError)
    assert issubclass(OutputError, OSError)
