"""The hostile-input catalogue, third round: one test per class of defect, not per case (issue 29).

Each test here sweeps its class (every job, every flag, every file a command reads) rather than
the one case that was reported; the one-line CLI cases are in ``test_hostile_input.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import optcal
from optcal.errors import ArgumentError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SETUP = str(EXAMPLES / "setup.toml")
MEAS = str(EXAMPLES / "measurements.csv")

# ---------------------------------------------------------------- the Python API: wrong types are ArgumentErrors

# every public job, with its file-like arguments: (name, call with one argument replaced, the argument)
_API = [
    ("calibrate", lambda v: optcal.calibrate(v, MEAS), "setup"),
    ("calibrate", lambda v: optcal.calibrate(SETUP, v), "data"),
    ("calibrate", lambda v: optcal.calibrate(SETUP, [MEAS, v]), "data"),
    ("score", lambda v: optcal.score(v, MEAS), "setup"),
    ("score", lambda v: optcal.score(SETUP, v), "data"),
    ("simulate", lambda v: optcal.simulate(SETUP, v, truth=str(EXAMPLES / "truth.toml")), "data"),
    ("simulate", lambda v: optcal.simulate(SETUP, str(EXAMPLES / "plan.csv"), truth=v), "truth"),
    ("plan", lambda v: optcal.plan(v, 5), "setup"),
    ("plan", lambda v: optcal.plan(SETUP, 5, test_poses=v, criterion="G"), "test_poses"),
    ("compare", lambda v: optcal.compare(v, CAL), "a"),
    ("compare", lambda v: optcal.compare(CAL, v), "b"),
    ("validate", lambda v: optcal.validate(v, CAL, MEAS), "setup"),
    ("validate", lambda v: optcal.validate(SETUP, v, MEAS), "calibration"),
    ("compensate", lambda v: optcal.compensate(SETUP, v, targets=str(EXAMPLES / "targets.csv")), "calibration"),
    ("compensate", lambda v: optcal.compensate(SETUP, CAL, targets=v), "targets"),
    ("compensate", lambda v: optcal.compensate(SETUP, CAL, trajectory=v), "trajectory"),
    ("extract", lambda v: optcal.extract(v, MEAS), "setup"),
    ("extract", lambda v: optcal.extract(SETUP, v), "recordings"),
    ("extract", lambda v: optcal.extract(SETUP, [v]), "recordings"),
    ("extract", lambda v: optcal.extract(SETUP, MEAS, plan=v), "plan"),
    ("rehearse", lambda v: optcal.rehearse(SETUP, v), "plan"),
    ("plan_iso9283", lambda v: optcal.plan_iso9283(v), "setup"),
    ("load_setup", lambda v: optcal.load_setup(v), "setup"),
]
_OPTIONAL = {"test_poses", "plan", "targets", "trajectory"}  # None: not given
_DOCUMENTS = {"a", "b", "calibration"}  # a dict is a calibration.json document (checked as one: a DataError)
CAL = optcal.calibrate(SETUP, MEAS).result  # a calibration in memory (the jobs take it where they take the file)


@pytest.mark.parametrize("value", [{}, None, 5, ""], ids=["dict", "None", "int", "empty"])
@pytest.mark.parametrize("job, call, argument", _API, ids=[f"{j}-{a}" for j, _, a in _API])
def test_a_job_given_the_wrong_type_for_a_file_raises_argumenterror_naming_it(job, call, argument, value):
    """The README's promise: a bad argument is an ``ArgumentError`` naming it, never a TypeError."""
    if (value is None and argument in _OPTIONAL) or (value == {} and argument in _DOCUMENTS):
        return
    with pytest.raises(ArgumentError) as err:
        call(value)
    assert err.value.argument == argument, err.value
    assert "must be" in err.value.rule and "got" in err.value.rule, err.value


# ---------------------------------------------------------------- output into a pipe its reader closed


@pytest.mark.parametrize(
    "argv",
    [["models"], ["calibrate", "--help"], ["calibrate", "--setup", SETUP, "--data", MEAS, "--out", "{out}"]],
    ids=["models", "help", "calibrate"],
)
def test_output_into_a_closed_pipe_is_dropped_quietly_with_the_commands_own_exit_code(argv, tmp_path):
    """``optcal ... | head -1``: the reader gone, the command still ends with its own code, no traceback, its
    files written."""
    argv = [a.replace("{out}", str(tmp_path / "out")) for a in argv]
    run = subprocess.Popen(
        [sys.executable, "-m", "optcal", *argv], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    run.stdout.close()  # the reader leaves before the first line
    err = run.stderr.read().decode()
    assert run.wait(timeout=120) == 0 and err == "", err
    if "--out" in argv:
        assert (tmp_path / "out" / "calibration.json").exists()
