"""The ``plan --check`` job: an existing pose order checked as a session, maybe reordered.

::

    import optcal
    checked = optcal.check_session("examples/setup.toml", "examples/plan.csv")
    print(checked.summary())
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from optcal.app.job_inputs import as_poses, as_setup
from optcal.app.job_result import WrittenResult
from optcal.app.plan_job import Plan
from optcal.app.simulate_job import Simulation
from optcal.errors import DataError
from optcal.files.dataset_file import read_dataset
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup

if TYPE_CHECKING:
    from optcal.planners.session.runnable_session import RunnableSession

__all__ = ["SessionCheck", "check_session"]


@dataclass(frozen=True)
class SessionCheck(WrittenResult):
    """The ``plan --check`` job's result: an existing pose order checked as a session (with ``reorder``,
    maybe a feasible order of the same poses: then ``reordered`` is True and ``reordered.csv`` lists it)."""

    session: RunnableSession
    inputs: tuple[str, ...] = ()
    setup: Setup | None = None

    @property
    def reordered(self) -> bool:
        return bool(self.session.warnings)

    def files(self) -> dict:
        from optcal.planners.session.session_export import session_files, session_pose_list_csv

        out = session_files(self.session)
        if self.reordered:
            out["reordered.csv"] = session_pose_list_csv(self.session, self.setup)
        return out

    def summary(self) -> str:
        from optcal.planners.session.session_export import session_summary

        return session_summary(self.session)


def check_session(setup, poses, *, reorder: bool = False) -> SessionCheck:
    """Check a pose list's order as a session (``optcal plan --check``): its labels, its ``measure``
    column (0 = via-pose) and its ``a1..a7`` (the branch and elbow it was planned on) are read; a
    SessionError names every infeasible move and a feasible order when there is one, which
    ``reorder`` returns instead."""
    from optcal.planners.session.resume import measurer_columns
    from optcal.planners.session.session_check import check_session as _check

    setup = as_setup(setup)
    if isinstance(poses, PoseSet | Simulation | Plan):
        pose_set = as_poses(poses, setup)
    else:  # every row, via-poses too
        pose_set = read_dataset(poses, setup.chain.joint_names, setup.measurements, setup.chain.prismatic, "poses")
    measure = None
    if "measure" in pose_set.extra:
        measure = [_measure_flag(v, pose_set.source, label) for v, label in zip(
            pose_set.extra["measure"], pose_set.labels, strict=True)]
    a = None if setup.measurer is None else measurer_columns(setup, pose_set)
    checked = _check(setup, pose_set.q_rad, labels=pose_set.labels, measure=measure, q_measurer_rad=a,
                     reorder=reorder)
    return SessionCheck(checked, (setup.path, pose_set.source), setup)


def _measure_flag(cell: str, source: str, label: str) -> bool:
    text = str(cell).strip()
    if text not in ("0", "1", ""):
        raise DataError(f"{source}: pose '{label}' has measure = '{text}'; write 1 (measured) or 0 (a via-pose)")
    return text != "0"
