"""The application layer: the jobs, their typed results, the command line, the demo and the summaries.

The only layer that imports optcal's core, ``planners`` and ``reports``
(``tests/test_layers.py`` holds the layers). Its public calls are re-exported
at the top level (``optcal.plan``, ``optcal.score``, ``optcal.calibrate``,
``optcal.simulate``, ``optcal.compare``, ``optcal.rehearse``, ``optcal.load_setup``); see :mod:`optcal.app.jobs`.
"""

from __future__ import annotations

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

__all__ = [
    "Calibration",
    "Comparison",
    "NextPoses",
    "Plan",
    "Rehearsal",
    "Score",
    "SessionCheck",
    "Simulation",
    "calibrate",
    "check_session",
    "compare",
    "load_setup",
    "next_poses",
    "parse_setup",
    "plan",
    "rehearse",
    "score",
    "simulate",
]
