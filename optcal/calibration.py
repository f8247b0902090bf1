"""The quick call: setup + poses in, :class:`CalibrationResult` out.

For the full picture build the problem yourself (:func:`build_problem`),
inspect it, then call a solver from :mod:`optcal.solvers`.
"""

from __future__ import annotations

from .calibration_result import CalibrationResult
from .errors import SetupError
from .identifiability import analyse_identifiability, generic_rank, require_enough_poses
from .identification_problem import build_problem
from .measurement_file import PoseSet
from .setup_file import Setup
from .solvers import SOLVERS

__all__ = ["calibrate"]


def calibrate(
    setup: Setup, poses: PoseSet, method: str = "lm", std_from: str = "model", backend: str = "numpy"
) -> CalibrationResult:
    """Calibrate the setup's limb on measured poses.

    Raises :class:`~optcal.errors.IdentifiabilityError` when the poses
    determine fewer parameter directions than the model can identify.
    """
    if method not in SOLVERS:
        raise SetupError(f"unknown method '{method}'; valid: {', '.join(SOLVERS)}")
    if poses.T_world_tool is None:
        raise SetupError(f"{poses.source}: calibration needs measured poses (columns x, y, z, and a, b, c)")
    problem = build_problem(setup, poses, backend=backend)
    ident = analyse_identifiability(problem)
    require_enough_poses(problem, ident, generic_rank(problem))
    return SOLVERS[method](problem, ident, std_from=std_from)
