"""Measurement files in any lab's units and conventions, and the checks that catch a wrong declaration."""

import numpy as np
import pytest

from optcal.errors import ConventionError, DataError, SetupError
from optcal.files.measurement_file import measurements_text, parse_poses
from optcal.files.measurement_format import parse_measurement_format
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import leg_setup, random_poses, truth_away

FORMATS = {
    "default": {},
    "m-rad-rpy": {"length_unit": "m", "angle_unit": "rad", "orientation": "rpy"},
    "quaternion": {"orientation": "quaternion"},
    "rotvec-rad": {"orientation": "rotvec", "angle_unit": "rad"},
    "figaroh": {"format": "figaroh"},
    "renamed": {"columns": {"x": "PX", "y": "PY", "z": "PZ", "a": "A_deg", "q1": "hip_yaw"}},
}


def _data(seed=0, n=40):
    setup = leg_setup()
    return setup, simulate_measurements(setup, random_poses(setup, n, seed=1), truth_away(setup), seed=seed)


@pytest.mark.parametrize("name", list(FORMATS))
def test_the_same_data_in_each_format_give_the_same_estimate(name):
    setup, meas = _data()
    reference = solve_calibration(setup, meas)
    fmt = parse_measurement_format(FORMATS[name])
    text = measurements_text(meas, fmt)
    if name == "figaroh":
        assert text.splitlines()[0] == "pose,q1,q2,q3,q4,q5,q6,x1,y1,z1,phix1,phiy1,phiz1"
    declared = leg_setup(measurements=FORMATS[name])
    back = parse_poses(text, setup.chain.joint_names, True, fmt=declared.measurements)
    result = solve_calibration(declared, back)
    assert result.converged
    np.testing.assert_allclose(result.x, reference.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.std, reference.std, rtol=1e-9)


def test_figaroh_markers_x2_to_z4_are_read_as_markers():
    setup = leg_setup()
    m = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.02], [-0.03, 0.06, 0.0], [0.0, -0.04, 0.07]])
    meas = simulate_measurements(setup, random_poses(setup, 8), truth_away(setup), marker_xyz_m=m)
    fmt = parse_measurement_format({"format": "figaroh"})
    text = measurements_text(meas, fmt)
    assert text.splitlines()[0].startswith("pose,q1,q2,q3,q4,q5,q6,x1,y1,z1,x2,y2,z2,x3,y3,z3,x4,y4,z4,phix1")
    back = parse_poses(text, setup.chain.joint_names, True, fmt=fmt)
    assert back.marker_labels == ("1", "2", "3", "4") and back.has_orientation
    np.testing.assert_allclose(back.p_markers_m, meas.p_markers_m, atol=1e-15)


def _misread(actual: dict, declared: dict):
    setup, meas = _data()
    text = measurements_text(meas, parse_measurement_format(actual))
    wrong = leg_setup(measurements=declared)
    return wrong, parse_poses(text, setup.chain.joint_names, True, fmt=wrong.measurements)


def test_positions_in_metres_read_as_mm_are_caught_with_the_fix():
    setup, poses = _misread({"length_unit": "m"}, {})
    with pytest.raises(ConventionError, match=r'set \[measurements\] length_unit = "m" in the setup'):
        solve_calibration(setup, poses)


def test_mm_read_as_metres_are_caught_with_the_fix():
    setup, poses = _misread({}, {"length_unit": "m"})
    with pytest.raises(ConventionError, match=r'set \[measurements\] length_unit = "mm" in the setup'):
        solve_calibration(setup, poses)


def test_degrees_read_as_radians_are_caught_with_the_fix():
    setup, poses = _misread({}, {"angle_unit": "rad"})
    with pytest.raises(ConventionError, match=r'set \[measurements\] angle_unit = "deg" in the setup'):
        solve_calibration(setup, poses)


def test_radians_read_as_degrees_are_refused_by_the_reader_with_the_fix():
    setup, meas = _data()
    text = measurements_text(meas, parse_measurement_format({"angle_unit": "rad"}))
    with pytest.raises(DataError, match=r'look like radians .* set \[measurements\] angle_unit = "rad"'):
        parse_poses(text, setup.chain.joint_names, True)


def test_rpy_read_as_kuka_abc_is_caught_with_the_fix():
    setup, poses = _misread({"orientation": "rpy", "columns": {"roll": "a", "pitch": "b", "yaw": "c"}}, {})
    fix = r'orientation = "rpy", columns = \{ roll = "a", pitch = "b", yaw = "c" \} in the setup'
    with pytest.raises(ConventionError, match=fix):
        solve_calibration(setup, poses)


def test_abc_read_as_rpy_is_caught_with_the_fix():
    setup, poses = _misread(
        {"orientation": "kuka_abc", "columns": {"a": "roll", "b": "pitch", "c": "yaw"}},
        {"orientation": "rpy"},
    )
    with pytest.raises(
        ConventionError, match=r'orientation = "kuka_abc", columns = \{ a = "roll", b = "pitch", c = "yaw" \}'
    ):
        solve_calibration(setup, poses)


def test_a_figaroh_file_read_with_the_defaults_names_the_units_to_set():
    setup, poses = _misread(
        {"format": "figaroh"}, {"columns": {"x": "x1", "y": "y1", "z": "z1"}, "angle_unit": "rad"}
    )
    with pytest.raises(ConventionError, match=r'length_unit = "m"'):
        solve_calibration(setup, poses)


def test_correct_readings_pass_the_check_silently():
    setup, meas = _data()
    result = solve_calibration(setup, meas)
    assert not result.warnings


@pytest.mark.parametrize(
    "table, words",
    [
        ({"length_unit": "cm"}, "length_unit = 'cm' is not valid; valid: 'mm', 'm'"),
        ({"orientation": "euler"}, "orientation = 'euler' is not valid"),
        ({"format": "vicon"}, "format = 'vicon' is not valid; valid: 'optcal', 'figaroh'"),
        ({"markers": [0]}, "markers must be a list of distinct marker numbers >= 1"),
        ({"colums": {}}, "unknown key 'colums' in \\[measurements\\]"),
        ({"columns": {"x": 3}}, "columns must be a table canonical"),
    ],
)
def test_bad_measurements_tables_name_the_fix(table, words):
    with pytest.raises(SetupError, match=words):
        leg_setup(measurements=table)
