"""Quality gates run by the test suite, so that CI fails on a violation: ruff (with the
numpydoc docstring rules of the house style) and mypy over both packages.

Their configuration lives in pyproject.toml (``[tool.ruff]``, ``[tool.mypy]``); these tests
only run the tools on the checkout and report what they print.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("bg_core", "prognosis")


def _run(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_ruff_clean():
    """``ruff check`` (pyflakes, pycodestyle, isort, bugbear, pyupgrade, numpy rules and
    pydocstyle with the numpy convention) reports nothing on either package."""
    res = _run("ruff", "check", "--no-cache", *PACKAGES, timeout=300)
    assert res.returncode == 0, res.stdout[-6000:] + res.stderr[-2000:]


def test_mypy_clean():
    """``mypy`` reports no error on either package (settings in pyproject.toml)."""
    res = _run("mypy", "--no-incremental", *PACKAGES, timeout=900)
    assert res.returncode == 0, res.stdout[-6000:] + res.stderr[-2000:]
