"""The application layer: the jobs, their typed results, the command line, the demo and the summaries.

The only layer that imports optcal's core, ``planners`` and ``reports``
(``tests/test_layers.py`` holds the layers). Each job is one module (``calibrate_job``,
``plan_job``, ``session_check_job``, ``score_job``, ``simulate_job``, ``compare_job``,
``next_job``, ``validate_job``, ``compensate_job``, ``extract_job``, ``rehearse_job``,
``iso9283_job``), its arguments read by :mod:`optcal.app.job_inputs`. Its public calls are
re-exported at the top level (``optcal.plan``, ``optcal.score``, ``optcal.calibrate``,
``optcal.simulate``, ``optcal.compare``, ``optcal.validate``, ``optcal.compensate``,
``optcal.extract``, ``optcal.rehearse``, ``optcal.load_setup``)::

    import optcal
    plan = optcal.plan("examples/setup.toml", n_poses=30)
    plan.write("out/plan")                      # plan.csv, plan.json (exactly what `optcal plan` writes)
    sim = optcal.simulate("examples/setup.toml", plan, truth="examples/truth.toml", seed=1)
    cal = optcal.calibrate("examples/setup.toml", sim)
    cal.write("out/cal"); cal.report("out/cal")

Each argument that names a file may also be the object itself (a
:class:`~optcal.files.setup_file.Setup`, a :class:`~optcal.files.measurement_file.PoseSet`,
a :class:`~optcal.app.plan_job.Plan` or :class:`~optcal.app.simulate_job.Simulation`).
``write(out_dir)`` writes exactly the files the command line writes, all produced before any
is written; ``report(out_dir)`` writes ``report.html`` and its figures.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for type checkers; at run time each name loads with its module on first use
    from optcal.app.calibrate_job import Calibration, calibrate
    from optcal.app.compare_job import Comparison, compare
    from optcal.app.compensate_job import Compensation, compensate
    from optcal.app.extract_job import Extract, extract
    from optcal.app.iso9283_job import Iso9283Test, plan_iso9283
    from optcal.app.next_job import NextPoses, next_poses
    from optcal.app.plan_job import Plan, plan
    from optcal.app.rehearse_job import Rehearsal, rehearse
    from optcal.app.score_job import Score, score
    from optcal.app.session_check_job import SessionCheck, check_session
    from optcal.app.setup_loading import load_setup, parse_setup
    from optcal.app.simulate_job import Simulation, simulate
    from optcal.app.validate_job import Validation, validate

# each name's module (PEP 562): a job loads only what it needs (``optcal calibrate`` no planner)
_MODULES = {
    "Compensation": "compensate_job",
    "compensate": "compensate_job",
    "Extract": "extract_job",
    "extract": "extract_job",
    "Iso9283Test": "iso9283_job",
    "plan_iso9283": "iso9283_job",
    "Calibration": "calibrate_job",
    "calibrate": "calibrate_job",
    "Comparison": "compare_job",
    "compare": "compare_job",
    "Plan": "plan_job",
    "plan": "plan_job",
    "Score": "score_job",
    "score": "score_job",
    "SessionCheck": "session_check_job",
    "check_session": "session_check_job",
    "Simulation": "simulate_job",
    "simulate": "simulate_job",
    "NextPoses": "next_job",
    "next_poses": "next_job",
    "Rehearsal": "rehearse_job",
    "rehearse": "rehearse_job",
    "load_setup": "setup_loading",
    "parse_setup": "setup_loading",
    "Validation": "validate_job",
    "validate": "validate_job",
}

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


def __getattr__(name: str):
    import importlib

    if name not in _MODULES:
        raise AttributeError(f"module 'optcal.app' has no attribute '{name}'")
    value = getattr(importlib.import_module(f"optcal.app.{_MODULES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
