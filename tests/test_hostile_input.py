"""Hostile input, one case per line: exit 2, one stderr line naming the fix, no traceback, nothing written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from optcal.app.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SETUP = (EXAMPLES / "setup.toml").read_text()
TRUTH = (EXAMPLES / "truth.toml").read_text()


def _setup_with(tmp: Path, old: str, new: str) -> str:
    assert old in SETUP
    p = tmp / "setup.toml"
    p.write_text(SETUP.replace(old, new))
    return str(p)


def _append(tmp: Path, text: str) -> str:
    p = tmp / "setup.toml"
    p.write_text(SETUP + "\n" + text)
    return str(p)


def _truth_with(tmp: Path, text: str) -> str:
    p = tmp / "truth.toml"
    p.write_text(text)
    return str(p)


def _calibrate(setup: str, data: str | None = None) -> list[str]:
    return ["calibrate", "--setup", setup, "--data", data or str(EXAMPLES / "measurements.csv")]


def _loop(tmp: Path) -> str:
    a, b = tmp / "a.csv", tmp / "b.csv"
    a.symlink_to(b)
    b.symlink_to(a)
    return str(a)


def _not_utf8(tmp: Path) -> str:
    p = tmp / "setup.toml"
    p.write_bytes(SETUP.encode("utf-8") + b"\n# \xff\xfe latin-1 \xe9\n")
    return str(p)


MEAS = (EXAMPLES / "measurements.csv").read_text().splitlines()


def _data(tmp: Path, lines: list[str]) -> str:
    p = tmp / "data.csv"
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def _cell(line: str, col: int, value: str) -> str:
    cells = line.split(",")
    cells[col] = value
    return ",".join(cells)


def _drop_column(lines: list[str], name: str) -> list[str]:
    k = lines[0].split(",").index(name)
    return [",".join(c for j, c in enumerate(line.split(",")) if j != k) for line in lines]


def _bad_urdf(tmp: Path) -> str:
    (tmp / "arm.urdf").write_text(
        '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/>'
        '<child link="b"/><axis xyz="0 0 1"/></joint></robot>'
    )
    p = tmp / "setup.toml"
    p.write_text('robot = { urdf = "arm.urdf", base_link = "a", tip_link = "b" }\n')
    return str(p)


CASES = {
    "a URDF the parser refuses": (
        lambda t: _calibrate(_bad_urdf(t)),
        "cannot be parsed as URDF (Joint [j] is of type REVOLUTE but it does not specify limits",
    ),
    "--out a name too long": (
        lambda t: [*_calibrate(str(EXAMPLES / "setup.toml")), "--out", str(t / ("o" * 300))],
        "too long",
    ),
    "a number with an underscore": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, [MEAS[0], _cell(MEAS[1], 2, "1_5"), *MEAS[2:]])),
        "holds '1_5', not a number",
    ),
    "a 200 kB field": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, [MEAS[0], _cell(MEAS[1], 8, "9" * 200_000), *MEAS[2:]])),
        "not a readable CSV file (field larger than field limit",
    ),
    "a file without z": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, _drop_column(MEAS, "z"))),
        "missing column(s) z; found: pose, q1",
    ),
    "a joint reading of 1e300 degrees": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, [MEAS[0], _cell(MEAS[1], 2, "1e300"), *MEAS[2:]])),
        "q2 = 1.745e+298 (SI) is beyond ±1e5 deg",
    ),
    "duplicated rows": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, [*MEAS, MEAS[5], MEAS[9]])),
        "are identical rows (joints and measurement): copies",
    ),
    "limits given as text": (
        lambda t: _calibrate(_setup_with(t, "q4 = [0, 120]", 'q4 = ["0", "120"]')),
        "limits_deg.q4 must be a list of 2 numbers (not text or true/false)",
    ),
    "a frame given as booleans": (
        lambda t: _calibrate(_setup_with(t, "xyz_m = [0.95, 0.0, 0.55]", "xyz_m = [false, false, true]")),
        "[base] xyz_m must be a list of 3 numbers",
    ),
    "limits of a billion degrees": (
        lambda t: _calibrate(_setup_with(t, "q1 = [-30, 30]", "q1 = [-1e9, 1e9]")),
        "limits_deg.q1 must lie within ±3600",
    ),
    "home pose outside the limits": (
        lambda t: _calibrate(_append(t, "[plan]\nhome_deg = { q4 = 150 }\n")),
        "[plan] home_deg.q4 = 150 is outside the joint limits [0, 120] deg",
    ),
    "a noise of a kilometre": (
        lambda t: _calibrate(_setup_with(t, "position_mm = 0.15", "position_mm = 1e9")),
        "[noise] position_mm must be at most 1000",
    ),
    "an unknown key": (
        lambda t: _calibrate(_append(t, "[plan]\nclearence_mm = 20\n")),
        "unknown key 'clearence_mm' in [plan]; valid keys:",
    ),
    "setup not UTF-8": (lambda t: _calibrate(_not_utf8(t)), "is not UTF-8 text"),
    "data is a folder": (lambda t: _calibrate(str(EXAMPLES / "setup.toml"), str(t)), "is a folder"),
    "data is a link loop": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _loop(t)),
        "loop of symbolic links",
    ),
    "a 300-character file name": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), str(t / ("x" * 300 + ".csv"))),
        "too long",
    ),
    "truth offsets as a number": (
        lambda t: [
            "simulate", "--setup", str(EXAMPLES / "setup.toml"), "--plan", str(EXAMPLES / "plan.csv"),
            "--truth", _truth_with(t, "offsets_deg = 5\n"), "--out", str(t / "out" / "m.csv"),
        ],
        "[offsets_deg] must be a table",
    ),
    "a NaN in a truth frame": (
        lambda t: [
            "simulate", "--setup", str(EXAMPLES / "setup.toml"), "--plan", str(EXAMPLES / "plan.csv"),
            "--truth", _truth_with(t, TRUTH.replace("xyz_m = [0.958, -0.006, 0.552]", "xyz_m = [nan, 0, 0.5]")),
            "--out", str(t / "out" / "m.csv"),
        ],
        "[base] xyz_m must be finite numbers",
    ),
    "a pool of 1e12 candidates": (
        lambda t: ["score", "--setup", str(EXAMPLES / "setup.toml"), "--data", str(EXAMPLES / "plan.csv"),
                   "--pool", "1000000000000"],
        "--pool must be between 1 and",
    ),
    "--out an existing file": (
        lambda t: (t / "file").write_text("keep") and [
            *_calibrate(str(EXAMPLES / "setup.toml")), "--out", str(t / "file")
        ],
        "is not a folder",
    ),
}


# ---------------------------------------------------------------- third round (issue 29): the cases of each class

ROOT = EXAMPLES.parent
_CALIBRATION: dict = {}


def _calibration(tmp: Path, edit=None, name: str = "cal.json") -> str:
    """A calibration.json of the examples' measurements (computed once), edited, written into ``tmp``."""
    import copy
    import json

    import optcal

    if not _CALIBRATION:
        _CALIBRATION["doc"] = optcal.calibrate(str(EXAMPLES / "setup.toml"), str(EXAMPLES / "measurements.csv")).to_json()
    doc = copy.deepcopy(_CALIBRATION["doc"])
    if edit:
        edit(doc)
    (tmp / name).write_text(json.dumps(doc))
    return str(tmp / name)


def _quaternions(tmp: Path) -> list[str]:
    rows = [MEAS[0].replace(",a,b,c", ",qw,qx,qy,qz")]
    rows += [",".join(r.split(",")[:10] + (["0", "0", "0", "0"] if k == 3 else ["1", "0", "0", "0"])) for k, r in enumerate(MEAS[1:])]
    return _calibrate(_append(tmp, '[measurements]\norientation = "quaternion"\n'), _data(tmp, rows))


def _prismatic(tmp: Path, joints: str) -> str:
    p = tmp / "setup.toml"
    urdf = ROOT / "tests" / "data" / "prismatic_arm.urdf"
    p.write_text(f'robot = {{ urdf = "{urdf}", base_link = "base_link", tip_link = "tip" }}\n[joints]\n{joints}\n')
    return str(p)


def _nan_trajectory(tmp: Path) -> str:
    text = (ROOT / "tests" / "data" / "rehearsal_session" / "leg_trajectory.yaml").read_text()
    (tmp / "traj.yaml").write_text(text.replace("[0.48869219055841223,", "[.nan,", 1))
    return str(tmp / "traj.yaml")


def _nan_value(doc):
    doc["parameters"]["offset.q4"]["value"] = float("nan")


def _impossible_correlation(doc):
    doc["correlation"]["matrix"][1][2] = doc["correlation"]["matrix"][2][1] = 1.5


def _all_fixed() -> str:
    text = SETUP.replace("# prior_std_xyz_mm = [0.05, 0.05, 0.05]", "prior_std_xyz_mm = [0, 0, 0]")
    text = text.replace("# prior_std_rot_deg = [0.005, 0.005, 0.005]", "prior_std_rot_deg = [0, 0, 0]")
    text = text.replace("rpy_rad = [0.0, 3.14159, 0.0]", "rpy_rad = [0.0, 3.14159, 0.0]\nprior_std_xyz_mm = [0, 0, 0]\nprior_std_rot_deg = [0, 0, 0]")
    return text + "\n[offsets]\nprior_std_deg = { q1 = 0, q2 = 0, q3 = 0, q4 = 0, q5 = 0, q6 = 0 }\n"


def _metres(tmp: Path) -> str:
    """The first 12 measured rows with x, y, z in metres (the setup says mm)."""
    rows = []
    for line in MEAS[1:13]:
        cells = line.split(",")
        cells[7:10] = [repr(float(c) / 1000) for c in cells[7:10]]
        rows.append(",".join(cells))
    return _data(tmp, [MEAS[0], *rows])


def _plan_with_nan(tmp: Path) -> str:
    """The rehearsal plan folder with a2 of session.csv's fourth waypoint NaN."""
    import shutil

    folder = tmp / "plan"
    shutil.copytree(ROOT / "tests/data/rehearsal_session", folder)
    lines = (folder / "session.csv").read_text().splitlines()
    k = lines[0].split(",").index("a2")
    cells = lines[4].split(",")
    cells[k] = "nan"
    lines[4] = ",".join(cells)
    (folder / "session.csv").write_text("\n".join(lines) + "\n")
    return str(folder)


def _written(tmp: Path, name: str, text: str) -> str:
    (tmp / name).write_text(text)
    return str(tmp / name)


CASES.update({
    "a quaternion of zeros": (_quaternions, ":5: columns qw, qx, qy, qz hold [0, 0, 0, 0], of norm 0: not a unit quaternion"),
    "--max-evaluations above 2^31": (
        lambda t: [*_calibrate(str(EXAMPLES / "setup.toml")), "--max-evaluations", str(2**32)],
        "--max-evaluations must be a whole number in [1, 1000000]",
    ),
    "--monte-carlo of a billion": (
        lambda t: ["score", "--setup", str(EXAMPLES / "setup.toml"), "--data", str(EXAMPLES / "plan.csv"), "--monte-carlo", "1000000000"],
        "--monte-carlo must be at most 10000",
    ),
    "two quantities from one column": (
        lambda t: _calibrate(_append(t, '[measurements]\ncolumns = { x = "x", y = "x" }\n')),
        "[measurements] columns reads the file's column 'x' as both x and y",
    ),
    "rpy columns under kuka_abc": (
        lambda t: _calibrate(_append(t, '[measurements]\ncolumns = { roll = "a", pitch = "b", yaw = "c" }\n')),
        "maps 'roll', an orientation column of 'rpy', but orientation = 'kuka_abc'",
    ),
    "limits_deg on a prismatic joint": (
        lambda t: _calibrate(_prismatic(t, "limits_deg = { torso_lift = [0, 300] }")),
        "limits_deg.torso_lift: torso_lift is prismatic; give it in limits_mm",
    ),
    "degenerate poses": (
        lambda t: _calibrate(str(EXAMPLES / "setup.toml"), _data(t, MEAS[:6])),
        "degenerate poses: 5 poses determine 13 of the 16 parameter directions",
    ),
    "a setup that fixes everything": (
        lambda t: _calibrate(_written(t, "setup.toml", _all_fixed())),
        "nothing to estimate: the setup fixes every parameter",
    ),
    "the TIAGo file declared in mm": (
        lambda t: [
            "calibrate", "--setup", _written(t, "setup.toml", (ROOT / "tests/data/tiago_pro/setup.toml").read_text()
                                             .replace('length_unit = "m"', 'length_unit = "mm"').replace(
                                                 '"tiago_pro_local.urdf"', f'"{ROOT}/tests/data/tiago_pro/tiago_pro_local.urdf"')),
            "--data", str(ROOT / "tests/data/tiago_pro/calibration_samples_20260805_1246.csv"),
        ],
        'the file\'s lengths are in m; set [measurements] length_unit = "m"',
    ),
    "compare a NaN value": (
        lambda t: ["compare", _calibration(t), _calibration(t, _nan_value, "b.json")],
        "parameters.offset.q4.value is nan, not a finite number",
    ),
    "compare an impossible correlation": (
        lambda t: ["compare", _calibration(t), _calibration(t, _impossible_correlation, "b.json")],
        "correlation.matrix has entries beyond ±1",
    ),
    "compare a calibration with itself": (
        lambda t: ["compare", _calibration(t), _calibration(t, None, "b.json")],
        "are calibrations of the same 64 measured poses: not independent",
    ),
    "--cycles without --iso9283": (
        lambda t: ["plan", "--setup", str(EXAMPLES / "setup.toml"), "--poses", "5", "--cycles", "3"],
        "--cycles does not apply without --iso9283",
    ),
    "--poses with --iso9283": (
        lambda t: ["plan", "--setup", str(EXAMPLES / "setup.toml"), "--iso9283", "--poses", "5"],
        "--poses does not apply with --iso9283",
    ),
    "a trajectory with a NaN": (
        lambda t: ["compensate", "--setup", str(EXAMPLES / "setup.toml"), "--calibration", _calibration(t),
                   "--trajectory", _nan_trajectory(t)],
        "point 1 of the joint trajectory has positions nan for joint q1",
    ),
    "validate a file in metres declared mm": (
        lambda t: ["validate", "--setup", str(EXAMPLES / "setup.toml"), "--calibration", _calibration(t),
                   "--data", _metres(t)],
        'the file\'s lengths are in m; set [measurements] length_unit = "m"',
    ),
    "compensate targets in metres declared mm": (
        lambda t: ["compensate", "--setup", str(EXAMPLES / "setup.toml"), "--calibration", _calibration(t),
                   "--targets", _metres(t)],
        'the file\'s lengths are in m; set [measurements] length_unit = "m"',
    ),
    "validate on copies of one pose": (
        lambda t: ["validate", "--setup", str(EXAMPLES / "setup.toml"), "--calibration", _calibration(t),
                   "--data", _data(t, [MEAS[0], MEAS[1], "2" + MEAS[1][1:], "3" + MEAS[1][1:]])],
        "poses 1 and 2 are identical rows (joints and measurement; 2 copied row(s) in all)",
    ),
    "a NaN measurer joint in session.csv": (
        lambda t: ["rehearse", "--setup", str(ROOT / "tests/data/rehearsal_session/setup.toml"), "--plan",
                   _plan_with_nan(t), "--no-recording", "--unchecked"],
        "session.csv:5: column 'a2' is nan; every value must be finite",
    ),
    "a trajectory that starts before its start": (
        lambda t: ["compensate", "--setup", str(EXAMPLES / "setup.toml"), "--calibration", _calibration(t),
                   "--trajectory", _written(t, "traj.yaml", (ROOT / "tests/data/rehearsal_session/leg_trajectory.yaml")
                                            .read_text().replace("{sec: 0, nanosec: 0}", "{sec: -1, nanosec: 0}", 1))],
        "point 1 of the joint trajectory is at -1 s, before the start",
    ),
    "an elbow stiffness the engine cannot take": (
        lambda t: ["rehearse", "--setup", str(ROOT / "tests/data/rehearsal_session/setup.toml"), "--plan",
                   str(ROOT / "tests/data/rehearsal_session"), "--no-recording", "--elbow-stiffness", "200000"],
        "the rehearsal's simulation went unstable",
    ),
})


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, capsys):
    make, expected = CASES[case]
    argv = make(tmp_path)
    if "--out" not in argv:
        argv = [*argv, "--out", str(tmp_path / "out")]
    before = sorted(os.listdir(tmp_path))
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("optcal: error: ") and "Traceback" not in err, err
    assert expected in err, err
    assert sorted(os.listdir(tmp_path)) == before  # nothing written, nothing removed


def test_the_calibrated_urdf_is_written_by_an_xml_writer_and_refuses_markup_in_names(tmp_path):
    import dataclasses
    import xml.etree.ElementTree as ET

    import numpy as np

    from optcal.errors import ModelError
    from optcal.results.calibrated_model import calibrated_urdf
    from tests.helpers import leg_setup

    chain = leg_setup().chain
    odd_file = dataclasses.replace(chain, urdf_path=tmp_path / 'a--b&c"d.urdf')
    text = calibrated_urdf(odd_file, np.eye(4), np.eye(4), np.zeros(6))
    robot = ET.fromstring(text)  # valid XML although the file name holds -- & "
    assert robot.tag == "robot" and len(robot.findall("joint")) == 8  # world_to_base, six joints, tip_to_tool
    assert not robot.findall(".//gazebo")
    evil = dataclasses.replace(chain, tip_link='ankle"/><gazebo><plugin filename="x.so"/></gazebo><link name="y')
    with pytest.raises(ModelError, match="cannot be written into the calibrated URDF"):
        calibrated_urdf(evil, np.eye(4), np.eye(4), np.zeros(6))


def test_duplicates_are_accepted_when_asked_and_score_diagnoses_data_too_few_to_calibrate(tmp_path, capsys):
    data = _data(tmp_path, [*MEAS, MEAS[5]])
    rc = main([*_calibrate(str(EXAMPLES / "setup.toml"), data), "--out", str(tmp_path / "c"), "--allow-duplicates"])
    assert rc == 0
    few = _data(tmp_path, MEAS[:4])  # three measured corners: degenerate to calibrate, not to score
    rc = main(["score", "--setup", str(EXAMPLES / "setup.toml"), "--data", few, "--out", str(tmp_path / "s")])
    out = capsys.readouterr().out
    assert rc == 0 and "not calibrated (degenerate poses: 3 poses" in out and "Not identifiable from these poses" in out


def test_joints_named_like_measurement_columns_are_refused_with_the_fix():
    from optcal.errors import DataError
    from optcal.files.measurement_file import parse_poses

    with pytest.raises(DataError, match=r'joint\(s\) a have the names of measurement columns.*columns = \{ a = '):
        parse_poses("pose,a,q2\n1,0,0\n", ("a", "q2"))
