"""optcal compare: two calibrations of one robot, same calibration or not."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest
from helpers import leg_setup, random_poses, truth_away

from optcal.app.cli import main
from optcal.app.compare_job import compare
from optcal.errors import DataError
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.results.calibration_comparison import compare_calibrations
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import simulate_measurements


def test_compare_flags_a_5_sigma_change_and_not_a_half_sigma_one():
    """Over 25 seeds, alpha = 0.01: offset.q4 changed by 5 sigma of the difference between two
    calibrations of the same poses is flagged (the chi-square test rejects and offset.q4 is named),
    by 0.5 sigma and by nothing it is not.

    The change moves q4 by k sigma along the difference's covariance column of q4 (the others by
    their regression on it): then q4's own z and the chi-square's noncentrality agree (k and k²),
    so "a k sigma change" means the same to both tests."""
    setup = leg_setup()
    truth = truth_away(setup)
    poses = random_poses(setup, 25, seed=1)
    # the difference's covariance: twice the Cramér-Rao covariance of these poses
    problem = build_problem(setup, simulate_measurements(setup, poses, truth, seed=0))
    ident = analyse_identifiability(problem)
    est = np.flatnonzero(ident.estimated)
    C = 2.0 * np.linalg.inv(problem.data_jacobian(problem.zero())[:, est].T @ problem.data_jacobian(problem.zero())[:, est])
    own = [k for k, i in enumerate(est) if problem.parameters[i].group == "offset"]
    joints = [problem.chain.joint_names.index(problem.parameters[est[k]].joint) for k in own]
    k4 = own[joints.index(3)]
    column = C[own, k4] / np.sqrt(C[k4, k4])  # a 1 sigma change of q4 and the others' regression on it

    def truth_moved(k_sigma):
        offsets = truth.offsets_rad.copy()
        offsets[joints] += k_sigma * column
        return dataclasses.replace(truth, offsets_rad=offsets)

    flagged = {5.0: 0, 0.5: 0, 0.0: 0}
    rejected = {5.0: 0, 0.5: 0, 0.0: 0}
    chi2_null = []
    n_seeds = 25
    for seed in range(n_seeds):
        m_a = simulate_measurements(setup, poses, truth, seed=2 * seed + 1)
        a = solve_calibration(setup, m_a, check_units=False).to_json()
        for k_sigma in flagged:
            m_b = simulate_measurements(setup, poses, truth_moved(k_sigma), seed=2 * seed + 2)
            c = compare_calibrations(a, solve_calibration(setup, m_b, check_units=False).to_json(), alpha=0.01)
            assert c.robot_test.covariance == "full"
            rejected[k_sigma] += not c.robot_test.same
            names = [p.name for p in c.differing("robot")]
            flagged[k_sigma] += "offset.q4" in names if k_sigma == 5.0 else bool(names)
            if k_sigma == 0.0:
                chi2_null.append(c.robot_test.chi2 / c.robot_test.dof)
    # 5 sigma: z ~ N(5, 1) against |z| > 3.02 (alpha / 4): about 0.98; chi2_4 at noncentrality 25: 0.93
    assert flagged[5.0] >= 20 and rejected[5.0] >= 19, (flagged, rejected)
    # 0.5 sigma and none: rates about 0.01 to 0.02 (alpha = 0.01)
    assert flagged[0.5] <= 2 and rejected[0.5] <= 2 and flagged[0.0] <= 2 and rejected[0.0] <= 2, (flagged, rejected)
    assert 0.6 < np.mean(chi2_null) < 1.4  # chi2 / dof under "same robot" averages 1


@pytest.fixture(scope="module")
def two_calibrations():
    setup = leg_setup()
    truth = truth_away(setup)
    poses = random_poses(setup, 25, seed=4)
    a = solve_calibration(setup, simulate_measurements(setup, poses, truth, seed=1)).to_json()
    b = solve_calibration(setup, simulate_measurements(setup, poses, truth, seed=2)).to_json()
    return a, b


def test_different_robots_or_parameter_sets_exit_2_naming_the_difference(two_calibrations, tmp_path, capsys):
    a, b = two_calibrations
    other = copy.deepcopy(b)
    other["robot"]["measurer"] = "iiwa 7"
    with pytest.raises(DataError, match=r"robot\.measurer is 'iiwa 14' in one and 'iiwa 7'"):
        compare_calibrations(a, other)
    lengths = copy.deepcopy(b)
    lengths["parameters"]["geom.q4.length"] = {"value": 0.1, "std": 0.05, "unit": "mm", "determined_by": "data"}
    with pytest.raises(DataError, match=r"only in B: geom\.q4\.length"):
        compare_calibrations(a, lengths)
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(other))
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 2
    assert "robot.measurer" in capsys.readouterr().err
    old = copy.deepcopy(a)
    del old["robot"]
    with pytest.raises(DataError, match="no 'robot' block"):
        compare_calibrations(old, b)


def test_compare_command_writes_compare_json(two_calibrations, tmp_path, capsys):
    a, b = two_calibrations
    (tmp_path / "A").mkdir()
    (tmp_path / "A" / "calibration.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    assert main(["compare", str(tmp_path / "A"), str(tmp_path / "b.json"), "--out", str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert "Same robot, same calibration" in out and "compare.json" in out
    doc = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert doc["schema"] == "optcal.compare/1"
    assert doc["robot_test"]["names"] == ["offset.q2", "offset.q3", "offset.q4", "offset.q5"]
    assert doc["frames_test"]["dof"] == 12
    q1 = next(p for p in doc["parameters"] if p["name"] == "offset.q1")
    assert q1["tested"] is False and "convention" in q1["reason"]
    assert main(["compare", str(tmp_path / "b.json"), str(tmp_path / "b.json"), "--alpha", "2"]) == 2


def test_differences_and_the_chi_square_by_hand(two_calibrations):
    a, b = two_calibrations
    c = compare_calibrations(a, b)
    names = list(c.robot_test.names)
    d = np.array([b["parameters"][n]["value"] - a["parameters"][n]["value"] for n in names])
    cov = []
    for doc in (a, b):
        idx = [doc["correlation"]["names"].index(n) for n in names]
        R = np.array(doc["correlation"]["matrix"])[np.ix_(idx, idx)]
        s = np.array([doc["parameters"][n]["std"] for n in names])
        cov.append(R * np.outer(s, s))
    np.testing.assert_allclose(c.robot_test.chi2, d @ np.linalg.solve(cov[0] + cov[1], d), rtol=1e-12)
    q4 = next(p for p in c.parameters if p.name == "offset.q4")
    s = np.hypot(a["parameters"]["offset.q4"]["std"], b["parameters"]["offset.q4"]["std"])
    np.testing.assert_allclose(q4.z, (b["parameters"]["offset.q4"]["value"] - a["parameters"]["offset.q4"]["value"]) / s)
    # without the correlation block the test falls back to the diagonal, and says so
    bare = copy.deepcopy(b)
    bare["correlation"] = {"names": [], "matrix": []}
    diag = compare_calibrations(a, bare)
    assert diag.robot_test.covariance == "diagonal"
    std = np.array([p.std_combined for p in diag.parameters if p.name in names])
    np.testing.assert_allclose(diag.robot_test.chi2, np.sum((d / std) ** 2), rtol=1e-12)


def test_compare_sessions_reports_frames_apart(two_calibrations):
    """A two-session calibration against a one-session one: the robot's parameters are compared,
    the per-session bases are listed as present in one only."""
    setup = leg_setup()
    one, other = truth_away(setup, seed=3), truth_away(setup, 40.0, 8.0, seed=4)
    truth = dataclasses.replace(
        one, session_frames={"day1": (one.T_world_base, one.T_foot_tool), "day2": (other.T_world_base, one.T_foot_tool)}
    )
    poses = dataclasses.replace(random_poses(setup, 30, seed=5), extra={"session": ["day1"] * 15 + ["day2"] * 15})
    two = solve_calibration(setup, simulate_measurements(setup, poses, truth, seed=3)).to_json()
    a, _ = two_calibrations
    c = compare(a, two)
    assert "base.day1.x" in c.comparison.only_in_b and "base.x" in c.comparison.only_in_a
    assert c.comparison.robot_test.dof == 4
    assert "Frame parameters in one calibration only" in c.summary()

