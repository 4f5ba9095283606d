"""Fuzzing the model language and the command line with mutated model files.

A seeded corpus of mutations of the shipped model and capsule files (lines deleted,
duplicated, swapped, truncated; numbers made huge, tiny, nan, negative or very long;
brackets and parentheses nested; long, unicode and reserved names; hostile expressions;
binary garbage) goes through ``prognosis check`` and ``prognosis equations``, in-process
through the command line's ``main()`` and, for a smaller sample, as a real subprocess.
Every run must end with exit code 0 or 2; on 2, exactly one line on stderr naming the
file; never a traceback, and never longer than a time limit.  A hypothesis property
fuzzes the expression parser with random token strings.

The mutator is also used by ``benchmarks/bench_fuzz.py`` (10,000 cases).
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import re
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bg_core.exceptions import BondGraphError, ExpressionError
from bg_core.expressions import parse_expression

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("BG_PROGNOSIS_DATA", ROOT / "data"))

#: Small shipped models and capsules: quick to check, so many mutations fit in CI.
CORPUS = ("models/dc_motor.toml", "models/series_rlc.toml", "models/two_tank.toml",
          "models/three_tank.toml", "models/two_inertias.toml",
          "models/parallel_resistors.toml", "models/series_resistors.toml",
          "capsules/bogie.toml", "capsules/car.toml")

_NUMBER = re.compile(r"(?<![A-Za-z_.\d])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
_NAME = re.compile(r"\b[A-Za-z_][A-Za-z0-9_]*\b")
_STRING = re.compile(r'"[^"\n]*"')

HOSTILE_NUMBERS = ("1e400", "-1e400", "1e-400", "5e-324", "nan", "inf", "-inf", "-1", "0",
                   "-0.0", "9" * 401, "9" * 5001, "1." + "3" * 300, "0x" + "f" * 200,
                   "1_000_000", "1e308", "-2.5")
HOSTILE_EXPRESSIONS = (
    "__import__('os').system('true')", "((((9**64)**64)**64)**64)", "(10**64)**64*(10**64)**64",
    "1/0", "0/0", "sqrt(-1)", "log(0)", "-" * 3990 + "1", "(" * 500 + "1" + ")" * 500,
    "x" * 3999, "1" * 3999, "exp(exp(exp(100)))", "9**9**9", "lambda: 1", "[1][0]",
    "a.b.c.d", "sin", "sin()", "max(1)", "where(1, 2)", "t > 1 > 0", "1 if t else",
    "not " * 900 + "1", "+".join(["t"] * 900), "\x00", "é", "𝛼*2", "t**t**t**t",
)
RESERVED = ("sin", "t", "pi", "lambda", "exp", "where", "None", "True", "__class__")
UNICODE = ("é", "\u202e", "𝛼", "\x00", "\ufeff", "∞", "\x7f", "\u2028", "中")


def _lines(text: str) -> list[str]:
    return text.split("\n")


def mutate(text: str, rng: random.Random) -> str:
    """One to three random mutations of a model file's text.

    Parameters
    ----------
    text : str
        The model file.
    rng : random.Random
        The seeded generator.

    Returns
    -------
    str
        The mutated text.
    """
    for _ in range(rng.randint(1, 3)):
        text = rng.choice(_MUTATIONS)(text, rng)
    return text


def _delete_line(text: str, rng: random.Random) -> str:
    ls = _lines(text)
    del ls[rng.randrange(len(ls))]
    return "\n".join(ls)


def _duplicate_line(text: str, rng: random.Random) -> str:
    ls = _lines(text)
    i = rng.randrange(len(ls))
    ls.insert(i, ls[i])
    return "\n".join(ls)


def _swap_lines(text: str, rng: random.Random) -> str:
    ls = _lines(text)
    i, j = rng.randrange(len(ls)), rng.randrange(len(ls))
    ls[i], ls[j] = ls[j], ls[i]
    return "\n".join(ls)


def _truncate(text: str, rng: random.Random) -> str:
    return text[: rng.randrange(len(text) + 1)]


def _sub_one(pattern: re.Pattern[str], text: str, rng: random.Random, new: str) -> str:
    hits = list(pattern.finditer(text))
    if not hits:
        return text
    m = rng.choice(hits)
    return text[: m.start()] + new + text[m.end():]


def _number(text: str, rng: random.Random) -> str:
    return _sub_one(_NUMBER, text, rng, rng.choice(HOSTILE_NUMBERS))


def _expression(text: str, rng: random.Random) -> str:
    new = rng.choice(HOSTILE_EXPRESSIONS).replace("\\", "\\\\").replace('"', "'")
    return _sub_one(_STRING, text, rng, f'"{new}"')


def _nest_brackets(text: str, rng: random.Random) -> str:
    k = rng.choice((5, 40, 200, 1000))
    opener = rng.choice("[{")
    closer = "]" if opener == "[" else "}"
    return _sub_one(_NUMBER, text, rng, opener * k + "1" + closer * k)


def _nest_parens(text: str, rng: random.Random) -> str:
    k = rng.choice((10, 99, 101, 150, 300))
    hits = list(_STRING.finditer(text))
    if not hits:
        return text
    m = rng.choice(hits)
    inner = m.group()[1:-1]
    return text[: m.start()] + '"' + "(" * k + inner + ")" * k + '"' + text[m.end():]


def _long_name(text: str, rng: random.Random) -> str:
    return _sub_one(_NAME, text, rng, "n" * rng.choice((64, 1000, 100_000)))


def _reserved_name(text: str, rng: random.Random) -> str:
    ls = _lines(text)
    keyed = [i for i, ln in enumerate(ls) if re.match(r"\s*[A-Za-z_]\w*\s*=", ln)]
    if not keyed:
        return text
    i = rng.choice(keyed)
    ls[i] = re.sub(r"^\s*[A-Za-z_]\w*", rng.choice(RESERVED), ls[i])
    return "\n".join(ls)


def _unicode(text: str, rng: random.Random) -> str:
    i = rng.randrange(len(text) + 1)
    return text[:i] + rng.choice(UNICODE) * rng.choice((1, 3)) + text[i:]


def _garbage(text: str, rng: random.Random) -> str:
    i = rng.randrange(len(text) + 1)
    junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    return text[:i] + junk.decode("latin-1") + text[i:]


def _retype(text: str, rng: random.Random) -> str:
    new = rng.choice(('"x"', "[1, 2]", "{}", "true", '{ value = "x" }', "5", '""',
                      "1979-05-27T07:32:00Z"))
    return _sub_one(re.compile(r"(?<== )[^\n,}]+"), text, rng, new)


def _element_type(text: str, rng: random.Random) -> str:
    new = rng.choice(('"R"', '"C"', '"I"', '"Se"', '"Sf"', '"TF"', '"GY"', '"0"', '"1"',
                      '"De"', '"Q"', '"IF"'))
    return _sub_one(re.compile(r'(?<=type = )"[^"]*"'), text, rng, new)


def _bond(text: str, rng: random.Random) -> str:
    new = rng.choice(('"a -> a"', '"x -> y"', '"->"', '"j_a -> j_a"', '"b1: U -> U"',
                      '"U.9 -> R"', '"' + " -> ".join(["U"] * 50) + '"'))
    return _sub_one(re.compile(r'"[^"\n]*->[^"\n]*"'), text, rng, new)


_MUTATIONS = (_delete_line, _duplicate_line, _swap_lines, _truncate, _number, _number,
              _expression, _expression, _nest_brackets, _nest_parens, _long_name,
              _reserved_name, _unicode, _garbage, _retype, _element_type, _bond)


_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_POISON_VALUE = re.compile(
    r"(?:=|,|\[)\s*(?:nan|[-+]?inf|[-+]?1e400|[-+]?\d{101,})\s*(?:[,}\]#]|$)")


def certainly_invalid(text: str) -> bool:
    """Whether a mutated model file cannot be valid, wherever the mutation landed.

    True if it holds a control character (TOML forbids them even in strings and
    comments) or a nan, an infinity or an integer of more than 100 digits as a value
    (outside strings and comments).

    Parameters
    ----------
    text : str
        The model file.

    Returns
    -------
    bool
        True if the toolkit must refuse it.
    """
    if _CONTROL.search(text):
        return True
    for line in text.split("\n"):
        for m in _POISON_VALUE.finditer(line):
            before = line[: m.start()]
            if before.count('"') % 2 == 0 and before.count("'") % 2 == 0 and "#" not in before:
                return True
    return False


@dataclass(frozen=True)
class Case:
    """One mutated model file and the command run on it."""

    seed: int
    base: str
    path: Path
    command: str
    invalid: bool = False


def make_corpus(n: int, seed: int, folder: Path, corpus: Sequence[str] = CORPUS,
                commands: Sequence[str] = ("check", "equations")) -> list[Case]:
    """Write ``n`` mutated model files into ``folder``.

    Parameters
    ----------
    n : int
        Number of cases.
    seed : int
        Seed of the whole corpus (case ``k`` uses ``seed * 1_000_003 + k``).
    folder : Path
        Where the files go.
    corpus : sequence of str
        Base files, relative to the data folder.
    commands : sequence of str
        Commands to draw from.

    Returns
    -------
    list of Case
        The cases.
    """
    texts = {b: (DATA / b).read_text(encoding="utf-8") for b in corpus}
    cases = []
    for k in range(n):
        s = seed * 1_000_003 + k
        rng = random.Random(s)
        base = rng.choice(list(corpus))
        path = folder / f"case_{k:05d}.toml"
        text = mutate(texts[base], rng)
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        cases.append(Case(s, base, path, rng.choice(list(commands)), certainly_invalid(text)))
    return cases


@dataclass(frozen=True)
class Outcome:
    """What one run did."""

    code: int
    stderr: str
    seconds: float
    traceback: str | None = None


class _Hang(BaseException):
    """Raised by the alarm when an in-process run exceeds its time limit."""


def _alarm(_signum: int, _frame: object) -> None:
    raise _Hang


def run_in_process(argv: Sequence[str], timeout: float | None = None) -> Outcome:
    """Run the command line's ``main()`` in this process, capturing its output.

    Parameters
    ----------
    argv : sequence of str
        The arguments.
    timeout : float, optional
        Seconds after which the run is interrupted (by ``SIGALRM``, main thread only) and
        reported with code -9, as a hang.

    Returns
    -------
    Outcome
        Exit code, stderr, wall time, and the traceback of any exception that escaped
        ``main()`` (which the command line would have printed).
    """
    import signal
    import traceback

    from prognosis.cli import main

    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    tb = None
    code = 1
    old = signal.signal(signal.SIGALRM, _alarm) if timeout else None
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                if timeout:
                    signal.setitimer(signal.ITIMER_REAL, timeout)
                code = main(list(argv))
            except _Hang:
                code = -9
            except BaseException:  # noqa: BLE001 - a fuzzing finding, reported by the caller
                tb = traceback.format_exc()
            finally:
                if timeout:
                    signal.setitimer(signal.ITIMER_REAL, 0)
    finally:
        if old is not None:
            signal.signal(signal.SIGALRM, old)
    return Outcome(code, err.getvalue(), time.perf_counter() - t0, tb)


def run_subprocess(argv: Sequence[str], timeout: float) -> Outcome:
    """Run ``python -m prognosis`` as a real process.

    Parameters
    ----------
    argv : sequence of str
        The arguments.
    timeout : float
        Seconds before the run counts as a hang (code -9).

    Returns
    -------
    Outcome
        Exit code, stderr and wall time.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "prognosis", *argv], capture_output=True,
                              text=True, timeout=timeout, env=env, errors="replace")
    except subprocess.TimeoutExpired:
        return Outcome(-9, "", time.perf_counter() - t0)
    return Outcome(proc.returncode, proc.stderr, time.perf_counter() - t0)


def problems(case: Case, res: Outcome, limit: float) -> list[str]:
    """What is wrong with one outcome (empty if it behaved).

    Parameters
    ----------
    case : Case
        The case.
    res : Outcome
        Its outcome.
    limit : float
        Seconds allowed.

    Returns
    -------
    list of str
        The problems.
    """
    out = []
    where = f"{case.path.name} (seed {case.seed}, from {case.base}, {case.command})"
    if res.traceback is not None or "Traceback" in res.stderr:
        last = (res.traceback or res.stderr).strip().splitlines()[-1]
        out.append(f"{where}: traceback: {last}")
    if res.code not in (0, 2):
        out.append(f"{where}: exit code {res.code}")
    if res.code == 2:
        if res.stderr.count("\n") != 1 or not res.stderr.endswith("\n"):
            out.append(f"{where}: expected one line on stderr, found {res.stderr!r:.300}")
        elif case.path.name not in res.stderr:
            out.append(f"{where}: the message does not name the file: {res.stderr!r:.300}")
    if res.code == 0 and case.invalid:
        out.append(f"{where}: exit code 0 on a file that cannot be valid")
    if res.seconds > limit:
        out.append(f"{where}: took {res.seconds:.1f} s (limit {limit} s)")
    return out


# -- the tests -------------------------------------------------------------------------

IN_PROCESS_CASES = 300
IN_PROCESS_LIMIT = 10.0
SUBPROCESS_CASES = 3
SUBPROCESS_LIMIT = 60.0


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> list[Case]:
    return make_corpus(IN_PROCESS_CASES, 2026, tmp_path_factory.mktemp("fuzz"))


def test_mutated_models_in_process(corpus: list[Case]) -> None:
    found: list[str] = []
    codes = {0: 0, 2: 0}
    for case in corpus:
        res = run_in_process([case.command, str(case.path)], timeout=IN_PROCESS_LIMIT * 3)
        codes[res.code] = codes.get(res.code, 0) + 1
        found += problems(case, res, IN_PROCESS_LIMIT)
    assert not found, "\n".join(found[:20])
    # the corpus is hostile enough to be refused mostly, mild enough to pass sometimes
    assert codes[2] > len(corpus) // 2 and codes[0] > 0, codes
    assert sum(c.invalid for c in corpus) > 20


def test_mutated_models_through_the_real_cli(corpus: list[Case]) -> None:
    rng = random.Random(7)
    sample = rng.sample(corpus, SUBPROCESS_CASES)
    found: list[str] = []
    for case in sample:
        res = run_subprocess([case.command, str(case.path)], SUBPROCESS_LIMIT)
        found += problems(case, res, SUBPROCESS_LIMIT)
    # and a short simulation of mutated files that load
    ok = [c for c in corpus if run_in_process(["check", str(c.path)]).code == 0][:1]
    for case in ok:
        sim = Case(case.seed, case.base, case.path, "simulate")
        res = run_subprocess(["simulate", str(case.path), "--t-end", "0.01"], SUBPROCESS_LIMIT)
        found += problems(sim, res, SUBPROCESS_LIMIT)
    assert not found, "\n".join(found)


def test_mutator_is_deterministic(tmp_path: Path) -> None:
    a = make_corpus(5, 1, tmp_path / "a" if (tmp_path / "a").mkdir() is None else tmp_path)
    b = make_corpus(5, 1, tmp_path / "b" if (tmp_path / "b").mkdir() is None else tmp_path)
    assert [c.path.read_bytes() for c in a] == [c.path.read_bytes() for c in b]


def test_problems_flags_a_traceback_and_a_bad_message(tmp_path: Path) -> None:
    case = Case(0, "x", tmp_path / "case_1.toml", "check")
    assert problems(case, Outcome(1, "Traceback (most recent call last):\n  x\nKeyError\n", 0.1),
                    1.0)
    assert problems(case, Outcome(2, "error: something\n", 0.1), 1.0)  # file not named
    assert problems(case, Outcome(0, "", 5.0), 1.0)  # too slow
    assert not problems(case, Outcome(2, "error: case_1.toml: bad\n", 0.1), 1.0)
    bad = Case(0, "x", tmp_path / "case_1.toml", "check", invalid=True)
    assert problems(bad, Outcome(0, "", 0.1), 1.0)


@pytest.mark.parametrize("text, invalid", [
    ("a = 1\n", False), ("a = nan\n", True), ('a = "nan"\n', False), ("# a = nan\n", False),
    ("a = { value = inf, unit = 'x' }\n", True), ("a = [1, " + "9" * 101 + "]\n", True),
    ('d = "x\x00"\n', True), ('u = "V", v = -inf\n', True),
])
def test_certainly_invalid(text: str, invalid: bool) -> None:
    assert certainly_invalid(text) is invalid


_TOKENS = st.sampled_from([
    "x", "y", "t", "pi", "sin", "cos", "exp", "log", "sqrt", "abs", "min", "max", "where",
    "sat", "step", "sign", "atan2", "__import__", "lambda", "os", "0", "1", "2", "9", "64",
    "65", "0.5", "1e308", "1e-320", "1e400", "0x1f", "1_0", "nan", "+", "-", "*", "/", "**",
    "^", "%", "//", "@", "<", ">", "<=", ">=", "==", "!=", "and", "or", "not", "if", "else",
    "(", ")", "[", "]", "{", "}", ",", ".", ":", "'", '"', "\\", "~", "&", "|", "=", ";",
    "é", "\x00", " ",
])


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_TOKENS, max_size=40), st.booleans())
def test_expression_parser_on_random_tokens(tokens: list[str], spaced: bool) -> None:
    text = (" " if spaced else "").join(tokens)
    x, y = sympy.symbols("x y")
    t0 = time.perf_counter()
    try:
        expr = parse_expression(text, {"x": x, "y": y, "t": sympy.Symbol("t")}, where="e")
    except ExpressionError as err:
        msg = str(err)
        assert msg.startswith("e: ") and "\n" not in msg, msg
    else:
        assert isinstance(expr, sympy.Basic)
        assert len(str(expr)) < 100_000  # printable (the 4,300-digit limit never hit)
        assert not expr.has(sympy.zoo, sympy.nan, sympy.I)
    assert time.perf_counter() - t0 < 5.0  # the shapes it guards against took minutes


@settings(max_examples=150, deadline=None)
@given(st.lists(st.sampled_from(["(", ")", "-", "+", "**", "9", "64", "x", "*", "/", "not "]),
                min_size=1, max_size=400))
def test_expression_parser_on_deep_operator_soup(tokens: list[str]) -> None:
    text = "".join(tokens)
    t0 = time.perf_counter()
    try:
        parse_expression(text, {"x": sympy.Symbol("x")}, where="e")
    except BondGraphError as err:
        assert isinstance(err, ExpressionError) and "\n" not in str(err)
    assert time.perf_counter() - t0 < 5.0  # the shapes it guards against took minutes


def _nested_powers(levels: int, base: str, exponent: str) -> str:
    text = base
    for _ in range(levels):
        text = f"({text})**{exponent}"
    return text


_REPEATED = st.one_of(
    st.builds(lambda op, n: op * n + "x", st.sampled_from(["-", "+", "~", "- ", "not "]),
              st.integers(1, 990)),
    st.builds(lambda n: "(" * n + "x" + ")" * n, st.integers(1, 1990)),
    st.builds(lambda f, n: f"{f}(" * n + "x" + ")" * n, st.sampled_from(["sin", "exp", "abs"]),
              st.integers(1, 700)),
    st.builds(_nested_powers, st.integers(1, 8), st.sampled_from(["9", "10", "2", "0.5", "x",
                                                                   "1/3", "-7", "1e300"]),
              st.sampled_from(["2", "63", "64", "-64", "0.5", "x"])),
    st.builds(lambda op, n: op.join(["9"] * n), st.sampled_from(["**", "*", "+", "/"]),
              st.integers(2, 1300)),
)


@settings(max_examples=120, deadline=None)
@given(_REPEATED)
def test_expression_parser_on_repeated_structures(text: str) -> None:
    """Long chains of one construct: unary signs, brackets, calls, powers of constants."""
    t0 = time.perf_counter()
    try:
        expr = parse_expression(text, {"x": sympy.Symbol("x")}, where="e")
    except BondGraphError as err:
        assert isinstance(err, ExpressionError) and "\n" not in str(err)
    else:
        assert len(str(expr)) < 100_000
    assert time.perf_counter() - t0 < 5.0  # the shapes it guards against took minutes
