"""Issue 24, must show: resume a session on the same bolt-up (next, plan --keep, a half-filled template).

Plan 12 poses, measure the first 8 (simulated on a robot whose base is 5 mm /
1° off the nominal), ask for 3 more: they stay on the session's iiwa branch,
their a1..a7 are the IK of the foot pose at the current estimate, their labels
follow the measured ones, and ``plan --check`` of the 11 passes.
"""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.files.measurement_file import read_poses
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session.resume import next_labels
from tests.fixture_cache import cached_folder
from tests.helpers import EXAMPLE

TRUTH = """[offsets_deg]
q2 = 0.3
q4 = 0.5
[base]
xyz_m = [0.953, 0.004, 0.547]
rpy_rad = [0.012, -1.5608, 0.008]
"""

pytestmark = pytest.mark.xdist_group("resume")  # its module fixture built once (--dist loadgroup)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory, pytestconfig):
    """The folder the commands wrote (kept between runs: tests/fixture_cache.py; no file names it)."""
    return cached_folder(pytestconfig, "test_resume.resumed", _resume, tmp_path_factory.mktemp("resume"))


def _resume(d):
    (d / "truth.toml").write_text(TRUTH)
    setup = str(EXAMPLE)
    assert main(["plan", "--setup", setup, "--poses", "12", "--pool", "800", "--out", str(d / "plan")]) == 0
    assert main(["simulate", "--setup", setup, "--plan", str(d / "plan" / "plan.csv"), "--truth",
                 str(d / "truth.toml"), "--out", str(d / "all.csv"), "--seed", "1"]) == 0
    lines = (d / "all.csv").read_text().splitlines()
    (d / "measured.csv").write_text("\n".join(lines[:9]) + "\n")  # the first 8 measured
    assert main(["next", "--setup", setup, "--data", str(d / "measured.csv"), "--out", str(d / "next"),
                 "--poses", "3", "--pool", "800"]) == 0


def _rows(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_next_stays_on_the_sessions_branch_with_new_labels(resumed):
    plan = json.loads((resumed / "plan" / "plan.json").read_text())["session"]
    nxt = json.loads((resumed / "next" / "next.json").read_text())
    assert nxt["session"]["measurer_branch"] == plan["measurer_branch"]
    assert "measured a1..a7" in " ".join(nxt["notes"])
    measured = [r["pose"] for r in _rows(resumed / "measured.csv")]
    new = [r["pose"] for r in _rows(resumed / "next" / "next.csv") if r.get("measure", "1") == "1"]
    assert len(new) == 3 and not set(new) & set(measured)
    assert new == ["9", "10", "11"]


def test_next_a1_a7_are_the_ik_of_the_foot_pose_at_the_estimate(resumed):
    from optcal.app.next_job import next_poses

    job = next_poses(EXAMPLE, resumed / "measured.csv", n_next=3, pool=800)
    setup, r = job.setup, job.calibration
    s = job.next.session
    T_wb, T_ft = r.frames()
    offsets = r.x[r.problem.parameters.group_indices("offset")]
    T_tcp_inv = np.linalg.inv(plan_settings(setup).T_flange_tcp)
    foot = T_wb @ fk(r.problem.chain_at(r.x), s.q_rad + offsets) @ T_ft @ T_tcp_inv
    flange = fk(setup.measurer, s.q_measurer_rad)
    np.testing.assert_allclose(flange[:, :3, 3], foot[:, :3, 3], atol=1e-6)  # [m]
    np.testing.assert_allclose(flange[:, :3, :3], foot[:, :3, :3], atol=1e-6)
    nominal = setup.base.T_nominal @ fk(setup.chain, s.q_rad) @ setup.tool.T_nominal @ T_tcp_inv
    assert np.linalg.norm(flange[:, :3, 3] - nominal[:, :3, 3], axis=1).min() > 2e-3  # not the nominal's


def test_plan_check_of_the_measured_and_the_next_poses_passes(resumed, capsys):
    cols = ["pose", "q1", "q2", "q3", "q4", "q5", "q6", "a1", "a2", "a3", "a4", "a5", "a6", "a7", "measure"]
    rows = [{**r, "measure": "1"} for r in _rows(resumed / "measured.csv")]
    rows += [{"measure": "1", **r} for r in _rows(resumed / "next" / "next.csv")]
    text = ",".join(cols) + "\n" + "\n".join(",".join(r[c] for c in cols) for r in rows) + "\n"
    (resumed / "eleven.csv").write_text(text)
    capsys.readouterr()
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(resumed / "eleven.csv")]) == 0, capsys.readouterr().err
    assert "11 poses" in capsys.readouterr().out


def test_a_half_filled_template_is_read_by_calibrate_next_and_keep(resumed, capsys):
    template = _rows(resumed / "plan" / "measurements_template.csv")
    measured = _rows(resumed / "all.csv")
    head = list(template[0])
    for row, m in zip(template[:8], measured[:8], strict=True):  # the lab measured the first 8
        row.update({c: m[c] for c in "xyzabc"})
    text = ",".join(head) + "\n" + "\n".join(",".join(r[c] for c in head) for r in template) + "\n"
    half = resumed / "half.csv"
    half.write_text(text)
    setup = str(EXAMPLE)
    assert main(["calibrate", "--setup", setup, "--data", str(half), "--out", str(resumed / "cal")]) in (0, 1)
    err = capsys.readouterr().err
    assert "4 row(s) not measured yet" in err and "9, 10, 11, 12" in err
    assert json.loads((resumed / "cal" / "calibration.json").read_text())["n_poses"] == 8
    assert main(["next", "--setup", setup, "--data", str(half), "--out", str(resumed / "n2"), "--poses", "2",
                 "--pool", "800"]) == 0
    assert "4 row(s) not measured yet" in capsys.readouterr().err
    assert main(["plan", "--setup", setup, "--keep", str(half), "--poses", "3", "--pool", "800", "--out",
                 str(resumed / "k")]) == 0
    kept = json.loads((resumed / "k" / "plan.json").read_text())["kept"]
    assert kept["n_poses"] == 8 and kept["measurer_branch_from"] == "measured a1..a7"
    labels = [r["pose"] for r in _rows(resumed / "k" / "plan.csv")]
    assert not set(labels) & {str(i) for i in range(1, 13)}  # never the labels of the template's rows


def test_new_labels_never_collide():
    assert next_labels(("1", "2", "7"), 3) == ("8", "9", "10")
    assert next_labels(("a", "b"), 2) == ("1", "2")
    assert next_labels(("3", "4.1", "x9"), 1) == ("4",)
    poses = read_poses(EXAMPLE.parent / "measurements.csv", ("q1", "q2", "q3", "q4", "q5", "q6"))
    assert not set(next_labels(poses.labels, 5)) & set(poses.labels)


def _radians_setup(folder):
    """The example setup with its measurements declared in metres and radians, and that measured file."""
    from optcal.files.measurement_file import measurements_text
    from optcal.files.measurement_format import MeasurementFormat

    setup = folder / "setup_rad.toml"
    setup.write_text(EXAMPLE.read_text() + '\n[measurements]\nlength_unit = "m"\nangle_unit = "rad"\n')
    poses = read_poses(folder / "measured.csv", ("q1", "q2", "q3", "q4", "q5", "q6"), True)
    data = folder / "measured_rad.csv"
    data.write_text(measurements_text(poses, MeasurementFormat(length_unit="m", angle_unit="rad")))
    return setup, data, poses


def test_keep_reads_a_measurement_file_as_calibrate_does(resumed):
    """[measurements] in metres and radians: the kept file is read with it (issue 29: --keep ignored it)."""
    from optcal.app.measured_input import read_measured
    from optcal.files.setup_file import read_setup_file

    setup_path, data, poses = _radians_setup(resumed)
    setup = read_setup_file(setup_path)
    for required in (False, True):  # plan --keep reads it unrequired, calibrate required: the same poses
        read, skipped = read_measured(data, setup, required)
        assert skipped == () and read.labels == poses.labels
        np.testing.assert_allclose(read.q_rad, poses.q_rad, atol=1e-12)
        np.testing.assert_allclose(read.T_world_tool, poses.T_world_tool, atol=1e-12)
    assert main(["plan", "--setup", str(setup_path), "--keep", str(data), "--poses", "3", "--pool", "800",
                 "--out", str(resumed / "k_rad")]) == 0
    assert json.loads((resumed / "k_rad" / "plan.json").read_text())["kept"]["n_poses"] == 8
