"""The real dataset (TIAGo Pro right arm, Qualisys): calibrated on half its postures, validated on the other.

A first test on it (issue 27); the regression test comes with issue 29. The
cross-check is upstream's (FIGAROH's) own published fits of the same file.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

import optcal
from optcal.kinematics.chain import load_chain
from optcal.kinematics.forward_kinematics import fk
from tests.helpers import assert_only_chain_origins_changed

DATA = Path(__file__).parent / "data" / "tiago_pro"
CSV = DATA / "calibration_samples_20260805_1246.csv"
SHA256 = {
    "calibration_samples_20260805_1246.csv": "bd6bb49399d71e2b8c72a00527325914cac745571f142ac2316b65773dc26114",
    "tiago_pro_local.urdf": "c10875b219ef018685c128358403c036796aaa679539bb4c8f7d08b20abb163d",
    "LICENSE": "c71d239df91726fc519c6eb72d318ec65820627232b2f796219e87dcf35d0ab4",
}
# upstream's training fits on all 48 rows (its study, section 6): position rms [mm], orientation rms [deg]
UPSTREAM = {"registration": (19.78, 3.09), "offsets": (7.44, 1.87)}


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.asarray(v) ** 2)))


@pytest.fixture(scope="module")
def tiago():
    setup = optcal.load_setup(DATA / "setup.toml")
    poses = optcal.read_poses(CSV, setup.chain.joint_names, True, fmt=setup.measurements, prismatic=setup.chain.prismatic)
    return setup, poses


def test_the_copies_are_the_published_bytes():
    for name, digest in SHA256.items():
        assert hashlib.sha256((DATA / name).read_bytes()).hexdigest() == digest, name
    assert b"\r\n" in CSV.read_bytes()  # the CSV keeps its CRLF line ends


def test_the_setup_reads_the_source_format(tiago):
    setup, poses = tiago
    assert poses.n_poses == 48 and poses.has_orientation
    assert setup.chain.joint_names[0] == "torso_lift_joint" and setup.chain.prismatic.tolist() == [True] + [False] * 7
    assert setup.measurements.encoder_side == "link"
    # metres and radians as written: the first row's position is the file's first three numbers
    first = CSV.read_text().splitlines()[1].split(",")
    np.testing.assert_allclose(poses.T_world_tool[0, :3, 3], [float(v) for v in first[:3]], rtol=0, atol=0)


def test_fits_of_all_48_postures_match_upstreams(tiago):
    """Registration only (the nominal re-registered) and the offsets fit, against FIGAROH's published
    figures for the same file: within 5 % and 10 % (other parameterisations of the same models)."""
    setup, poses = tiago
    cal = optcal.calibrate(setup, poses)
    v = optcal.validate(setup, cal, poses).result
    before = v.case("nominal_reregistered").errors
    got = {
        "registration": (_rms(before.position_mm), _rms(before.orientation_deg)),
        "offsets": (_rms(cal.result.after.position_mm), _rms(cal.result.after.orientation_deg)),
    }
    for level, tol in (("registration", 0.05), ("offsets", 0.10)):
        np.testing.assert_allclose(got[level], UPSTREAM[level], rtol=tol, err_msg=level)


def test_calibrated_on_half_validated_on_the_other(tiago, tmp_path):
    """Odd data rows fit, even rows validate (the docs' table): on postures it has not seen the
    calibrated arm's error is under half the nominal's, and the 12 frame parameters re-registered
    on the validation half take it no further than the as-is model's (the robot's parameters hold)."""
    setup, poses = tiago
    fit, val = poses.subset(np.arange(0, 48, 2)), poses.subset(np.arange(1, 48, 2))
    cal = optcal.calibrate(setup, fit)
    assert cal.converged
    v = optcal.validate(setup, cal, val).result
    rr, as_is, before = (v.case(k).errors for k in ("calibrated_reregistered", "calibrated_as_is", "nominal_reregistered"))
    assert _rms(rr.position_mm) < 0.5 * _rms(before.position_mm)
    assert _rms(rr.orientation_deg) < 0.75 * _rms(before.orientation_deg)
    assert _rms(rr.position_mm) <= _rms(as_is.position_mm) < 1.2 * _rms(rr.position_mm)
    assert min(v.case(k).converged for k in ("calibrated_reregistered", "nominal_reregistered"))
    # the whole URDF, the arm's origins calibrated: everything else as written, pinocchio's FK the model's
    text = cal.files()["calibrated_full.urdf"]
    original = (DATA / "tiago_pro_local.urdf").read_text()
    assert assert_only_chain_origins_changed(original, text, setup.chain.joint_names) == 8
    path = tmp_path / "calibrated_full.urdf"
    path.write_text(text)
    chain = load_chain(path, setup.chain.base_link, setup.chain.tip_link)
    r = cal.result
    dq = r.x[r.problem.parameters.group_indices("offset")]
    expected = fk(r.problem.chain_at(r.x), val.q_rad + dq)
    np.testing.assert_allclose(np.stack([chain.fk_pinocchio(q) for q in val.q_rad]), expected, atol=1e-9)
