"""The command line, in-process: simulate -> calibrate, JSON schema, errors exit 2 with one line."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from optcal.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def measured(tmp_path):
    out = tmp_path / "m.csv"
    rc = main(
        [
            "simulate",
            "--setup",
            str(EXAMPLES / "setup.toml"),
            "--plan",
            str(EXAMPLES / "plan_corners.csv"),
            "--truth",
            str(EXAMPLES / "truth.toml"),
            "--out",
            str(out),
            "--seed",
            "3",
        ]
    )
    assert rc == 0
    return out


def test_simulate_then_calibrate_writes_the_documented_json(tmp_path, measured, capsys):
    rc = main(
        [
            "calibrate",
            "--setup",
            str(EXAMPLES / "setup.toml"),
            "--data",
            str(measured),
            "--out",
            str(tmp_path / "cal"),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "converged" in text and "offset.q1 ≡ base rotation about its own z (the q1 axis)" in text
    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert doc["schema"] == "optcal.calibration/2" and doc["method"] == "lm" and doc["converged"] is True
    assert doc["offsets"]["q1"] == {
        "value_deg": 0.0,
        "std_deg": None,
        "identifiable": False,
        "determined_by": "convention",
    }
    q4 = doc["offsets"]["q4"]
    assert (
        q4["identifiable"]
        and q4["determined_by"] == "data"
        and abs(q4["value_deg"] - 6.4) < 5 * q4["std_deg"]
    )
    assert doc["identifiability"]["n_parameters"] == 18 and doc["identifiability"]["rank"] == 16
    assert len(doc["identifiability"]["unidentifiable"]) == 2
    for frame in ("base", "tool"):
        assert set(doc[frame]) >= {"xyz_mm", "rpy_deg", "rotation_matrix", "std_xyz_mm", "std_rot_deg"}
        # files carry mm and deg; the matrix says the same rotation as the angles
        from optcal.files.units import rpy_rad_to_matrix

        np.testing.assert_allclose(
            rpy_rad_to_matrix(np.deg2rad(doc[frame]["rpy_deg"])), doc[frame]["rotation_matrix"], atol=1e-12
        )
        assert all(s is not None and s > 0 for s in doc[frame]["std_xyz_mm"] + doc[frame]["std_rot_deg"])
    after = doc["residuals"]["after"]["position_mm"]
    assert after["rms"] < doc["residuals"]["before"]["position_mm"]["rms"] and after["max"] < 1.0
    assert 0.1 < doc["noise_estimate"]["position_mm"] < 0.2
    names = doc["correlation"]["names"]
    assert len(names) == 16 and np.allclose(np.diag(doc["correlation"]["matrix"]), 1.0)


def test_too_few_poses_is_an_error_saying_how_many(tmp_path, measured, capsys):
    lines = measured.read_text().splitlines()
    few = tmp_path / "few.csv"
    few.write_text("\n".join(lines[:3]) + "\n")
    out = tmp_path / "cal"
    rc = main(["calibrate", "--setup", str(EXAMPLES / "setup.toml"), "--data", str(few), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "too few poses: 2 pose(s)" in err and "measure at least 3 poses" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("q1,q2,q3,q4,q5,q6,x,y\n1,2,3,4,5,6,7,8\n")
    out = tmp_path / "cal"
    rc = main(["calibrate", "--setup", str(EXAMPLES / "setup.toml"), "--data", str(bad), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("optcal: error: ") and "missing column(s) z" in err
    assert not out.exists()


def test_python_dash_m_runs_the_same_cli():
    proc = subprocess.run(
        [sys.executable, "-m", "optcal", "models"], capture_output=True, text=True, check=True
    )
    assert "ar601m-leg" in proc.stdout and "iiwa14" in proc.stdout


def test_demo_runs_the_whole_workflow(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    text = capsys.readouterr().out
    for stage in (
        "1. plan",
        "2. score",
        "3. calibrate",
        "4. with the datum",
        "summary: offsets",
        "time per stage",
    ):
        assert stage in text, stage
    for name in (
        "plan/plan.csv",
        "plan/plan.json",
        "plan/session.csv",
        "score/score.json",
        "lm/calibration.json",
        "two_step/calibration.json",
        "lm_with_datum/calibration.json",
        "lm_with_datum/offsets.csv",
        "lm_with_datum/calibrated.urdf",
        "lm/offsets.csv",
        "measurements.csv",
        "report.html",
    ):
        assert (tmp_path / "demo" / name).exists(), name
    # each folder holds one fit: its json, offsets and URDF agree (issue 16: nothing mixed up)
    for folder, method in (("lm", "lm"), ("two_step", "two-step"), ("lm_with_datum", "lm")):
        doc = json.loads((tmp_path / "demo" / folder / "calibration.json").read_text())
        assert doc["method"] == method
        offsets = (tmp_path / "demo" / folder / "offsets.csv").read_text().splitlines()[1:]
        for row in offsets:
            joint, value = row.split(",")[:2]
            assert float(value) == pytest.approx(doc["offsets"][joint]["value_deg"], abs=1e-12)
    page = (tmp_path / "demo" / "report.html").read_text()
    for heading in ("Every fit against the truth", "Plan: ", "Score of the plan", "Calibration (lm with datum)"):
        assert heading in page, heading
    doc = json.loads((tmp_path / "demo" / "lm_with_datum" / "calibration.json").read_text())
    for joint, true in (("q1", 1.0), ("q4", 6.4), ("q5", -8.4), ("q6", -1.2)):
        o = doc["offsets"][joint]
        assert o["std_deg"] is not None and abs(o["value_deg"] - true) < 4 * o["std_deg"], joint


def test_version_and_bare_optcal_print_and_exit_0(capsys):
    import optcal

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"optcal {optcal.__version__}"
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "usage: optcal" in out and "calibrate" in out and "exit codes" in out


@pytest.mark.parametrize("command", ["calibrate", "simulate", "plan", "score", "demo", "models"])
def test_every_subcommand_help_has_a_description_an_example_defaults_and_exit_codes(command, capsys):
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"optcal {command}" in out.split("example:")[1]
    assert "exit codes:" in out and "2  bad input" in out
    if command in ("plan", "score"):
        assert "(default 20000)" in " ".join(out.split())


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["score", "--pool", "0"], "--pool must be a whole number >= 1, got '0'"),
        (["plan", "--poses", "0"], "--poses must be a whole number >= 1, got '0'"),
        (["plan", "--poses", "5", "--seed", "-1"], "--seed must be a whole number >= 0, got '-1'"),
        (["score", "--add", "x"], "--add must be a whole number >= 0, got 'x'"),
        (["calibrate", "--holdout", "0.99"], None),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_argument_errors_are_one_line_exit_2(argv, expected, tmp_path, capsys):
    base = {"--setup": str(EXAMPLES / "setup.toml"), "--out": str(tmp_path / "o")}
    if argv[0] in ("score", "calibrate"):
        base["--data"] = str(EXAMPLES / "measurements.csv")
    if argv[0] == "plan" and "--poses" not in argv:
        base["--poses"] = "5"
    full = argv + [x for k, v in base.items() if k not in argv for x in (k, v)] if argv[0] != "frobnicate" else argv
    rc = main(full)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("optcal: error: ") and "Traceback" not in err
    if expected is not None:
        assert expected in err
    else:
        assert "--holdout" in err
    assert not (tmp_path / "o").exists()


def test_an_unexpected_error_is_one_line_exit_3_and_debug_shows_the_traceback(monkeypatch, capsys):
    import optcal.app.cli as cli
    import optcal.app.commands.demo_commands as demo_commands

    def boom(args):
        raise RuntimeError("something broke")

    monkeypatch.setattr(demo_commands, "_cmd_models", boom)
    assert cli.main(["models"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unexpected error: RuntimeError: something broke" in err and "report" in err
    assert cli.main(["models", "--debug"]) == 3
    assert "Traceback" in capsys.readouterr().err


def test_progress_names_each_step_and_is_silent_when_not_asked():
    import io

    from optcal.app.progress import Progress

    log = io.StringIO()
    p = Progress("plan", enabled=True, stream=log)
    for step in ("candidate pool: feasibility", "selection and bound"):
        p(step, 0, 2)
        p(step, 2, 2)
    assert [ln.split(" (")[0] for ln in log.getvalue().splitlines()] == [
        "plan: candidate pool: feasibility: done",
        "plan: selection and bound: done",
    ]
    quiet = io.StringIO()
    Progress("plan", stream=quiet)("selection and bound", 1, 1)  # not a terminal, not asked: silent
    assert quiet.getvalue() == ""
