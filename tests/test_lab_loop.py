"""The lab's day rehearsed end to end: plan -> rehearse (a true robot in MuJoCo) -> extract -> calibrate.

The plan is made at the setup's nominal model; the rehearsal drives a true
robot whose joint offsets and tool frame differ from it; ``optcal extract``
reads the rehearsal's ROS 2 bag as it would a lab's recording; ``calibrate``
must then find the true offsets within 4 of its reported stds, with residuals
at the noise model.

The truth's offsets are the paper's Table II offsets scaled by a quarter:
with the full Table II offsets (q4 6.4 deg, q5 -8.4 deg) the true foot sits
45-90 mm from the planned one and the plan made at the nominal model does not
survive it (the rehearsal flags contacts and an iiwa branch change near a
wrist singularity): the rehearsal's purpose, but not a session to calibrate on.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import optcal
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


@pytest.mark.slow
def test_plan_rehearse_extract_calibrate_recovers_the_true_offsets(tmp_path):
    setup_text = EXAMPLE.read_text()
    setup = optcal.load_setup(EXAMPLE)
    plan_dir, truth = tmp_path / "plan", tmp_path / "truth.toml"
    truth.write_text(TRUTH)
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
    z = {}
    for joint, truth_deg in OFFSETS_DEG.items():
        i = setup.parameters.index(f"offset.{joint}")
        if result.std[i] > 0:  # q1 and q6 are held by the datum convention
            z[joint] = (np.rad2deg(result.x[i]) - truth_deg) / np.rad2deg(result.std[i])
    assert set(z) == {"q2", "q3", "q4", "q5"}
    assert all(abs(v) < 4.0 for v in z.values()), z
