"""The application layer: the jobs, their typed results, the command line, the demo and the summaries.

The only layer that imports optcal's core, ``planners`` and ``reports``
(``tests/test_layers.py`` holds the layers). Its public calls are re-exported
at the top level (``optcal.plan``, ``optcal.score``, ``optcal.calibrate``,
``optcal.simulate``, ``optcal.compare``, ``optcal.validate``, ``optcal.compensate``, ``optcal.extract``, ``optcal.rehearse``, ``optcal.load_setup``); see :mod:`optcal.app.jobs`.
"""

from __future__ import annotations

from optcal.app.compensate_job import Compensation, compensate
from optcal.app.extract_job import Extract, extract
from optcal.app.iso9283_job import Iso9283Test, plan_iso9283
from optcal.app.jobs import (
    Calibration,
    Comparison,
    Plan,
    Score,
    SessionCheck,
    Simulation,
    calibrate,
    check_session,
    compare,
    plan,
    score,
    simulate,
)
from optcal.app.next_job import NextPoses, next_poses
from optcal.app.rehearse_job import Rehearsal, rehearse
from optcal.app.setup_loading import load_setup, parse_setup
from optcal.app.validate_job import Validation, validate

__all__ = [
    "Calibration",
    "Comparison",
    "Compensation",
    "Extract",
    "Iso9283Test",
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
]
