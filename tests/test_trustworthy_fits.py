"""Fits you can trust: noise from the data, geometry priors, an evaluation cap, the excitation
warning and a holdout table that records its split and convergence."""

import json
from pathlib import Path

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.errors import SetupError
from optcal.files.measurement_file import write_measurements
from optcal.files.pose_set import PoseSet
from optcal.results.holdout import holdout_validation
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import leg_setup, random_poses, truth_away

EXAMPLES_SETUP = Path(__file__).resolve().parents[1] / "examples" / "setup.toml"

TRUE_NOISE = {"position_mm": 0.5, "orientation_deg": 0.02}
GUESS = {"position_mm": 0.05, "orientation_deg": 0.002}  # ten times too small


def _measured(seed=0, n=34, outliers=()):
    truth_setup = leg_setup(noise=TRUE_NOISE)
    meas = simulate_measurements(
        truth_setup, random_poses(truth_setup, n, seed=7), truth_away(truth_setup), seed=seed
    )
    for i in outliers:
        meas.T_world_tool[i, :3, 3] += 0.010  # 10 mm off on each axis
    return meas


def test_with_a_too_small_noise_guess_the_outlier_test_flags_most_poses_unless_the_noise_comes_from_the_data():
    meas = _measured()
    guessed = solve_calibration(leg_setup(noise=GUESS), meas)
    assert np.count_nonzero(guessed.outliers.flagged) > meas.n_poses / 2
    estimated = solve_calibration(leg_setup(noise=GUESS), meas, noise_from_data=True)
    assert np.count_nonzero(estimated.outliers.flagged) <= 1
    info = estimated.to_json()["noise_from_data"]
    np.testing.assert_allclose(info["position_mm"], 0.5, rtol=0.25)
    np.testing.assert_allclose(info["orientation_deg"], 0.02, rtol=0.25)
    assert info["setup_noise_model"] == GUESS and "median absolute deviation" in info["method"]
    # the same through the setup key
    keyed = solve_calibration(leg_setup(noise={**GUESS, "estimate": True}), meas)
    np.testing.assert_allclose(keyed.x, estimated.x, rtol=0, atol=1e-12)
    # its stds are the ones the true noise model gives
    truthful = solve_calibration(leg_setup(noise=TRUE_NOISE), meas)
    np.testing.assert_allclose(estimated.std, truthful.std, rtol=0.3)


def test_noise_from_data_still_finds_gross_outliers_and_makes_huber_converge():
    meas = _measured(outliers=(3, 20))
    result = solve_calibration(leg_setup(noise=GUESS), meas, noise_from_data=True)
    assert set(np.flatnonzero(result.outliers.flagged)) == {3, 20}
    huber = solve_calibration(leg_setup(noise=GUESS), meas, noise_from_data=True, loss="huber")
    assert huber.converged


def test_errors_over_std_with_noise_from_data_are_standard_normal():
    setup = leg_setup(noise=GUESS)
    truth_setup = leg_setup(noise=TRUE_NOISE)
    truth = truth_away(truth_setup, mm=5.0, deg=1.0)
    poses = random_poses(setup, 40, seed=12)
    quiet = leg_setup(noise={"position_mm": 1e-9, "orientation_deg": 1e-9})
    x_true = solve_calibration(quiet, simulate_measurements(quiet, poses, truth), check_units=False).x
    z = []
    for seed in range(80):
        result = solve_calibration(
            setup,
            simulate_measurements(truth_setup, poses, truth, seed=seed),
            noise_from_data=True,
            check_units=False,
        )
        est = result.identifiability.estimated
        z.append((result.x[est] - x_true[est]) / result.std[est])
    pooled = np.sqrt(np.mean(np.array(z) ** 2))
    # stds from an estimated scale: a little wider than N(0, 1) (Student-like), never 10x off
    assert 0.85 <= pooled <= 1.2, pooled


def _unexcited(n=40, seed=5):
    """Poses where q3 moves over 1 % of its range (the issue's runaway case)."""
    setup = leg_setup()
    poses = random_poses(setup, n, seed=seed)
    q = poses.q_rad.copy()
    c = setup.chain
    mid = 0.5 * (c.lower_rad[2] + c.upper_rad[2])
    q[:, 2] = mid + 0.005 * (c.upper_rad[2] - c.lower_rad[2]) * np.linspace(-1, 1, n)
    return PoseSet(c.joint_names, q, labels=poses.labels)


def test_a_joint_too_little_excited_warns_before_lengths_and_full_with_the_fix():
    truth_setup = leg_setup()
    meas = simulate_measurements(truth_setup, _unexcited(), truth_away(truth_setup), seed=1)
    result = solve_calibration(leg_setup(model={"geometry": "full"}), meas)
    warned = [w for w in result.warnings if w.startswith("joint q3 moves over 1 %")]
    assert warned and "geometry_prior_mm" in warned[0] and 'geometry = "offsets"' in warned[0]
    assert not solve_calibration(leg_setup(), meas).warnings  # offsets only: nothing to warn
    # free, its geometry is barely determined (stds of millimetres); the priors keep it to their size
    free = result.to_json()["parameters"]
    assert max(free[f"geom.q3.{c}"]["std"] or 0 for c in ("x", "y", "z")) > 3.0
    held = solve_calibration(
        leg_setup(model={"geometry": "full", "geometry_prior_mm": 1.0, "geometry_prior_deg": 0.5}), meas
    )
    assert held.converged
    doc = held.to_json()["parameters"]
    for c in ("x", "y", "z", "rx", "ry", "rz"):
        p = doc[f"geom.q3.{c}"]
        assert p["prior_std"] == (1.0 if c in "xyz" else 0.5)
        assert p["std"] is None or p["std"] <= p["prior_std"] * (1 + 1e-9)
        assert abs(p["value"]) < 4 * p["prior_std"]


def test_max_evaluations_caps_the_solver_and_is_reported_as_not_converged():
    meas = _measured()
    capped = solve_calibration(leg_setup(noise=TRUE_NOISE), meas, max_evaluations=2)
    assert not capped.converged and capped.solver.n_evaluations <= 3
    keyed = solve_calibration(leg_setup(noise=TRUE_NOISE, model={"max_evaluations": 2}), meas)
    assert not keyed.converged
    with pytest.raises(SetupError, match=r"max_evaluations must be a whole number in \[1, 1000000\]"):
        leg_setup(model={"max_evaluations": 0})
    with pytest.raises(SetupError, match="geometry_prior_mm must be a finite number > 0"):
        leg_setup(model={"geometry_prior_mm": -1})


def test_holdout_records_the_split_and_does_not_rank_levels_that_did_not_converge():
    meas = _measured(n=40)
    table = holdout_validation(leg_setup(noise=TRUE_NOISE), meas, 0.25, seed=2).to_json()
    assert len(table["test_poses"]) == table["n_test"] == 10
    assert sorted(table["train_poses"] + table["test_poses"], key=int) == list(meas.labels)
    assert (
        all(row["converged"] for row in table["levels"].values()) and table["best_level"] in table["levels"]
    )
    capped = holdout_validation(leg_setup(noise=TRUE_NOISE), meas, 0.25, seed=2, max_evaluations=2).to_json()
    assert capped["not_ranked"] == ["offsets", "lengths", "full"] and capped["best_level"] is None


def test_cli_flags_noise_from_data_and_max_evaluations(tmp_path, capsys):
    from optcal.files.setup_file import read_setup_file

    setup = read_setup_file(EXAMPLES_SETUP)
    meas = simulate_measurements(setup, random_poses(setup, 30, seed=3), truth_away(setup), seed=0)
    write_measurements(tmp_path / "m.csv", meas)
    args = [
        "calibrate",
        "--setup",
        str(EXAMPLES_SETUP),
        "--data",
        str(tmp_path / "m.csv"),
        "--out",
        str(tmp_path / "o"),
    ]
    assert main([*args, "--noise-from-data", "--holdout", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "held-out poses:" in out and "converged" in out
    doc = json.loads((tmp_path / "o" / "calibration.json").read_text())
    assert doc["noise_from_data"]["position_mm"] > 0 and "test_poses" in doc["holdout"]
    assert main([*args, "--max-evaluations", "2"]) == 1  # not converged: exit code 1
