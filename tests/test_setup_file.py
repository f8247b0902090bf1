"""The setup file: the README example verbatim, strict keys, clear errors."""

from pathlib import Path

import numpy as np
import pytest

from optcal.errors import SetupError
from optcal.files.setup_file import read_setup_file
from optcal.files.units import transform_from_xyz_rpy

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "setup.toml"


def test_the_issue_example_works_verbatim():
    setup = read_setup_file(EXAMPLE)
    assert setup.chain.name == "ar601m-leg" and setup.measurer.name == "iiwa14"
    np.testing.assert_allclose(setup.base.T_nominal, transform_from_xyz_rpy([0.95, 0, 0.55], [0, -1.5708, 0]))
    np.testing.assert_allclose(setup.noise.sigma_position_m, 0.15e-3)
    np.testing.assert_allclose(setup.noise.sigma_orientation_rad, np.deg2rad(0.01))
    assert len(setup.parameters) == 18
    assert all(p.prior_std is None for p in setup.parameters)


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, message",
    [
        ('robot = "ar601m-leg"\ncolour = 3\n', "unknown key 'colour' in the setup file; valid keys: base,"),
        (
            'robot = "ar601m-leg"\n[base]\nxyz = [0, 0, 0]\n',
            "unknown key 'xyz' in \\[base\\]; valid keys: prior_std_rot_deg",
        ),
        ('robot = "hrp4"\n', "unknown robot 'hrp4'; built-in models: ar601m-leg, iiwa14"),
        ('measurer = "iiwa14"\n', "'robot' is required"),
        ('robot = "ar601m-leg"\n[joints]\nlimits_deg = { q4 = [120, 0] }\n', "min > max"),
        (
            'robot = "ar601m-leg"\n[joints]\nlimits_deg = { knee = [0, 120] }\n',
            "unknown joint 'knee'; joints of ar601m-leg: q1",
        ),
        ('robot = "ar601m-leg"\n[noise]\nposition_mm = nan\n', "position_mm must be a finite number > 0"),
        (
            'robot = "ar601m-leg"\n[noise]\norientation_deg = -1\n',
            "orientation_deg must be a finite number > 0",
        ),
        (
            'robot = "ar601m-leg"\n[base]\nxyz_m = [0, 0]\nrpy_rad = [0, 0, 0]\n',
            "xyz_m must be a list of 3 numbers",
        ),
        ('robot = "ar601m-leg"\n[base]\nxyz_m = [0, 0, 0]\n', "needs both xyz_m and rpy_rad"),
        ('robot = "ar601m-leg"\n[tool]\nprior_std_xyz_mm = [1, 1, 1]\n', "prior but no nominal"),
        (
            'robot = "ar601m-leg"\n[base]\nxyz_m = [0,0,0]\nrpy_rad = [0,0,0]\nprior_std_xyz_mm = [-1, 1, 1]\n',
            ">= 0",
        ),
        ('robot = { urdf = "nope.urdf", base_link = "a", tip_link = "b" }\n', "URDF file not found"),
        ('robot = { urdf = "nope.urdf", base_link = "a" }\n', "needs keys tip_link"),
        ('robot = "ar601m-leg"\n[offsets]\nprior_std_deg = { q9 = 1 }\n', "unknown joint 'q9'"),
        ("robot = 'ar601m-leg\n", "not valid TOML"),
    ],
)
def test_bad_setups_name_the_fix(tmp_path, text, message):
    with pytest.raises(SetupError, match=message):
        read_setup_file(_write(tmp_path, text))


def test_urdf_robot_path_is_relative_to_the_setup_file(tmp_path):
    from optcal.models import MODELS, model_path

    (tmp_path / "arm.urdf").write_text(model_path(MODELS["iiwa14"]).read_text())
    setup = read_setup_file(
        _write(
            tmp_path, 'robot = { urdf = "arm.urdf", base_link = "iiwa_link_0", tip_link = "iiwa_flange" }\n'
        )
    )
    assert setup.chain.joint_names == ("a1", "a2", "a3", "a4", "a5", "a6", "a7")
    assert [p.name for p in setup.parameters][:2] == ["offset.a1", "offset.a2"]


def test_priors_and_fixed_values_reach_the_registry(tmp_path):
    setup = read_setup_file(
        _write(
            tmp_path,
            EXAMPLE.read_text().replace(
                "# prior_std_xyz_mm = [0.05, 0.05, 0.05]", "prior_std_xyz_mm = [0.05, 0, 0.05]"
            )
            + "\n[offsets]\nprior_std_deg = { q1 = 0.5 }\n",
        )
    )
    reg = setup.parameters
    np.testing.assert_allclose(reg[reg.index("base.x")].prior_std, 0.05e-3)
    assert reg[reg.index("base.y")].is_fixed
    np.testing.assert_allclose(reg[reg.index("offset.q1")].prior_std, np.deg2rad(0.5))
    assert reg[reg.index("base.rz")].prior_std is None
