"""Rank and the named unidentifiable directions of the paper's model; the datum rule."""

import numpy as np

from optcal.identification.identifiability import analyse_identifiability, generic_rank
from optcal.identification.problem_from_setup import build_problem
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import leg_setup, random_poses, truth_away

BASE = {"xyz_m": [0.95, 0.0, 0.55], "rpy_rad": [0.0, -1.5708, 0.0]}
TOOL = {"xyz_m": [0.0, 0.0, 0.08], "rpy_rad": [0.0, 3.14159, 0.0]}


def test_full_pose_rank_16_with_q1_and_q6_named():
    setup = leg_setup()
    ident = analyse_identifiability(build_problem(setup, random_poses(setup, 30)))
    assert ident.rank == 16 and ident.n_parameters == 18
    assert ident.unidentifiable == (
        "offset.q1 ≡ base rotation about its own z (the q1 axis)",
        "offset.q6 ≡ tool rotation about the q6 axis",
    )
    by = dict(zip(ident.names, ident.determined_by, strict=True))
    assert by["offset.q1"] == by["offset.q6"] == "convention"
    assert all(by[f"offset.q{k}"] == "data" for k in range(2, 6))
    assert not ident.identifiable[ident.names.index("offset.q1")]
    assert not ident.identifiable[ident.names.index("base.rz")]
    assert ident.identifiable[ident.names.index("base.x")]


def test_position_only_rank_13():
    setup = leg_setup()
    poses = random_poses(setup, 30)
    meas = simulate_measurements(setup, poses, truth_away(setup), orientation=False)
    problem = build_problem(setup, meas)
    ident = analyse_identifiability(problem)
    assert ident.rank == 13 == generic_rank(problem)
    assert "offset.q1 ≡ base rotation about its own z (the q1 axis)" in ident.unidentifiable
    assert sum("no effect" in u for u in ident.unidentifiable) == 3  # tool orientation
    assert ident.n_estimated == 13


def test_a_prior_on_the_base_determines_q1():
    setup = leg_setup(base={**BASE, "prior_std_xyz_mm": [0.05] * 3, "prior_std_rot_deg": [0.005] * 3})
    ident = analyse_identifiability(build_problem(setup, random_poses(setup, 30)))
    by = dict(zip(ident.names, ident.determined_by, strict=True))
    assert by["offset.q1"] == "prior" and by["offset.q6"] == "convention"
    assert not ident.identifiable[ident.names.index("offset.q1")]  # the data alone still cannot
    assert ident.unidentifiable == ("offset.q6 ≡ tool rotation about the q6 axis",)


def test_fixed_frames_determine_every_offset():
    setup = leg_setup(
        base={**BASE, "prior_std_xyz_mm": [0] * 3, "prior_std_rot_deg": [0] * 3},
        tool={**TOOL, "prior_std_xyz_mm": [0] * 3, "prior_std_rot_deg": [0] * 3},
    )
    ident = analyse_identifiability(build_problem(setup, random_poses(setup, 30)))
    by = dict(zip(ident.names, ident.determined_by, strict=True))
    assert [by[f"offset.q{k}"] for k in range(1, 7)] == ["prior", "data", "data", "data", "data", "prior"]
    assert all(by[n] == "fixed" for n in ident.names if not n.startswith("offset"))


def test_q1_held_constant_lets_the_base_absorb_q2_as_well():
    setup = leg_setup()
    poses = random_poses(setup, 30)
    q = poses.q_rad.copy()
    q[:, 0] = np.deg2rad(10.0)
    problem = build_problem(setup, type(poses)(poses.joint_names, q))
    ident = analyse_identifiability(problem)
    assert ident.rank == 15
    assert "offset.q2 ≡ base rotation about the q2 axis" in ident.unidentifiable
