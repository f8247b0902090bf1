"""Measurement files: columns by name, delimiters, full precision, clear errors."""

import numpy as np
import pytest

from optcal.errors import DataError
from optcal.files.measurement_file import parse_poses, read_poses, write_measurements
from optcal.files.pose_set import PoseSet
from optcal.files.units import kuka_abc_deg_to_matrix

JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6")
GOOD = "pose;Q1;Q2;Q3;Q4;Q5;Q6;X;Y;Z;A;B;C;note\n1;1;2;3;40;5;6;800;10;20;30;-89.999;10;ok\n2;-1;-2;-3;50;-5;-6;810;11;21;31;-45;11;\n"


def test_semicolons_upper_case_and_extra_columns():
    poses = parse_poses(GOOD, JOINTS, require_measurements=True)
    assert poses.n_poses == 2 and poses.has_orientation
    np.testing.assert_allclose(np.rad2deg(poses.q_rad[0]), [1, 2, 3, 40, 5, 6])
    np.testing.assert_allclose(poses.T_world_tool[0, :3, 3], [0.8, 0.01, 0.02])
    np.testing.assert_allclose(poses.T_world_tool[0, :3, :3], kuka_abc_deg_to_matrix([30, -89.999, 10]))
    assert poses.extra["note"] == ["ok", ""] and poses.labels == ("1", "2")


def test_position_only_file():
    text = "q1,q2,q3,q4,q5,q6,x,y,z\n" + "\n".join(f"{k},{-k},0,{10 * k},1,2,800,0,{k}" for k in range(5))
    poses = parse_poses(text, JOINTS, require_measurements=True)
    assert not poses.has_orientation


def test_write_read_round_trip_is_full_precision(tmp_path):
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (10, 6))
    T = np.tile(np.eye(4), (10, 1, 1))
    T[:, :3, :3] = kuka_abc_deg_to_matrix(rng.uniform(-180, 180, (10, 3)))
    T[:, :3, 3] = rng.normal(size=(10, 3))
    write_measurements(tmp_path / "m.csv", PoseSet(JOINTS, q, T, True))
    back = read_poses(tmp_path / "m.csv", JOINTS, require_measurements=True)
    np.testing.assert_allclose(back.q_rad, q, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(back.T_world_tool, T, atol=1e-14)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "the file is empty"),
        ("q1,q2,q3,q4,q5,q6,x,y\n1,2,3,4,5,6,7,8\n", "missing column\\(s\\) z; found: q1"),
        ("q1,q2,q3,q4,q5,q6,x,y,z,q1\n1,2,3,4,5,6,7,8,9,1\n", "duplicate column 'q1'"),
        ("q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,7,8,abc\n", ":2: column 'z' holds 'abc', not a number"),
        ("q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,7,8,nan\n", ":2: column 'z' is nan"),
        ("q1,q2,q3,q4,q5,q6,x,y,z,a,b\n1,2,3,4,5,6,7,8,9,1,2\n", "all of the orientation columns a, b, c"),
        ("q1,q2,q3,q4,q5,q6,x,y,z\n", "header but no data rows"),
        ("q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,7,8\n", "row has 8 fields but the header has 9"),
        (
            "q1,q2,q3,q4,q5,q6,x,y,z\n"
            "0.1,0.2,-0.3,1.2,0.1,0,800,0,0\n"
            "0.2,-0.1,-1.1,2.0,-0.3,0.1,800,0,0\n"
            "0.0,0.1,-0.5,0.5,0.2,-0.1,800,0,0\n",
            "look like radians",
        ),
    ],
)
def test_bad_files_name_the_row_and_column(text, message):
    with pytest.raises(DataError, match=message):
        parse_poses(text, JOINTS, require_measurements=True)


def test_a_plan_given_as_measurements_says_what_it_is():
    text = "pose,q1,q2,q3,q4,q5,q6,a1,pred_x,pred_y,pred_z\n1,1,2,3,40,5,6,0,800,0,0\n"
    with pytest.raises(DataError, match="this is a pose list"):
        parse_poses(text, JOINTS, require_measurements=True)
