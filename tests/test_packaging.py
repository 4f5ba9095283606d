"""The wheel and the sdist: built from the checkout without network, the wheel installed
into a fresh virtual environment, and the installed ``prognosis`` run from another folder
on the shipped models, capsules and fault catalogues that the wheel carries."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"
#: Folders of the checkout that the build reads.
SOURCES = ("bg_core", "prognosis", "data")
#: The oldest setuptools that builds this project (build-system.requires).
SETUPTOOLS_MIN = (77,)


def _need_build_tools() -> None:
    """Fail (in CI) or skip (elsewhere) when the test extra's build tools are missing."""
    try:
        import setuptools
    except ImportError:
        version = None
    else:
        version = tuple(int(x) for x in setuptools.__version__.split(".")[:1])
    if version is None or version < SETUPTOOLS_MIN:
        msg = (f"building the wheel without network needs setuptools>={SETUPTOOLS_MIN[0]} in "
               f"this environment (found {version}); install the test extra: "
               "pip install -e '.[test]'")
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)


def _clean_env() -> dict[str, str]:
    """The environment for the installed package: no checkout on the path, no data override."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "BG_PROGNOSIS_DATA")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    env["PIP_NO_INDEX"] = "1"
    return env


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None,
         timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=env or _clean_env(),
                          capture_output=True, text=True, timeout=timeout)


def _data_files() -> list[str]:
    """The data tree, as paths relative to data/."""
    return sorted(str(p.relative_to(DATA)).replace(os.sep, "/") for p in DATA.rglob("*")
                  if p.is_file() and "__pycache__" not in p.parts)


def _package_modules() -> list[str]:
    """Every module file of the code packages, as a path inside the wheel."""
    return sorted(str(p.relative_to(ROOT)).replace(os.sep, "/")
                  for base in ("bg_core", "prognosis") for p in (ROOT / base).rglob("*.py")
                  if "__pycache__" not in p.parts)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """A copy of the files of the checkout that the build reads (no build debris in it)."""
    _need_build_tools()
    dst = tmp_path_factory.mktemp("source")
    for p in ROOT.iterdir():
        if p.is_file() and not p.name.startswith("."):
            shutil.copy2(p, dst / p.name)
    for name in SOURCES:
        shutil.copytree(ROOT / name, dst / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"))
    return dst


@pytest.fixture(scope="module")
def wheel(source, tmp_path_factory) -> Path:
    """The wheel, built with this environment's pip and setuptools, without network."""
    out = tmp_path_factory.mktemp("wheel")
    proc = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                 "--no-index", "-w", out, "."], cwd=source)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    wheels = sorted(out.glob("bg_prognosis-*.whl"))
    assert len(wheels) == 1, sorted(out.iterdir())
    return wheels[0]


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh virtual environment holding the wheel; the dependencies come from this one."""
    home = tmp_path_factory.mktemp("venv")
    proc = _run([sys.executable, "-m", "venv", "--without-pip", home], cwd=home)
    assert proc.returncode == 0, proc.stderr
    python = _bin(home, "python")
    # Install before the dependencies become visible, so that pip sees an empty environment
    # (and never this one's bg-prognosis).
    proc = _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps",
                 "--no-index", wheel], cwd=home)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    site = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                cwd=home).stdout.strip()
    outer = [p for p in dict.fromkeys(sys.path)
             if p and Path(p).is_dir() and Path(p).name in ("site-packages", "dist-packages")
             and not Path(p).resolve().is_relative_to(home.resolve())]
    assert outer, f"no site-packages folder on this interpreter's path: {sys.path}"
    (Path(site) / "_bg_prognosis_test_dependencies.pth").write_text("\n".join(outer) + "\n")
    return home


def _bin(home: Path, name: str) -> Path:
    scripts = home / ("Scripts" if os.name == "nt" else "bin")
    return scripts / (f"{name}.exe" if os.name == "nt" else name)


@pytest.fixture
def elsewhere(tmp_path) -> Path:
    """A working folder that is neither the checkout nor the environment."""
    work = tmp_path / "elsewhere"
    work.mkdir()
    return work


def test_the_wheel_carries_the_data_tree_and_every_module(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    data = _data_files()
    assert {"models/dc_motor.toml", "models/emu_traction.toml", "faults/dc_motor.toml",
            "capsules/gearbox.toml"} <= set(data)
    missing = [f for f in data if f"bg_core/_data/{f}" not in names]
    assert not missing, f"data files missing from {wheel.name}: {missing}"
    missing = [m for m in _package_modules() if m not in names]
    assert not missing, (f"modules missing from {wheel.name} (is their package listed in "
                         f"pyproject.toml [tool.setuptools] packages?): {missing}")
    assert "bg_core/py.typed" in names
    assert not [n for n in names if n.startswith(("data/", "tests/"))], sorted(names)[:10]
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "prognosis = prognosis.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_the_sdist_carries_the_data_tree(source, tmp_path):
    out = tmp_path / "sdist"
    code = ("import sys\nfrom setuptools import build_meta\n"
            "print(build_meta.build_sdist(sys.argv[1]))")
    proc = _run([sys.executable, "-c", code, out], cwd=source)
    assert proc.returncode == 0, proc.stderr
    archive = out / proc.stdout.strip().splitlines()[-1]
    with tarfile.open(archive) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    missing = [f for f in _data_files() if f"data/{f}" not in names]
    assert not missing, f"data files missing from {archive.name}: {missing}"
    assert "pyproject.toml" in names and "bg_core/resources.py" in names


def test_the_fresh_environment_imports_the_installed_package(venv, elsewhere):
    code = ("import json, bg_core, prognosis, bg_core.io as io\n"
            "print(json.dumps([bg_core.__file__, prognosis.__file__, str(io.DATA_DIR), "
            "str(io.MODEL_DIR), str(io.CAPSULE_DIR)]))")
    proc = _run([_bin(venv, "python"), "-c", code], cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    core, prog, data, models, capsules = (Path(p) for p in json.loads(proc.stdout))
    for p in (core, prog, data):
        assert p.resolve().is_relative_to(venv.resolve()), (p, venv)
        assert not p.resolve().is_relative_to(ROOT), p
    assert data == core.parent / "_data"
    assert models == data / "models" and capsules == data / "capsules"
    assert (models / "dc_motor.toml").is_file()


def test_the_installed_cli_checks_a_shipped_model_from_another_folder(venv, elsewhere):
    proc = _run([_bin(venv, "prognosis"), "check", "dc_motor", "--format", "json"],
                cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert (report["elements"], report["bonds"]) == (9, 8)
    assert sorted(report["states"]) == ["p_J_r", "p_L_a"]


def test_the_installed_cli_loads_the_shipped_capsules(venv, elsewhere):
    proc = _run([_bin(venv, "prognosis"), "check", "emu_traction", "--format", "json"],
                cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["elements"] > 20


def test_the_installed_cli_honours_the_data_override(venv, elsewhere, tmp_path):
    data = tmp_path / "mydata"
    (data / "models").mkdir(parents=True)
    (data / "models" / "mine.toml").write_text(
        'bonds = ["E -> R"]\n[elements]\nE = { type = "Se", effort = 1 }\n'
        'R = { type = "R", r = 2 }\n')
    env = _clean_env()
    env["BG_PROGNOSIS_DATA"] = str(data)
    proc = _run([_bin(venv, "prognosis"), "check", "mine", "--format", "json"], cwd=elsewhere,
                env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["elements"] == 2
    proc = _run([_bin(venv, "prognosis"), "check", "dc_motor"], cwd=elsewhere, env=env)
    assert proc.returncode == 2 and "shipped models: mine" in proc.stderr, proc.stderr


@pytest.mark.slow
def test_the_installed_cli_runs_the_main_job_from_another_folder(venv, elsewhere):
    proc = _run([_bin(venv, "prognosis"), "run", "dc_motor", "--out", "R", "--scenarios", "60",
                 "--workers", "0", "--no-progress"], cwd=elsewhere, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "component probabilities" in proc.stdout
    report = elsewhere / "R"
    for name in ("index.html", "README.md", "summary.json", "network.bif"):
        assert (report / name).is_file() and (report / name).stat().st_size > 0, name
    summary = json.loads((report / "summary.json").read_text())
    assert summary["model"] == "dc_motor"
    tables = sorted((report / "tables").glob("*.csv"))
    figures = sorted((report / "figures").glob("*.png"))
    assert tables and figures, sorted(report.rglob("*"))
    assert all(p.stat().st_size > 0 for p in tables + figures)


def test_a_zipped_package_without_the_override_is_a_clear_error(tmp_path):
    archive = tmp_path / "bg_core.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for p in (ROOT / "bg_core").rglob("*.py"):
            z.write(p, str(p.relative_to(ROOT)))
    env = _clean_env()
    env["PYTHONPATH"] = str(archive)
    code = "import bg_core.io as io; print(io.__file__, io.MODEL_DIR)"
    proc = _run([sys.executable, "-c", code], cwd=tmp_path, env=env)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("bg_core.exceptions.DataError: bg_core at "), proc.stderr
    assert "not a folder (a zip archive?)" in last and "BG_PROGNOSIS_DATA" in last, last
    env["BG_PROGNOSIS_DATA"] = str(DATA)
    proc = _run([sys.executable, "-c", code], cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    where, models = proc.stdout.split()
    assert where.startswith(str(archive)) and Path(models) == DATA / "models"
