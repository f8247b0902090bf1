"""The real dataset (TIAGo Pro right arm, Qualisys): the regression test (issues 27, 29).

In the source's own format: offsets and full geometry on all 48 postures against
upstream's (FIGAROH's) published fits of the same file, the directions the data
cannot determine named, the held-out figures, and every figure of
``docs/real-data.md`` recomputed and compared with its tables.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

import optcal
from optcal.errors import ConventionError
from optcal.files.setup_file import with_geometry
from optcal.kinematics.chain import load_chain
from optcal.kinematics.forward_kinematics import fk
from tests.helpers import assert_only_chain_origins_changed

pytestmark = pytest.mark.xdist_group("tiago_pro")  # its module fixture built once (--dist loadgroup)

DATA = Path(__file__).parent / "data" / "tiago_pro"
CSV = DATA / "calibration_samples_20260805_1246.csv"
SHA256 = {
    "calibration_samples_20260805_1246.csv": "bd6bb49399d71e2b8c72a00527325914cac745571f142ac2316b65773dc26114",
    "tiago_pro_local.urdf": "c10875b219ef018685c128358403c036796aaa679539bb4c8f7d08b20abb163d",
    "LICENSE": "c71d239df91726fc519c6eb72d318ec65820627232b2f796219e87dcf35d0ab4",
}
# upstream's training fits on all 48 rows (its study, section 6): position rms [mm], orientation rms [deg]
UPSTREAM = {"registration": (19.78, 3.09), "offsets": (7.44, 1.87), "full": (6.69, 1.81)}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "real-data.md"
LEVELS = ("offsets", "lengths", "full")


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


@pytest.fixture(scope="module")
def halves(tiago):
    """Each level fitted on the odd data rows and validated on the even ones: level -> (calibration, validation)."""
    setup, poses = tiago
    fit, val = poses.subset(np.arange(0, 48, 2)), poses.subset(np.arange(1, 48, 2))
    out = {}
    for level in LEVELS:
        s = with_geometry(setup, level)
        cal = optcal.calibrate(s, fit)
        out[level] = (cal, optcal.validate(s, cal, val).result)
    return out


def test_calibrated_on_half_validated_on_the_other(tiago, halves, tmp_path):
    """Odd data rows fit, even rows validate (the docs' table): on postures it has not seen the
    calibrated arm's error is under half the nominal's, and the 12 frame parameters re-registered
    on the validation half take it no further than the as-is model's (the robot's parameters hold)."""
    setup, poses = tiago
    val = poses.subset(np.arange(1, 48, 2))
    cal, v = halves["offsets"]
    assert cal.converged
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


# ---------------------------------------------------------------- the regression test (issue 29)

# the directions each level leaves undetermined (the model's own: the data reach its generic rank)
UNDETERMINED = {
    "offsets": {"offset.torso_lift_joint", "offset.arm_right_7_joint"},
    "lengths": {"offset.torso_lift_joint", "offset.arm_right_7_joint", "geom.arm_right_1_joint.length"},
    "full": {"offset.torso_lift_joint", "offset.arm_right_7_joint"}
    | {f"geom.torso_lift_joint.{c}" for c in ("x", "y", "z", "rx", "ry", "rz")}
    | {f"geom.arm_right_1_joint.{c}" for c in ("x", "y", "z", "ry", "rz")}
    | {f"geom.arm_right_{k}_joint.{c}" for k in (2, 3, 4, 5) for c in ("y", "ry", "rz")}
    | {f"geom.arm_right_6_joint.{c}" for c in ("z", "ry", "rz")}
    | {f"geom.arm_right_7_joint.{c}" for c in ("y", "z", "ry", "rz")},
}
SENTENCES = {  # a few in full: the words a user reads
    "offset.torso_lift_joint ≡ base translation along its own z (the torso_lift_joint axis)",
    "offset.arm_right_7_joint ≡ tool rotation about its own z (the arm_right_7_joint axis)",
    "geom.arm_right_1_joint.length ≡ a combination of base.x, base.y, base.z",
    "geom.torso_lift_joint.x ≡ base.x",
    "geom.arm_right_3_joint.rz ≡ offset.arm_right_3_joint",
    "geom.arm_right_7_joint.z ≡ tool.z",
}


def _docs_row(label: str, n: int) -> list[float]:
    """The numbers of the docs' table row whose first cell is ``label`` and which holds ``n`` numbers (the
    tables share their labels; a dash is no number)."""
    for line in DOCS.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        numbers = [float(v) for c in cells[1:] for v in re.findall(r"-?\d+(?:\.\d+)?", c)]
        if cells and cells[0] == label and len(numbers) == n:
            return numbers
    raise AssertionError(f"docs/real-data.md has no row {label!r} with {n} numbers")


def _assert_docs(label: str, got, rtol: float = 5e-3) -> None:
    np.testing.assert_allclose(got, _docs_row(label, len(got)), rtol=rtol, atol=6e-4, err_msg=f"docs/real-data.md: {label}")


@pytest.fixture(scope="module")
def levels(tiago):
    setup, poses = tiago
    return {level: optcal.calibrate(with_geometry(setup, level), poses).result for level in LEVELS}


def test_offsets_and_full_geometry_on_all_48_postures_beside_upstreams(tiago, levels):
    """Each level converges, reaches the rank its model has at random poses (the data determine all the model
    can), names every direction it cannot determine, and fits as the docs say; full geometry within 10 % of
    upstream's full_params fit (another parameterisation of the same model)."""
    from optcal.identification.enough_poses import generic_rank

    setup, poses = tiago
    before = optcal.validate(setup, optcal.calibrate(setup, poses), poses).result.case("nominal_reregistered").errors
    _assert_docs("registration only: the nominal arm, base and tool fitted",
                 [12, 12, _rms(before.position_mm), _rms(before.orientation_deg), *UPSTREAM["registration"]])
    for level, r in levels.items():
        ident = r.identifiability
        assert r.converged, level
        assert ident.rank == generic_rank(r.problem) == ident.n_estimated, level
        named = {s.split(" ≡ ")[0] for s in ident.unidentifiable}
        assert named == UNDETERMINED[level], (level, named ^ UNDETERMINED[level])
        assert ident.n_parameters - ident.n_estimated == len(UNDETERMINED[level])
        held = {n for n, how in zip(ident.names, ident.determined_by, strict=True) if how == "convention"}
        assert held == UNDETERMINED[level]  # each held by the datum rule, none given a std
        assert all(r.std[ident.names.index(n)] is None or not np.isfinite(r.std[ident.names.index(n)]) for n in held)
        got = [ident.n_estimated, ident.n_parameters, ident.rank, ident.rank, _rms(r.after.position_mm), _rms(r.after.orientation_deg)]
        _assert_docs(f'`geometry = "{level}"`', got + list(UPSTREAM.get(level, ())))
    assert SENTENCES <= set(levels["full"].identifiability.unidentifiable) | set(levels["lengths"].identifiability.unidentifiable)
    np.testing.assert_allclose(
        [_rms(levels["full"].after.position_mm), _rms(levels["full"].after.orientation_deg)], UPSTREAM["full"], rtol=0.1
    )
    for level in ("offsets", "full"):  # the offsets table, deg ± std
        r = levels[level]
        reg = r.problem.parameters
        row = []
        for k in range(1, 7):
            i = reg.index(f"offset.arm_right_{k}_joint")
            row += [r.x[i] * reg[i].to_display, r.std[i] * reg[i].to_display]
        _assert_docs(level, row, rtol=0)
    # the residuals against the noise model, as the page says
    np.testing.assert_allclose([levels["offsets"].chi2_per_dof, levels["full"].chi2_per_dof], [7.52, 6.60], atol=0.006)


def test_held_out_figures_of_every_level(halves):
    """Odd rows fit, even rows predicted (the docs' table): the offsets bring the held-out error from 18 mm
    to 7.3; the richer levels over-fit 24 postures (fit better, predict worse)."""
    held = {}
    for level, (cal, v) in halves.items():
        as_is, rr = v.case("calibrated_as_is").errors, v.case("calibrated_reregistered").errors
        held[level] = (_rms(cal.result.after.position_mm), _rms(rr.position_mm))
        _assert_docs(level, [held[level][0], _rms(as_is.position_mm), _rms(as_is.orientation_deg),
                             _rms(rr.position_mm), _rms(rr.orientation_deg)])
    before = v.case("nominal_reregistered").errors
    _assert_docs("before: the nominal arm", [_rms(before.position_mm), _rms(before.orientation_deg)])
    assert held["offsets"][1] < 0.45 * _rms(before.position_mm)
    assert held["full"][0] < held["lengths"][0] < held["offsets"][0] < held["offsets"][1] < held["full"][1]


def test_held_out_at_random_every_level(tiago):
    """optcal's own --holdout 0.25 (seed 0): 36 postures fit, 12 held out, each level ranked on them."""
    setup, poses = tiago
    h = optcal.calibrate(setup, poses, holdout=0.25, seed=0).holdout
    assert (h.n_train, h.n_test) == (36, 12) and all(row.converged for row in h.levels)
    for row in h.levels:
        _assert_docs(row.level, [row.n_estimated, _rms(row.fit.position_mm), _rms(row.held_out.position_mm),
                                 _rms(row.held_out.orientation_deg)])


def test_declared_in_mm_but_recorded_in_metres_is_a_units_error_naming_the_key(tmp_path):
    """The model fits this arm to 7 mm at best, so only a test that survives a bad fit can tell the unit."""
    import shutil

    shutil.copy(DATA / "tiago_pro_local.urdf", tmp_path)
    (tmp_path / "setup.toml").write_text((DATA / "setup.toml").read_text().replace('length_unit = "m"', 'length_unit = "mm"'))
    with pytest.raises(ConventionError) as err:
        optcal.calibrate(str(tmp_path / "setup.toml"), str(CSV))
    assert 'the file\'s lengths are in m; set [measurements] length_unit = "m"' in str(err.value)
    assert "must be scaled by 976" in str(err.value) and "must be scaled by 976" in DOCS.read_text()
