"""optcal: calibrate a robot limb by measuring it with another robot.

Quick call::

    from optcal import load_setup, read_poses, calibrate
    setup = load_setup("setup.toml")
    result = calibrate(setup, read_poses("measurements.csv", setup.chain.joint_names, True))

Full picture: :func:`build_problem`, :func:`analyse_identifiability`, :func:`solve_lm`.
"""

from __future__ import annotations

from .calibration import calibrate
from .calibration_result import CalibrationResult
from .chain import Chain, load_chain, load_registered_chain
from .errors import OptcalError
from .identifiability import Identifiability, analyse_identifiability
from .identification_problem import IdentificationProblem, NoiseModel, build_problem
from .measurement_file import PoseSet, read_poses
from .setup_file import Setup, load_setup, parse_setup
from .solvers import solve_lm

__version__ = "0.1.0"

__all__ = [
    "CalibrationResult",
    "Chain",
    "Identifiability",
    "IdentificationProblem",
    "NoiseModel",
    "OptcalError",
    "PoseSet",
    "Setup",
    "analyse_identifiability",
    "build_problem",
    "calibrate",
    "load_chain",
    "load_registered_chain",
    "load_setup",
    "parse_setup",
    "read_poses",
    "solve_lm",
]
