"""Where model files may reach: capsule references stay inside the capsule library and the
model's own folder (with its subfolders), names the file system refuses are one-line
errors, empty model files are errors, and shipped names come from the data folder."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bg_core.exceptions import ModelFileError
from bg_core.io import CAPSULE_DIR, load_model, loads_model
from bg_core.resources import DATA_DIR, MODEL_DIR, find_data_dir, shipped_models

ROOT = Path(__file__).resolve().parents[2]

#: A valid capsule: a series R-L on a 1-junction, reached through port ``p``.
RL = textwrap.dedent("""
    bonds = ["j -> R", "j -> L"]
    [model]
    name = "rl"
    [parameters]
    R = { value = 2.0, unit = "ohm" }
    L = { value = 0.5, unit = "H" }
    [elements]
    j = { type = "1" }
    R = { type = "R", r = "R" }
    L = { type = "I", i = "L" }
    [ports]
    p = "j"
""")


def _top(ref: str, *, key: str = "motor") -> str:
    """A model driving one capsule instance ``key`` from a voltage source."""
    return textwrap.dedent(f"""
        bonds = ["E -> {key}.p"]
        [elements]
        E = {{ type = "Se", effort = 1 }}
        [submodels.{key}]
        capsule = {ref}
    """)


@pytest.fixture
def folders(tmp_path):
    """A model folder and, beside it, a folder outside it holding a valid capsule."""
    model_dir = tmp_path / "project"
    outside = tmp_path / "elsewhere"
    model_dir.mkdir()
    outside.mkdir()
    (outside / "rl.toml").write_text(RL)
    return model_dir, outside


def _model(model_dir: Path, text: str, name: str = "top.toml") -> Path:
    path = model_dir / name
    path.write_text(text)
    return path


# -- capsules inside the allowed folders load --------------------------------------------

def test_capsules_in_the_model_folder_its_subfolders_and_the_library_load(folders):
    model_dir, _ = folders
    (model_dir / "rl.toml").write_text(RL)
    (model_dir / "parts").mkdir()
    (model_dir / "parts" / "rl2.toml").write_text(RL)
    (model_dir / "link.toml").symlink_to(model_dir / "parts" / "rl2.toml")
    for ref in ('"rl"', '"parts/rl2.toml"', f'"{model_dir / "parts" / "rl2.toml"}"',
                '"link.toml"', '"./parts/../rl.toml"'):
        bg = load_model(_model(model_dir, _top(ref)))
        assert set(bg.parameters) == {"motor.R", "motor.L"}, ref


def test_an_extra_library_folder_is_allowed(folders):
    model_dir, outside = folders
    bg = load_model(_model(model_dir, _top('"rl"')), library=[outside])
    assert "motor.R" in bg.parameters
    bg = load_model(_model(model_dir, _top(f'"{outside / "rl.toml"}"')), library=[outside])
    assert "motor.R" in bg.parameters


# -- references escaping them are one-line errors ----------------------------------------

def _escape_cases(model_dir: Path, outside: Path) -> list[tuple[str, str]]:
    (model_dir / "sub").mkdir()
    (model_dir / "sub" / "rl.toml").symlink_to(outside / "rl.toml")
    (model_dir / "linked").symlink_to(outside, target_is_directory=True)
    (model_dir / "rl_link.toml").symlink_to(outside / "rl.toml")
    return [
        ('"../elsewhere/rl.toml"', "relative path up and out"),
        (f'"{outside / "rl.toml"}"', "absolute path outside"),
        ('"../../../../../../../../etc/passwd"', "relative path to a system file"),
        ('"/etc/passwd"', "absolute system file"),
        ('"sub/rl.toml"', "file symlink in a subfolder"),
        ('"linked/rl.toml"', "folder symlink"),
        ('"rl_link"', "capsule name whose file is a symlink out"),
    ]


def test_capsule_references_escaping_the_allowed_folders_are_refused(folders):
    model_dir, outside = folders
    for ref, what in _escape_cases(model_dir, outside):
        path = _model(model_dir, _top(ref))
        with pytest.raises(ModelFileError) as info:
            load_model(path)
        msg = str(info.value)
        assert "\n" not in msg, what
        assert msg.startswith(f"{path}: submodel 'motor': capsule "), (what, msg)
        assert "outside the folders capsules may come from" in msg, (what, msg)
        assert "capsule library" in msg and "model's own folder" in msg, (what, msg)
        assert str(model_dir.resolve()) in msg and str(CAPSULE_DIR.resolve()) in msg, msg


def test_extends_escaping_the_allowed_folders_is_refused(folders):
    model_dir, _ = folders
    (model_dir / "rl_fast.toml").write_text(
        '[model]\nextends = "../elsewhere/rl.toml"\n[parameters]\nL = 0.1\n')
    path = _model(model_dir, _top('"rl_fast"'))
    with pytest.raises(ModelFileError, match=r"\[model\] extends: capsule "
                                             r"'\.\./elsewhere/rl\.toml' resolves to .*outside"):
        load_model(path)


def test_a_library_capsule_cannot_reach_out_either(folders, tmp_path):
    model_dir, outside = folders
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "pair.toml").write_text(textwrap.dedent("""
        bonds = ["j0 -> x.p"]
        [elements]
        j0 = { type = "0" }
        [submodels.x]
        capsule = "../elsewhere/rl.toml"
        [ports]
        p = "j0"
    """))
    with pytest.raises(ModelFileError, match=r"pair\.toml: submodel 'x': capsule .*outside"):
        load_model(_model(model_dir, _top('"pair"')), library=[lib])


def test_a_string_model_resolves_capsules_from_the_working_folder(folders, monkeypatch):
    model_dir, _ = folders
    (model_dir / "rl.toml").write_text(RL)
    monkeypatch.chdir(model_dir)
    assert "motor.R" in loads_model(_top('"rl"')).parameters
    with pytest.raises(ModelFileError, match=r"^<string>: submodel 'motor': capsule .*outside"):
        loads_model(_top('"../elsewhere/rl.toml"'))


@pytest.mark.parametrize("ref, needle", [
    ('"' + "x" * 300 + '"', r"capsule 'x{57}\.\.\.' \(300 characters\) cannot be looked up: "),
    ('"' + "y" * 300 + '.toml"', r"\(305 characters\) cannot be looked up: "),
    ('"a\\u0000b"', r"capsule 'a\\x00b': expected a name or a path, found a NUL character"),
    ('"loop"', r"capsule 'loop' cannot be looked up: .*(Symlink loop|levels of symbolic)"),
])
def test_names_the_file_system_refuses_are_one_line_errors(folders, ref, needle):
    model_dir, _ = folders
    (model_dir / "loop.toml").symlink_to(model_dir / "loop2.toml")
    (model_dir / "loop2.toml").symlink_to(model_dir / "loop.toml")
    path = _model(model_dir, _top(ref))
    with pytest.raises(ModelFileError, match=needle) as info:
        load_model(path)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(f"{path}: submodel 'motor': ")


# -- empty model files --------------------------------------------------------------------

@pytest.mark.parametrize("text, what", [
    ("", "the file holds nothing but whitespace or comments"),
    ("  \n\t\n", "the file holds nothing but whitespace or comments"),
    ("# a model, one day\n\n# still nothing\n", "the file holds nothing but whitespace or "
                                                 "comments"),
    ('[model]\nname = "nothing"\n', "no elements and no bonds"),
    ("bonds = []\n[elements]\n[parameters]\nR = 1.0\n", "no elements and no bonds"),
])
def test_an_empty_model_file_is_an_error_naming_it(tmp_path, text, what):
    path = tmp_path / "empty.toml"
    path.write_text(text)
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    assert str(info.value) == (f"{path}: empty model: {what} (expected an [elements] table "
                               "and a bonds list)")


def test_an_empty_model_text_is_an_error():
    with pytest.raises(ModelFileError, match=r"^<string>: empty model: the file holds nothing"):
        loads_model("")


def test_a_model_of_submodels_only_is_not_empty(folders):
    model_dir, _ = folders
    (model_dir / "rl.toml").write_text(RL)
    path = _model(model_dir, '[submodels.m]\ncapsule = "rl"\n')
    assert set(load_model(path).elements) == {"m.j", "m.R", "m.L"}


# -- the data folder ------------------------------------------------------------------------

def test_the_data_folder_is_the_override_else_the_checkout():
    assert find_data_dir({"BG_PROGNOSIS_DATA": "/srv/data"}) == Path("/srv/data")
    # an empty value does not count as set
    found = find_data_dir({"BG_PROGNOSIS_DATA": ""})
    assert (found / "models" / "dc_motor.toml").is_file()
    assert isinstance(DATA_DIR, Path) and isinstance(MODEL_DIR, Path)
    assert isinstance(CAPSULE_DIR, Path) and CAPSULE_DIR == DATA_DIR / "capsules"


def test_shipped_models_are_the_files_in_the_data_folder():
    assert shipped_models() == tuple(sorted(p.stem for p in MODEL_DIR.glob("*.toml")))
    assert {"dc_motor", "emu_traction"} <= set(shipped_models())


# -- through the command line ---------------------------------------------------------------

def _cli(*args: str, cwd: Path, data: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["BG_PROGNOSIS_DATA"] = str(data if data is not None else DATA_DIR)
    return subprocess.run([sys.executable, "-m", "prognosis", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def _assert_one_line_exit_2(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_cli_refuses_escaping_capsules_and_empty_models_in_one_line(folders):
    model_dir, outside = folders
    cases = {name: (ref, f"submodel 'motor': capsule {ref[1:-1]!r}")
             for name, ref in [("up.toml", '"../elsewhere/rl.toml"'),
                               ("abs.toml", '"/etc/passwd"'),
                               ("link.toml", '"rl_link"')]}
    (model_dir / "rl_link.toml").symlink_to(outside / "rl.toml")
    for name, (ref, needle) in cases.items():
        _model(model_dir, _top(ref), name)
        proc = _cli("check", name, cwd=model_dir)
        _assert_one_line_exit_2(proc, name, needle, "outside the folders capsules may come from")
    _model(model_dir, _top('"' + "x" * 300 + '"'), "long.toml")
    _assert_one_line_exit_2(_cli("check", "long.toml", cwd=model_dir), "long.toml",
                            "(300 characters) cannot be looked up")
    _model(model_dir, "# nothing yet\n", "empty.toml")
    _assert_one_line_exit_2(_cli("check", "empty.toml", cwd=model_dir), "empty.toml",
                            "empty model")


def test_cli_names_the_shipped_models_when_a_name_is_unknown(tmp_path):
    proc = _cli("check", "no_such_model", cwd=tmp_path)
    _assert_one_line_exit_2(proc, "no_such_model", "dc_motor", "emu_traction")
    # a name is looked up among the shipped files only, never as a path below them
    proc = _cli("check", "../models/dc_motor", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr


def test_cli_takes_shipped_names_from_the_data_folder_override(tmp_path):
    data = tmp_path / "data"
    (data / "models").mkdir(parents=True)
    (data / "capsules").mkdir()
    (data / "capsules" / "rl.toml").write_text(RL)
    (data / "models" / "mine.toml").write_text(_top('"rl"'))
    work = tmp_path / "work"
    work.mkdir()
    proc = _cli("check", "mine", "--format", "json", cwd=work, data=data)
    assert proc.returncode == 0, proc.stderr
    assert '"elements": 4' in proc.stdout
    proc = _cli("check", "dc_motor", cwd=work, data=data)
    _assert_one_line_exit_2(proc, "dc_motor", "mine")
