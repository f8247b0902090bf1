"""Large data sets: the stacked (chunked) lm path against the dense one, the JSON/CSV split, the block reader."""

from __future__ import annotations

import csv
import dataclasses
import io
import json

import numpy as np
import pytest

import optcal.app as jobs
import optcal.files.csv_numbers as csv_numbers
import optcal.files.measurement_file as measurement_file
import optcal.identification.stacked_qr as stacked_qr
import optcal.results.calibration_result as calibration_result
import optcal.results.pose_residuals_file as pose_residuals_file
from optcal.app.cli import main
from optcal.errors import DataError
from optcal.files.measurement_file import parse_poses
from optcal.files.units import transform_to_xyz_rpy
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.stacked_qr import stacked_r
from optcal.solvers.calibration import solve_calibration
from optcal.solvers.covariance import finish_result
from optcal.solvers.lm import solve_lm
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import EXAMPLE, leg_setup, random_poses, truth_away


def _measured(setup, n: int, seed: int, orientation: bool = True):
    truth = truth_away(setup, mm=5.0, deg=1.0, seed=seed)
    return simulate_measurements(
        setup, random_poses(setup, n, seed=seed), truth, seed=seed, orientation=orientation
    )


def _with_base_priors():
    nominal = leg_setup()
    xyz, rpy = transform_to_xyz_rpy(truth_away(nominal, mm=5.0, deg=1.0, seed=2).T_world_base)
    base = {"xyz_m": xyz.tolist(), "rpy_rad": rpy.tolist()}
    return leg_setup(base={**base, "prior_std_xyz_mm": [0.05] * 3, "prior_std_rot_deg": [0.005] * 3})


def _two_sessions():
    """Two mountings of the base (200 poses each), one tool."""
    setup = leg_setup()
    a, b = (truth_away(setup, mm=5.0, deg=1.0, seed=s) for s in (2, 3))
    truth = dataclasses.replace(
        a, session_frames={"day1": (a.T_world_base, a.T_foot_tool), "day2": (b.T_world_base, a.T_foot_tool)}
    )
    poses = dataclasses.replace(random_poses(setup, 400, seed=2), extra={"session": ["day1"] * 200 + ["day2"] * 200})
    return setup, simulate_measurements(setup, poses, truth, seed=2)


def _loaded_compliant_joints():
    """Joint compliances with a wrench at the tool on every pose (issue 18's model)."""
    setup = leg_setup(model={"compliance": True})
    rng = np.random.default_rng(5)
    wrench = np.concatenate([rng.normal(0, 20.0, (400, 3)), rng.normal(0, 3.0, (400, 3))], axis=1)
    poses = dataclasses.replace(random_poses(setup, 400, seed=2), wrench=wrench)
    truth = dataclasses.replace(
        truth_away(setup, mm=5.0, deg=1.0, seed=2), compliance=np.array([1.0, 2.0, 1.5, 1.0, 3.0, 2.0]) * 1e-4
    )
    return setup, simulate_measurements(setup, poses, truth, seed=2)


def _case(make, orientation=True):
    def build():
        setup = make()
        return setup, _measured(setup, 400, seed=2, orientation=orientation)

    return build


CASES = {
    "full pose": _case(leg_setup),
    "priors on the base": _case(_with_base_priors),
    "position only": _case(leg_setup, orientation=False),
    "two sessions": _two_sessions,
    "wrenches and joint compliance": _loaded_compliant_joints,
}


@pytest.mark.parametrize("case", CASES)
def test_stacked_lm_agrees_with_dense_minpack(case, monkeypatch):
    setup, measured = CASES[case]()
    problem = build_problem(setup, measured)
    ident = analyse_identifiability(problem)
    dense = solve_lm(problem, ident, stacked=False)
    # chunks of 64 poses: the R factor really is accumulated over several blocks
    monkeypatch.setattr(stacked_qr, "CHUNK_POSES", 64)
    stacked = solve_lm(problem, ident, stacked=True)
    assert dense.converged and stacked.converged, stacked.solver.message
    est = ident.estimated
    assert est.sum() >= 10
    # estimates: each solve is within its final Gauss-Newton step of the optimum (MINPACK's
    # ftol stop leaves up to ~4e-6 std here, the stacked solve < 1e-7), so they agree to that
    gap = dense.solver.final_step_over_std + stacked.solver.final_step_over_std + 1e-9
    assert gap < 1e-4
    np.testing.assert_array_less(np.abs(stacked.x - dense.x)[est], 2 * gap * dense.std[est])
    # at points this close the stds and outlier statistics agree to the linearisation's change
    np.testing.assert_allclose(stacked.std, dense.std, rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(stacked.chi2_per_dof, dense.chi2_per_dof, rtol=1e-9)
    np.testing.assert_allclose(stacked.outliers.statistic, dense.outliers.statistic, rtol=1e-5)
    np.testing.assert_array_equal(stacked.outliers.flagged, dense.outliers.flagged)
    # at the same point the stacked covariance, stds, chi2 and outlier test are the dense ones
    same = finish_result(problem, ident, stacked.x, problem.zero(), "lm", 1, "", 0, 0, stacked=False)
    np.testing.assert_allclose(stacked.std, same.std, rtol=1e-9, equal_nan=True)
    scale = np.nanmax(np.abs(same.covariance))
    np.testing.assert_allclose(
        stacked.covariance, same.covariance, rtol=1e-9, atol=1e-12 * scale, equal_nan=True
    )
    np.testing.assert_allclose(stacked.chi2_per_dof, same.chi2_per_dof, rtol=1e-12)
    np.testing.assert_allclose(stacked.noise_position_mm, same.noise_position_mm, rtol=1e-12)
    np.testing.assert_allclose(stacked.outliers.statistic, same.outliers.statistic, rtol=1e-9)
    np.testing.assert_allclose(stacked.outliers.p_value, same.outliers.p_value, rtol=1e-8, atol=1e-300)
    np.testing.assert_allclose(stacked.solver.final_step_over_std, same.solver.final_step_over_std, atol=1e-7)
    np.testing.assert_allclose(stacked.after.position_mm, same.after.position_mm, rtol=1e-12)
    assert stacked.solver.final_step_over_std < 1e-3


def test_stacked_r_is_the_r_factor_of_the_whole_regression():
    setup = _with_base_priors()
    problem = build_problem(setup, _measured(setup, 150, seed=4))
    x = np.linspace(-1e-3, 1e-3, problem.n_parameters)
    est = np.arange(2, problem.n_parameters)
    R = stacked_r(problem, x, est, chunk_poses=37)
    A = np.column_stack([problem.jacobian(x)[:, est], problem.residual(x)])
    # R^T R = A^T A (Gram matrices agree), and |r|^2 is the last diagonal entry's square sum
    np.testing.assert_allclose(R.T @ R, A.T @ A, rtol=1e-10, atol=1e-10 * np.abs(A.T @ A).max())
    np.testing.assert_allclose(R[:, -1] @ R[:, -1], problem.residual(x) @ problem.residual(x), rtol=1e-12)
    np.testing.assert_allclose(np.tril(R, -1), 0.0, atol=0.0)


def test_the_threshold_chooses_the_path_and_identifiability_agrees(monkeypatch):
    setup = leg_setup()
    poses = _measured(setup, 300, seed=6)
    dense = solve_calibration(setup, poses)
    ident_dense = dense.identifiability
    monkeypatch.setattr(stacked_qr, "DENSE_MAX_ROWS", 100)  # 300 full poses = 1800 rows: "large"
    assert stacked_qr.is_large(dense.problem)
    large = solve_calibration(setup, poses)
    assert large.solver.message.startswith(("Gauss-Newton step", "relative decrease")), large.solver.message
    assert not dense.solver.message.startswith("Gauss-Newton step")
    assert large.identifiability.rank == ident_dense.rank
    assert large.identifiability.determined_by == ident_dense.determined_by
    assert large.identifiability.unidentifiable == ident_dense.unidentifiable
    assert large.identifiability.datum_of == ident_dense.datum_of
    np.testing.assert_allclose(large.identifiability.singular_values, ident_dense.singular_values, rtol=1e-9)
    est = ident_dense.estimated
    gap = dense.solver.final_step_over_std + large.solver.final_step_over_std + 1e-9
    np.testing.assert_array_less(np.abs(large.x - dense.x)[est], 2 * gap * dense.std[est])
    np.testing.assert_allclose(large.std, dense.std, rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(large.after.position_mm, dense.after.position_mm, atol=1e-6)  # mm


def test_per_pose_arrays_move_to_a_csv_above_the_threshold(monkeypatch, tmp_path):
    setup = leg_setup()
    poses = _measured(setup, 60, seed=7)
    small = jobs.calibrate(setup, poses)
    files = small.files()
    assert "pose_residuals.csv" not in files
    doc = json.loads(files["calibration.json"])
    assert len(doc["pose_residuals_after"]["position_mm"]) == 60
    assert len(doc["outlier_test"]["statistic_per_pose"]) == 60

    monkeypatch.setattr(calibration_result, "JSON_MAX_POSES", 59)
    big = jobs.calibrate(setup, poses)
    files = big.files()
    doc = json.loads(files["calibration.json"])
    ref = doc["pose_residuals_after"]
    assert ref == {
        "file": "pose_residuals.csv",
        "n_poses": 60,
        "columns": ["pose", "position_mm", "orientation_deg"],
    }
    assert doc["outlier_test"]["statistic_per_pose"]["file"] == "pose_residuals.csv"
    rows = list(csv.DictReader(io.StringIO(files["pose_residuals.csv"])))
    assert [r["pose"] for r in rows] == list(big.result.problem.pose_labels)
    # the CSV's numbers are the JSON's numbers (round-trip exact)
    got = {
        k: np.array([float(r[k]) for r in rows])
        for k in ("position_mm", "orientation_deg", "outlier_statistic")
    }
    np.testing.assert_array_equal(got["position_mm"], small.result.after.position_mm)
    np.testing.assert_array_equal(got["orientation_deg"], small.result.after.orientation_deg)
    np.testing.assert_array_equal(got["outlier_statistic"], small.result.outliers.statistic)
    np.testing.assert_array_equal([float(r["outlier_p_value"]) for r in rows], small.result.outliers.p_value)
    # the command writes it beside the JSON
    data = measurement_file.write_measurements(tmp_path / "m.csv", poses)
    assert main(
        ["calibrate", "--setup", str(EXAMPLE), "--data", str(data), "--out", str(tmp_path / "cal")]
    ) in (0, 1)
    assert sorted(p.name for p in (tmp_path / "cal").iterdir() if not p.name.startswith(".")) == [
        "calibrated.urdf",
        "calibrated_full.urdf",
        "calibration.json",
        "controller_offsets.yaml",
        "offsets.csv",
        "pose_residuals.csv",
    ]


def test_pose_labels_with_commas_are_quoted_in_the_csv(monkeypatch):
    import dataclasses

    setup = leg_setup()
    poses = _measured(setup, 30, seed=8)
    poses = dataclasses.replace(poses, labels=tuple(f'p,{i} "x"' for i in range(30)))
    monkeypatch.setattr(calibration_result, "JSON_MAX_POSES", 10)
    text = jobs.calibrate(setup, poses).files()["pose_residuals.csv"]
    assert [r["pose"] for r in csv.DictReader(io.StringIO(text))] == list(poses.labels)


def test_the_csv_of_plain_labels_is_what_the_csv_writer_writes(monkeypatch):
    setup = leg_setup()
    poses = _measured(setup, 30, seed=8)
    poses = dataclasses.replace(poses, labels=tuple(f"p {i}'" for i in range(30)))  # nothing to quote
    monkeypatch.setattr(calibration_result, "JSON_MAX_POSES", 10)
    monkeypatch.setattr(pose_residuals_file, "CSV_BLOCK", 7)  # several blocks
    r = jobs.calibrate(setup, poses).result
    text = r.pose_residuals_csv()
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["pose", "position_mm", "orientation_deg", "outlier_statistic", "outlier_p_value"])
    rows = zip(r.after.position_mm, r.after.orientation_deg, r.outliers.statistic, r.outliers.p_value, strict=True)
    writer.writerows((label, *map(repr, map(float, row))) for label, row in zip(poses.labels, rows, strict=True))
    assert text == out.getvalue()


def _file(rows: int) -> str:
    lines = ["q1,q2,q3,q4,q5,q6,x,y,z"]
    lines += [
        f"{i % 7},{i % 5},-{i % 3},{10 + i % 11},{i % 4},1.5e0,{700 + i},{i * 0.5},{900 - i}"
        for i in range(rows)
    ]
    return "\n".join(lines) + "\n"


def test_block_reader_reads_what_the_cell_reader_reads(monkeypatch):
    names = [f"q{k}" for k in range(1, 7)]
    text = _file(23)
    whole = parse_poses(text, names)
    monkeypatch.setattr(measurement_file, "BLOCK_ROWS", 5)
    blocks = parse_poses(text, names)
    np.testing.assert_array_equal(blocks.q_rad, whole.q_rad)
    np.testing.assert_array_equal(blocks.T_world_tool, whole.T_world_tool)
    assert blocks.labels == whole.labels
    np.testing.assert_allclose(blocks.q_rad[3], np.deg2rad([3, 3, -0.0, 13, 3, 1.5]), rtol=1e-15)
    # CRLF line ends and blank lines, split a few characters at a time: the same rows and line numbers
    monkeypatch.setattr(csv_numbers, "_SPLIT_CHARS", 16)
    crlf = text.replace("\n", "\r\n").replace("\r\n1,", "\r\n\r\n1,")
    again = parse_poses(crlf, names)
    np.testing.assert_array_equal(again.q_rad, whole.q_rad)
    reference = crlf.splitlines()
    assert [reference[int(n) - 1] for n in again.labels] == [ln for ln in reference[1:] if ln.strip()]
    with pytest.raises(DataError, match=r"f.csv:2: row has 8 fields but the header has 9"):
        parse_poses(crlf.replace(",900", "", 1), names, source="f.csv")


@pytest.mark.parametrize(
    ("bad_cells", "message"),
    [
        ({(12, 8): "abc", (17, 0): "1_5"}, ":14: column 'z' holds 'abc', not a number"),
        ({(12, 3): "1_5"}, ":14: column 'q4' holds '1_5', not a number"),
        ({(19, 2): "1e999"}, ":21: column 'q3' is 1e999; every value must be finite"),
        ({(6, 7): "nan", (6, 1): "x"}, ":8: column 'q2' holds 'x', not a number"),
    ],
)
def test_block_reader_names_the_first_bad_cell(monkeypatch, bad_cells, message):
    names = [f"q{k}" for k in range(1, 7)]
    rows = _file(23).splitlines()
    for (r, c), cell in bad_cells.items():
        fields = rows[r + 1].split(",")
        fields[c] = cell
        rows[r + 1] = ",".join(fields)
    monkeypatch.setattr(measurement_file, "BLOCK_ROWS", 5)
    with pytest.raises(DataError, match=message.replace("(", r"\(")):
        parse_poses("\n".join(rows) + "\n", names, source="f.csv")
