"""The ``plan`` job: plan a lab session; its result writes ``plan.csv``, ``plan.json`` and the session files.

::

    import optcal
    plan = optcal.plan("examples/setup.toml", n_poses=30)
    plan.write("out/plan")                      # plan.csv, plan.json (exactly what `optcal plan` writes)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optcal.app.job_inputs import as_poses, as_setup, poses_and_skipped
from optcal.app.job_result import ReportedResult
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.measured_rows import measured_rows
from optcal.files.measurement_file import parse_poses
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup

if TYPE_CHECKING:
    from optcal.planners.design.load_design import LoadPlan
    from optcal.planners.plan.plan_result import SessionPlan

__all__ = ["Plan", "plan"]


@dataclass(frozen=True)
class Plan(ReportedResult):
    """The ``plan`` job's result.

    Attributes:
        planned: the planned poses, their design and certificate and, unless planned with
            ``session=False``, their runnable session (``planned.session``)
            (:class:`optcal.planners.plan.plan_result.SessionPlan`).
        loads: with ``[plan] wrench_N, wrench_Nm``, the loads (:class:`optcal.planners.design.load_design.LoadPlan`).
    """

    planned: SessionPlan
    loads: LoadPlan | None = None

    @property
    def poses(self) -> PoseSet:
        """The planned rows as a pose list (labels as in ``plan.csv``, with the wrench when loads are planned)."""
        s = self.planned
        if self.loads is None:
            return PoseSet(s.setup.chain.joint_names, s.q_rad, labels=s.pose_labels, source="plan")
        from optcal.planners.plan.plan_files import plan_csv

        text = measured_rows(plan_csv(s, self.loads)).text  # the measured rows, not the via-poses
        return parse_poses(text, s.setup.chain.joint_names, source="plan", prismatic=s.setup.chain.prismatic)

    def to_json(self) -> JsonObject:
        doc = self.planned.to_json()
        if self.loads is not None:
            doc["loads"] = self.loads.to_json(self.planned.setup)
        return doc

    def files(self) -> dict:
        """File name -> text: ``plan.csv``, ``plan.json`` and, with a sweep, ``sweep.csv``."""
        from optcal.planners.plan.plan_files import plan_csv, sweep_csv

        out = {"plan.csv": plan_csv(self.planned, self.loads), "plan.json": json_text(self.to_json())}
        if self.planned.sweep is not None:
            out["sweep.csv"] = sweep_csv(self.planned)
        if self.planned.session is not None:
            from optcal.planners.session.session_export import session_files

            out.update(session_files(self.planned.session, self._session_loads()))
        return out

    def _session_loads(self):
        """The loaded rows for the template (:class:`~optcal.planners.session.session_export.SessionLoads`)."""
        if self.loads is None:
            return None
        from optcal.planners.session.session_export import SessionLoads

        loaded = np.flatnonzero(np.any(self.loads.wrench_tool != 0, axis=1))
        tool = self.planned.setup.measurements.wrench_frame == "tool"
        wrench = (self.loads.wrench_tool if tool else self.loads.wrench_world)[loaded]
        return SessionLoads(self.loads.pose_index[loaded], wrench, "tool" if tool else "world")

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.planned.setup.path,)

    def render_report(self):
        from optcal.reports.plan_report import render_plan_report

        return render_plan_report(self.planned)

    def summary(self) -> str:
        from optcal.app.summary import plan_summary

        text = plan_summary(self.planned)
        kept = self.planned.kept
        if kept is not None:
            start = f"; the session starts at the {kept.session_start}" if kept.session_start else ""
            branch = f" (the measurer's branch: {kept.branch_from})" if kept.branch_from else ""
            text += (
                f"\nkept {kept.n_poses} measured poses in the design (stds and criteria include them); "
                f"{self.planned.n_poses} new poses planned{start}{branch}"
            )
        if self.planned.session is not None:
            from optcal.planners.session.session_export import session_summary

            text += "\n" + session_summary(self.planned.session)
        return text


def plan(
    setup,
    n_poses: int,
    *,
    pool: int = 20000,
    criterion: str = "D",
    seed: int = 0,
    test_poses=None,
    sweep: tuple[int, int] | None = None,
    backend: str | None = None,
    progress=None,
    session: bool = True,
    keep=None,
) -> Plan:
    """Plan a lab session of ``n_poses`` poses (``optcal plan``).

    ``test_poses``: a pose list (file or :class:`PoseSet`) where the calibrated model
    matters (criterion ``"G"``); ``sweep``: ``(MIN, MAX)`` plan sizes;
    ``progress(step, done, total)``: a callback (:class:`optcal.app.progress.Progress`);
    ``session``: chain the poses into a session the robots can run (every move checked;
    False: poses only); ``keep``: poses already measured (a pose list or measurement file,
    or a :class:`PoseSet`), forced into the design: ``n_poses`` new poses are planned after them.
    """
    from optcal.planners.plan.session_plan import plan_session

    setup = as_setup(setup)
    test_set = None if test_poses is None else as_poses(test_poses, setup, argument="test_poses")
    test = None if test_set is None else test_set.q_rad
    kept_poses, taken = (None, ()) if keep is None else poses_and_skipped(keep, setup)
    kept = None if kept_poses is None else kept_poses.q_rad
    resume = None
    if kept_poses is not None and session and setup.measurer is not None:
        resume = _resume(setup, kept_poses, taken)
    planned = plan_session(
        setup,
        n_poses,
        pool_size=pool,
        criterion=criterion,
        seed=seed,
        test_poses_rad=test,
        sweep=sweep,
        progress=progress,
        backend=backend,
        session=session,
        keep_q_rad=kept,
        resume=resume,
    )
    from optcal.planners.plan.plan_settings import plan_settings

    settings = plan_settings(setup)
    loads = None
    if settings.plans_loads:
        from optcal.planners.design.load_design import plan_session_loads

        loads = plan_session_loads(setup, planned.q_rad, planned.q_measurer_rad, settings, test_poses=test_set)
        if planned.session is not None:  # the loaded measurements in the session's time line
            from dataclasses import replace

            from optcal.planners.session.session_assembly import with_loaded_measurements

            per_pose = np.bincount(loads.pose_index, minlength=planned.n_poses) - 1
            planned = replace(planned, session=with_loaded_measurements(planned.session, per_pose))
        planned = _with_loaded_stds(planned, loads)
    return Plan(planned, loads)


def _with_loaded_stds(planned, loads):
    """The plan's predicted stds of the rows it measures, loaded ones included (the compliances they
    determine among them), so that plan.json, the summary and the report say one thing."""
    from dataclasses import replace

    from optcal.identification.design_information import design_information

    stds = design_information(loads.problem).predicted_std()
    return replace(planned, plan=replace(planned.plan, predicted_std=stds))


def _resume(setup: Setup, kept: PoseSet, taken=()):
    """Where a session resumed after ``kept`` stands (:func:`optcal.planners.session.resume.resume_from`):
    at the calibration of the kept measurements when they calibrate, else at the nominal."""
    from optcal.errors import OptcalError
    from optcal.planners.session.resume import resume_from
    from optcal.solvers.calibration import solve_calibration  # only to resume: plan itself needs no solver

    calibration = None
    if kept.T_world_tool is not None:
        try:
            calibration = solve_calibration(setup, kept, method="lm")
        except OptcalError:
            calibration = None  # too few to calibrate: the nominal model
    try:
        return resume_from(setup, kept, calibration, taken)
    except OptcalError:  # a measurer without the closed form: planned without a resumed session
        return None
