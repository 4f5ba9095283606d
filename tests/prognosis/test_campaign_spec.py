"""Tests of prognosis.campaign_spec: the campaign specification read from data.

A table of bad specifications with their exact one-line messages (file, key path, what
was expected), the checks against the model and the catalogue (naming both files), the
shipped specifications reproducing the main job's former built-in campaigns, lookup by
the model file's stem (renaming ``[model] name`` changes nothing), a user's own model
getting the main job from its own specification, and the CLI's exit 2 on a bad one.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import shutil
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from bg_core.io import DATA_DIR, MODEL_DIR, load_model
from prognosis.campaign import OperatingPoint
from prognosis.campaign_spec import (
    CampaignSpec,
    check_spec,
    generic_spec,
    load_campaign_spec,
    spec_for_model,
)
from prognosis.catalogue import load_catalogue
from prognosis.cli import main
from prognosis.exceptions import CampaignError

ROOT = Path(__file__).resolve().parents[2]
DC = MODEL_DIR / "dc_motor.toml"
EMU = MODEL_DIR / "emu_traction.toml"
TOP_KEYS = ("description, faults, load_parameter, scenarios, nominal_share, severity_levels, "
            "onset, double_faults, profiles, operating_points, window, calibration, noise, "
            "held_out, report")

BAD = [
    ("[other]\n", "other: unknown key; expected campaign"),
    ("", "campaign: missing; expected a [campaign] table"),
    ("[campaign]\nlenght = 1\n", f"campaign.lenght: unknown key; expected one of {TOP_KEYS}"),
    ('[campaign]\nload_parameter = "car.M_c"\n'
     '[[campaign.operating_points]]\nname = "a"\nprofile = "nominal"\n'
     '[[campaign.operating_points]]\nname = "b"\nprofile = "nominal"\nload_factor = -1\n',
     "campaign.operating_points[1].load_factor: expected a positive number, got -1"),
    ('[campaign]\nload_parameter = "car.M_c"\n'
     '[[campaign.operating_points]]\nname = "nominal"\nload_factor = "heavy"\n',
     "campaign.operating_points[0].load_factor: expected a positive number, got 'heavy'"),
    ('[campaign]\n[[campaign.operating_points]]\nname = "nominal"\nload_factor = 1.2\n',
     "campaign.operating_points[0].load_factor: expected 1 (the spec names no "
     "load_parameter), got 1.2"),
    ('[campaign]\n[[campaign.operating_points]]\nname = "up"\nprofile = "uphill"\n',
     "campaign.operating_points[0].profile: expected one of the profiles nominal, got "
     "'uphill'"),
    ('[campaign]\n[[campaign.operating_points]]\nprofile = "nominal"\n',
     "campaign.operating_points[0].name: missing; expected the operating point's name"),
    ('[campaign]\n[[campaign.operating_points]]\nname = "nominal"\nspeed = 3\n',
     "campaign.operating_points[0].speed: unknown key; expected one of name, profile, "
     "load_factor"),
    ('[campaign]\nprofiles = "x"\n', "campaign.profiles: expected a table, got 'x'"),
    ("[campaign.profiles]\nnominal = -2.0\n",
     "campaign.profiles.nominal: expected a number >= 0, got -2.0"),
    ("[campaign.window]\nduration = 0\n",
     "campaign.window.duration: expected a positive number, got 0"),
    ("[campaign.window]\nn_points = 1.5\n",
     "campaign.window.n_points: expected an integer >= 2, got 1.5"),
    ("[campaign.window]\nsettle = 0.6\n",
     "campaign.window.settle: expected a number in [0, 0.5) (the window length), got 0.6"),
    ("[campaign.window]\nn_points = 11\nsample_rate = 20\n",
     "campaign.window.sample_rate: give n_points or sample_rate, not both"),
    ("[campaign.window]\nlength = 1\n",
     "campaign.window.length: unknown key; expected one of duration, n_points, sample_rate, "
     "settle, method"),
    ("[campaign.window]\nmethod = \"rk4\"\n",
     "campaign.window.method: expected one of dopri5, rodas4, auto, got 'rk4'"),
    ("[campaign]\nnominal_share = 1\n",
     "campaign.nominal_share: expected a number in [0, 1), got 1"),
    ("[campaign]\nseverity_levels = true\n",
     "campaign.severity_levels: expected an integer >= 1, got true"),
    ("[campaign]\nscenarios = 5\n", "campaign.scenarios: expected an integer >= 10, got 5"),
    ("[campaign]\nonset = 0.5\n",
     "campaign.onset: expected a number in [0, 0.5) (the window length), got 0.5"),
    ('[campaign]\ndouble_faults = [["a"]]\n',
     "campaign.double_faults[0]: expected a pair of two different fault names, got an array"),
    ('[campaign]\ndouble_faults = "a,b"\n', "campaign.double_faults: expected an array, got 'a,b'"),
    ("[campaign.calibration]\nfalse_alarm = 0\n",
     "campaign.calibration.false_alarm: expected a number in (0, 1), got 0"),
    ("[campaign.calibration]\nmargin = 0.9\n",
     "campaign.calibration.margin: expected a number >= 1, got 0.9"),
    ("[campaign.noise.units]\nV = { share = 0.001, absolute = 1.0 }\n",
     "campaign.noise.units.V: expected one of share or absolute"),
    ("[campaign.noise.units]\nV = { relative = 0.001 }\n",
     "campaign.noise.units.V.relative: unknown key; expected one of share, absolute"),
    ("[campaign.noise.sensors]\ni_a = -1\n",
     "campaign.noise.sensors.i_a: expected a number >= 0, got -1"),
    ('[campaign.held_out]\nseverities = "all"\n',
     "campaign.held_out.severities: expected 'midpoints' or 'trained', got 'all'"),
    ('[campaign.held_out]\noperating_points = [{ name = "h", profile = "cruise" }]\n',
     "campaign.held_out.operating_points[0].profile: expected one of the profiles nominal, "
     "got 'cruise'"),
    ("[campaign.report]\nexample_components = [1]\n",
     "campaign.report.example_components[0]: expected a non-empty string, got 1"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_specs_have_exact_one_line_messages(tmp_path, text, message):
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(CampaignError) as info:
        load_campaign_spec(path)
    assert str(info.value) == f"{path}: {message}"


def test_unreadable_and_non_toml_files_are_one_line_errors(tmp_path):
    with pytest.raises(CampaignError, match=r"cannot read the campaign specification"):
        load_campaign_spec(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\n")
    with pytest.raises(CampaignError) as info:
        load_campaign_spec(bad)
    assert str(info.value).startswith(f"{bad}: not a TOML file (") and "\n" not in str(info.value)


def _spec(tmp_path: Path, text: str) -> CampaignSpec:
    path = tmp_path / "x.toml"
    path.write_text(textwrap.dedent(text))
    return load_campaign_spec(path)


def test_checks_against_the_model_and_catalogue_name_both_files(tmp_path):
    bg = load_model(DC)
    cat_path = DATA_DIR / "faults" / "dc_motor.toml"
    cat = load_catalogue(cat_path)
    f = tmp_path / "x.toml"
    cases = [
        ('[campaign]\nload_parameter = "car.M_c"\n',
         f"{f}: campaign.load_parameter: model {DC} has no parameter 'car.M_c'"),
        ("[campaign.noise.sensors]\nspeed = 0.1\n",
         f"{f}: campaign.noise.sensors.speed: model {DC} has no sensor 'speed'; expected one "
         f"of i_a, w"),
        ('[campaign]\ndouble_faults = [["armature_resistance", "gear_mesh"]]\n',
         f"{f}: campaign.double_faults[0]: fault 'gear_mesh' is not in the catalogue "
         f"{cat_path}"),
        ('[campaign.report]\nexample_components = ["wheel"]\n',
         f"{f}: campaign.report.example_components[0]: component 'wheel' is not in the "
         f"catalogue {cat_path}"),
    ]
    for text, message in cases:
        with pytest.raises(CampaignError) as info:
            check_spec(_spec(tmp_path, text), bg, DC, cat, cat_path)
        assert str(info.value) == message
    ok = _spec(tmp_path, '[campaign]\ndouble_faults = [["armature_resistance", '
                         '"bearing_friction"]]\n')
    assert check_spec(ok, bg, DC, cat, cat_path) is ok


def test_every_shipped_catalogue_has_a_specification_that_fits_it():
    for cat_path in sorted((DATA_DIR / "faults").glob("*.toml")):
        model = MODEL_DIR / cat_path.name
        spec = spec_for_model(model)
        assert spec.source == str(DATA_DIR / "campaigns" / cat_path.name)
        assert spec.faults == cat_path
        check_spec(spec, load_model(model), model, load_catalogue(cat_path), cat_path)


def test_emu_spec_reproduces_the_former_built_in_traction_campaign():
    spec = spec_for_model(EMU)
    assert dict(spec.profiles) == {"nominal": 0.0, "accelerating": 8.0,
                                   "field_weakening": 25.0, "cruise": 40.0}
    assert spec.load_parameter == "car.M_c"
    assert spec.operating_points == (
        OperatingPoint("accelerating", 1.0, "accelerating"),
        OperatingPoint("field_weakening", 1.1, "field_weakening"),
        OperatingPoint("cruise", 0.9, "cruise"))
    assert spec.held_out.operating_points == (
        OperatingPoint("accelerating_heavy", 1.15, "accelerating"),
        OperatingPoint("field_weakening_light", 0.95, "field_weakening"),
        OperatingPoint("cruise_rated", 1.0, "cruise"))
    assert spec.double_faults == (("stator_winding", "rotor_bars"),
                                  ("bearing_lubrication", "gear_mesh"),
                                  ("gear_mesh", "wheel_wear"),
                                  ("bearing_lubrication", "wheel_wear"))
    assert spec.report.example_components == ("wheel", "gearbox", "rotor")
    assert (spec.nominal_share, spec.severity_levels, spec.scenarios) == (0.15, 3, 12000)
    assert (spec.held_out.seed_offset, spec.held_out.severities,
            spec.held_out.scenario_share) == (1, "midpoints", 0.4)
    assert spec.needs_start_states


def test_dc_motor_spec_is_the_generic_one_written_out():
    spec = spec_for_model(DC)
    assert dataclasses.replace(spec, source="<generic>", faults=None) == generic_spec()
    assert not spec.needs_start_states


def test_a_model_without_a_spec_gets_the_generic_one(tmp_path):
    assert spec_for_model(tmp_path / "my_model.toml") == generic_spec()


def test_sample_rate_gives_the_points_and_the_noise_rule_applies_by_unit(tmp_path):
    spec = _spec(tmp_path, """
        [campaign.window]
        duration = 0.2
        sample_rate = 1000
        settle = 0.01
        [campaign.noise]
        share = 0.01
        units = { "rad/s" = { absolute = 0.1 } }
        sensors = { i_a = 0.25 }
        """)
    assert spec.window.n_points == 201
    rule = spec.noise
    assert rule.value("i_a", "A", 100.0) == 0.25  # explicit per sensor
    assert rule.value("w", "rad / s", 100.0) == 0.1  # by unit (spaces ignored)
    assert rule.value("u", "V", 123.0) == 1.23  # default share of the largest reading


def test_the_generic_noise_rule_is_the_former_default():
    from prognosis.evaluator import default_sensor_noise

    noise = default_sensor_noise(DC)
    assert noise["w"] == 0.05
    peak = float(noise["i_a"]) / 0.005
    assert noise["i_a"] == float(f"{0.005 * peak:.3g}") and noise["i_a"] > 0


def _renamed_copy(src: Path, folder: Path, new_name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = src.read_text()
    old = load_model(src).name
    assert f'name = "{old}"' in text
    dst = folder / src.name
    dst.write_text(text.replace(f'name = "{old}"', f'name = "{new_name}"', 1))
    return dst


def test_renamed_emu_model_keeps_its_load_parameter_and_profiles(tmp_path):
    from prognosis.evaluator import calibrate

    copy = _renamed_copy(EMU, tmp_path / "models", "my_drive")
    assert load_model(copy).name == "my_drive"
    assert spec_for_model(copy) == spec_for_model(EMU)
    cal = calibrate(copy, operating_points=[OperatingPoint("acc", 1.0, "accelerating")],
                    n_nominal=2, duration=0.05, n_points=51, settle=0.01)
    assert cal.model == "my_drive" and cal.load_parameter == "car.M_c"
    assert cal.profiles == {"accelerating": 8.0}


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_renaming_the_model_changes_nothing_in_the_main_job(capsys, tmp_path):
    copy = _renamed_copy(DC, tmp_path / "models", "my_motor")
    runs = {}
    for key, model in (("shipped", "dc_motor"), ("renamed", copy)):
        code, _, err = _run(capsys, "run", model, "--out", tmp_path / key, "--scenarios", "60",
                            "--workers", "0", "--no-progress")
        assert code == 0, err
        runs[key] = json.loads((tmp_path / key / "summary.json").read_text())
    from prognosis.campaign import load_campaign_results

    assert runs["renamed"]["model"] == "my_motor"
    for part in ("arrs", "sensors"):
        assert runs["renamed"][part] == runs["shipped"][part]
    for which in ("train", "test"):
        a, b = (load_campaign_results(tmp_path / key / "campaigns" / which).frame
                for key in ("renamed", "shipped"))
        pd.testing.assert_frame_equal(a, b, check_exact=True)  # the same campaigns
    # the same network and scores (inference sums in an order that may differ in the last
    # bit)
    assert runs["renamed"]["network"]["nodes"] == runs["shipped"]["network"]["nodes"]
    assert runs["renamed"]["accuracy"] == pytest.approx(runs["shipped"]["accuracy"],
                                                        rel=1e-12, abs=1e-15)


def test_a_users_own_model_gets_the_main_job_from_its_spec_file(capsys, tmp_path):
    user = tmp_path / "mine"
    user.mkdir()
    shutil.copy(DC, user / "motor_x.toml")
    shutil.copy(DATA_DIR / "faults" / "dc_motor.toml", user / "motor_x_faults.toml")
    text = (DATA_DIR / "campaigns" / "dc_motor.toml").read_text()
    text = text.replace('faults = "../faults/dc_motor.toml"', 'faults = "motor_x_faults.toml"')
    text = text.replace("duration = 0.5\nn_points = 501", "duration = 0.3\nn_points = 301")
    text = text.replace("severity_levels = 3", "severity_levels = 4")
    assert "motor_x_faults.toml" in text and "duration = 0.3" in text
    spec = user / "motor_x_campaign.toml"
    spec.write_text(text)
    out = tmp_path / "job"
    code, text_out, err = _run(capsys, "run", user / "motor_x.toml", "--spec", spec, "--out",
                               out, "--scenarios", "60", "--workers", "0", "--no-progress")
    assert code == 0, err
    assert "component probabilities" in text_out
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["example"]["posterior_faulty"]) == {"armature", "bearing", "sensor_w"}
    record = json.loads((out / "campaigns" / "train" / "campaign.json").read_text())
    text_record = json.dumps(record)
    assert '"duration": 0.3' in text_record and '"n_points": 301' in text_record
    # four trained severity levels, three held out between them
    from prognosis.campaign import load_campaign_results

    train = load_campaign_results(out / "campaigns" / "train").frame
    test = load_campaign_results(out / "campaigns" / "test").frame
    fault = train["fault"] == "armature_resistance"
    assert train.loc[fault, "severity"].round(9).nunique() == 4
    assert test.loc[test["fault"] == "armature_resistance", "severity"].round(9).nunique() == 3


@pytest.mark.parametrize("command", ["run", "campaign"])
def test_cli_bad_spec_exits_2_with_one_line_and_writes_nothing(capsys, tmp_path, command):
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign.window]\nduration = -1\n")
    extra = ["--faults", DATA_DIR / "faults" / "dc_motor.toml"] if command == "campaign" else []
    for spec, needle in ((bad, f"{bad}: campaign.window.duration: expected a positive "
                               f"number, got -1"),
                         (tmp_path / "none.toml", "--spec")):
        code, _, err = _run(capsys, command, "dc_motor", *extra, "--spec", spec, "--out",
                            tmp_path / "o", "--workers", "0")
        assert code == 2
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert needle in err
        assert not (tmp_path / "o").exists()


def test_cli_spec_that_does_not_fit_the_model_names_both_files(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nload_parameter = "car.M_c"\n')
    code, _, err = _run(capsys, "run", "dc_motor", "--spec", bad, "--out", tmp_path / "o")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(bad) in err and "dc_motor.toml" in err and "car.M_c" in err


#: Modules of the campaign machinery that must not know a model by name.
GENERIC = ["evaluator.py", "_model_setup.py", "_scenario_batch.py", "nominal_calibration.py",
           "calibration.py", "campaign_spec.py", "spec_values.py", "pipeline.py",
           "diagnosis_system.py", "cli/_campaign.py", "cli/_prognosis.py"]


@pytest.mark.parametrize("module", GENERIC)
def test_no_model_name_in_the_logic_of_generic_modules(module):
    """String constants outside docstrings, help texts and DEFAULT_MODEL name no model."""
    tree = ast.parse((ROOT / "prognosis" / module).read_text())
    allowed: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(
                body[0].value, ast.Constant):
            allowed.add(id(body[0].value))
        if isinstance(node, ast.keyword) and node.arg == "help":
            allowed |= {id(n) for n in ast.walk(node.value)}
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "DEFAULT_MODEL":
            allowed.add(id(node.value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(
                node) not in allowed:
            for name in ("emu_traction", "dc_motor", "car.M_c", "wheel", "gearbox"):
                assert name not in node.value, f"{module}:{node.lineno} names {name!r}"
