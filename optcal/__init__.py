"""optcal: calibrate a robot limb by measuring it with another robot.

The jobs, as the command line runs them (each result has ``write(out_dir)``
and ``report(out_dir)``)::

    import optcal
    plan = optcal.plan("examples/setup.toml", n_poses=30)
    sim = optcal.simulate("examples/setup.toml", plan, truth="examples/truth.toml", seed=1)
    cal = optcal.calibrate("examples/setup.toml", sim)
    cal.write("out/cal")

The full picture: :func:`build_problem`, :func:`analyse_identifiability`,
:func:`solve_lm` on a :class:`Setup` and a :class:`PoseSet`. The jobs live in
the application layer (:mod:`optcal.app`) and load on first use, so importing
optcal loads neither the planner nor the reports.
"""

from __future__ import annotations

from optcal.errors import ArgumentError, OptcalError
from optcal.files.measurement_file import read_poses
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.identification.identifiability import Identifiability, analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.noise_model import NoiseModel
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.chain import Chain, load_chain, load_registered_chain
from optcal.results.calibration_result import CalibrationResult
from optcal.solvers import solve_lm

__version__ = "0.2.0"

# the application layer's calls, loaded on first use (PEP 562)
_APP = (
    "Calibration",
    "Comparison",
    "Compensation",
    "Iso9283Test",
    "Extract",
    "NextPoses",
    "Plan",
    "Rehearsal",
    "Score",
    "SessionCheck",
    "Simulation",
    "Validation",
    "calibrate",
    "check_session",
    "compare",
    "compensate",
    "extract",
    "load_setup",
    "next_poses",
    "parse_setup",
    "plan",
    "plan_iso9283",
    "rehearse",
    "score",
    "simulate",
    "validate",
)

__all__ = [
    "ArgumentError",
    "Calibration",
    "CalibrationResult",
    "Chain",
    "Comparison",
    "Compensation",
    "Identifiability",
    "IdentificationProblem",
    "Iso9283Test",
    "NextPoses",
    "NoiseModel",
    "OptcalError",
    "Plan",
    "PoseSet",
    "Rehearsal",
    "Score",
    "SessionCheck",
    "Setup",
    "Simulation",
    "Validation",
    "analyse_identifiability",
    "build_problem",
    "calibrate",
    "check_session",
    "compare",
    "compensate",
    "load_chain",
    "load_registered_chain",
    "load_setup",
    "next_poses",
    "parse_setup",
    "plan",
    "plan_iso9283",
    "read_poses",
    "rehearse",
    "score",
    "simulate",
    "solve_lm",
    "validate",
]


def __getattr__(name: str) -> object:
    if name in _APP:
        from optcal import app

        return getattr(app, name)
    raise AttributeError(f"module 'optcal' has no attribute '{name}'")
