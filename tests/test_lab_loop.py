"""The lab's day rehearsed end to end: plan -> rehearse (a true robot in MuJoCo) -> extract -> calibrate.

The plan is made at the setup's nominal model; the rehearsal drives a true
robot whose joint offsets and tool frame differ from it; ``optcal extract``
reads the rehearsal's ROS 2 bag as it would a lab's recording; ``calibrate``
must then find the true offsets within 4 of its reported stds, with residuals
at the noise model.

Two truths. The paper's Table II offsets scaled by a quarter, on the demo setup
(no prior: q1 and q6 held by the datum convention). And the full Table II offsets
(q4 6.4 deg, q5 -8.4 deg: the true foot sits 45-90 mm from the planned one), on
the demo setup with the prior a lab expecting offsets of that size states
(``prior_std_deg`` 3 deg on every offset, the tool 3 mm and 0.5 deg per axis: Table
II and the tool offset lie within [plan] robust_k = 3 of its stds), so the plan
holds on every prior corner (:mod:`optcal.planners.pool.prior_corners`): the
rehearsal of the true robot then keeps clear, on its branch.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import optcal
from optcal.app.cli import main
from optcal.app.rehearse_job import rehearse_plan_folder
from tests.helpers import EXAMPLE

OFFSETS_DEG = {"q1": 0.25, "q2": -0.05, "q3": -0.075, "q4": 1.6, "q5": -2.1, "q6": -0.3}
TRUTH = (
    "[offsets_deg]\n"
    + "".join(f"{j} = {v}\n" for j, v in OFFSETS_DEG.items())
    + (
        "[base]\nxyz_m = [0.95, 0.0, 0.55]\nrpy_rad = [0.0, -1.5708, 0.0]\n"
        "[tool]\nxyz_m = [0.004, 0.005, 0.074]\nrpy_rad = [-0.017, 3.12, 0.017]\n"
    )
)


FULL_OFFSETS_DEG = {"q1": 1.0, "q2": -0.2, "q3": -0.3, "q4": 6.4, "q5": -8.4, "q6": -1.2}  # Table II
TOOL_ERROR = ([-4.0, 5.0, 6.0], [-0.98, -1.23, -0.98])  # TRUTH's tool in the nominal tool's axes [mm, deg]
PRIOR = (3.0, 3.0, 0.5)  # offsets [deg], tool xyz [mm], tool rotation [deg], 1 sigma each


def lab_setup_text() -> str:
    """The demo setup with the prior of a lab expecting Table II's offsets and a tool a few mm off."""
    off, mm, deg = PRIOR
    text = EXAMPLE.read_text().replace(
        "[tool]                 # nominal T_foot_tool: ankle frame -> iiwa tool frame\n",
        f"[tool]\nprior_std_xyz_mm = [{mm}, {mm}, {mm}]\nprior_std_rot_deg = [{deg}, {deg}, {deg}]\n",
    )
    return text + "\n[offsets]\nprior_std_deg = { " + ", ".join(f"{j} = {off}" for j in FULL_OFFSETS_DEG) + " }\n"


def truth_text(offsets_deg: dict[str, float]) -> str:
    return "[offsets_deg]\n" + "".join(f"{j} = {v}\n" for j, v in offsets_deg.items()) + TRUTH[TRUTH.index("[base]"):]


def _lab_loop(tmp_path, setup_text: str, offsets_deg: dict[str, float]):
    """Plan 12 poses, rehearse the true robot, extract its bag, calibrate: ``(setup, plan.json, rehearsal, result)``."""
    (tmp_path / "setup.toml").write_text(setup_text)
    setup = optcal.load_setup(tmp_path / "setup.toml")
    plan_dir, truth = tmp_path / "plan", tmp_path / "truth.toml"
    truth.write_text(truth_text(offsets_deg))
    optcal.plan(setup, 12, pool=4000, seed=0).write(plan_dir)

    bag = rehearse_plan_folder(
        setup, plan_dir, tmp_path / "rehearsal", truth=truth, seed=1, elbow_stiffness_Nm_rad=50.0
    )
    rehearsal = json.loads((tmp_path / "rehearsal" / "rehearsal.json").read_text())
    assert rehearsal["contacts"] == [], rehearsal["headline"]
    assert rehearsal["branch"]["kept"], rehearsal["branch"]

    # the [recording] table the rehearsal wrote, read by extract as a lab's setup would hold it
    lab_setup = tmp_path / "lab_setup.toml"
    lab_setup.write_text(setup_text + "\n" + (tmp_path / "rehearsal" / "recording.toml").read_text())
    extracted = optcal.extract(lab_setup, bag, plan=plan_dir)
    extracted.write(tmp_path / "extract")
    doc = json.loads((tmp_path / "extract" / "extract.json").read_text())
    assert doc["plan"]["missing"] == [], doc["plan"]
    assert abs(doc["clock_offset"]["offset_s"]) < 0.005

    result = optcal.calibrate(lab_setup, tmp_path / "extract" / "measurements.csv").result
    assert 0.5 < result.chi2_per_dof < 2.0
    plan_doc = json.loads((plan_dir / "plan.json").read_text())
    return setup, plan_doc, rehearsal, result


def _z(setup, result, offsets_deg: dict[str, float]) -> dict[str, float]:
    """(estimate - truth) / std of each offset the calibration gives a std (q1, q6 held by the datum: none)."""
    z = {}
    for joint, truth_deg in offsets_deg.items():
        i = setup.parameters.index(f"offset.{joint}")
        if result.std[i] > 0:
            z[joint] = (np.rad2deg(result.x[i]) - truth_deg) / np.rad2deg(result.std[i])
    return z


@pytest.mark.slow
def test_plan_rehearse_extract_calibrate_recovers_the_true_offsets(tmp_path):
    setup, _, _, result = _lab_loop(tmp_path, EXAMPLE.read_text(), OFFSETS_DEG)
    z = _z(setup, result, OFFSETS_DEG)
    assert set(z) == {"q2", "q3", "q4", "q5"}
    assert all(abs(v) < 4.0 for v in z.values()), z


@pytest.mark.slow
def test_a_plan_robust_to_the_prior_survives_table_ii_and_recovers_it(tmp_path):
    setup, plan_doc, rehearsal, result = _lab_loop(tmp_path, lab_setup_text(), FULL_OFFSETS_DEG)
    # the lab's prior covers the truth: every offset and tool error within robust_k of its std
    k = plan_doc["session"]["branch_margin"]["prior_corners"]["k"]
    assert k == 3.0 and plan_doc["session"]["branch_margin"]["prior_corners"]["n_corners"] >= 6
    assert max(abs(v) for v in FULL_OFFSETS_DEG.values()) <= k * PRIOR[0]
    assert np.abs(TOOL_ERROR[0]).max() <= k * PRIOR[1] and np.abs(TOOL_ERROR[1]).max() <= k * PRIOR[2]
    margin = plan_doc["session"]["branch_margin"]
    assert margin["least_at_prior_corners_deg"] >= margin["required_deg"] == 5.0
    assert rehearsal["limit_events"] == [] and rehearsal["verdict"] == "clear", rehearsal["headline"]
    # plan --check holds the list on the same corners, and passes it
    assert main(["plan", "--setup", str(tmp_path / "setup.toml"), "--check", str(tmp_path / "plan" / "plan.csv")]) == 0
    z = _z(setup, result, FULL_OFFSETS_DEG)
    assert set(z) == set(FULL_OFFSETS_DEG)  # q1 and q6 determined by the prior here
    assert all(abs(v) < 4.0 for v in z.values()), z
