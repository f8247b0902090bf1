"""The ``next`` job: calibrate what has been measured, then the next best poses and the stopping rule.

::

    import optcal.app.next_job as nj
    job = nj.next_poses("examples/setup.toml", "measured.csv", n_next=5)
    job.write("out/next")     # next.csv (the pose list with the measurer's a1..a7), next.json
    print(job.summary())

The next poses are the rest of the session on its bolt-up
(:mod:`optcal.planners.session.resume`): the measured rows' measurer branch, from the
last measured pose back to where the session began, their ``a1..a7`` at the current
estimate; with that session, ``session.csv``, ``leg_trajectory.yaml`` and
``measurements_template.csv`` too. A half-filled measurement file is read: its rows
with every measurement cell empty are the poses not measured yet (left out, counted).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from optcal.app.job_inputs import as_poses, as_setup, refuse_copies
from optcal.app.job_result import WrittenResult
from optcal.app.measured_input import not_measured_words, read_measured
from optcal.errors import DataError, SetupError
from optcal.files.atomic_write import json_text
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.identification.sessions import pose_sessions
from optcal.results.calibration_result import CalibrationResult
from optcal.solvers.calibration import solve_calibration

if TYPE_CHECKING:
    from optcal.planners.scoring.next_best_poses import NextBest

__all__ = ["NextPoses", "next_poses"]


@dataclass(frozen=True)
class NextPoses(WrittenResult):
    """The ``next`` job's result.

    Attributes:
        setup: the setup; poses: the measured poses; calibration: their calibration (lm, the setup's datum).
        next: the next best poses and the stopping rule (:class:`optcal.planners.scoring.next_best_poses.NextBest`).
        not_measured: labels of the data's rows not measured yet (left out).
    """

    setup: Setup
    poses: PoseSet
    calibration: CalibrationResult
    next: NextBest
    not_measured: tuple[str, ...] = ()

    @property
    def warnings(self) -> tuple[str, ...]:
        """Lines the command prints as warnings."""
        out = [not_measured_words(self.not_measured)] if self.not_measured else []
        s = self.next.session
        return (*out, *(() if s is None else s.warnings))

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.setup.path, self.poses.source)

    def to_json(self) -> dict:
        return {"schema": "optcal.next/1", "converged": self.calibration.converged, **self.next.to_json()}

    def files(self) -> dict:
        """File name -> text: ``next.csv`` (the pose list with the measurer's joints) and ``next.json``."""
        from optcal.planners.session.session_export import pose_rows_csv, session_files, session_pose_list_csv

        nb = self.next
        if nb.session is not None:
            text = session_pose_list_csv(nb.session, self.setup, with_home=False)
        else:
            rows = [(label, q, a, 1) for label, q, a in zip(nb.labels, nb.q_rad, nb.q_measurer_rad, strict=True)]
            text = pose_rows_csv(nb.joint_names, nb.measurer_joint_names, rows, self.setup.chain.prismatic)
        out = {"next.csv": text, "next.json": json_text(self.to_json())}
        if nb.session is not None:
            out.update(session_files(nb.session))
        return out

    def summary(self) -> str:
        nb = self.next
        where = (
            "chained on this bolt-up from the last measured pose back to where the session began, a1..a7 at the "
            "estimate"
            if nb.session is not None
            else "in order from the last measured pose"
        )
        lines = [
            f"calibrated {nb.n_measured} measured poses ({'converged' if self.calibration.converged else 'NOT converged'})",
            f"next {nb.q_rad.shape[0]} poses ({', '.join(nb.labels)}) from {nb.pool.feasible} feasible candidates, "
            f"{where}",
            *(f"  {note}" for note in nb.notes),
            f"{'parameter':<18}{'std now':>12}{'std after':>12}{'target':>10}",
        ]
        reg = self.calibration.problem.parameters
        units = {p.name: p.unit for p in reg}
        for name, now in nb.std_now.items():
            after = nb.std_after.get(name)
            target = nb.targets.get(name)
            cell = lambda v: "-" if v is None else f"{v:.4g}"  # noqa: E731
            lines.append(f"{name:<18}{cell(now):>12}{cell(after):>12}{cell(target):>10} {units.get(name, '')}")
        if not nb.targets:
            lines.append("no [session] target_std: no stopping rule")
        elif nb.stop:
            lines.append("stop: every target met")
        elif nb.more_needed is not None:
            lines.append(
                f"targets not met ({', '.join(nb.unmet)}): about {nb.more_needed} more poses predicted "
                "(greedy from the current estimate)"
            )
        else:
            lines.append(
                f"targets not met ({', '.join(nb.unmet)}): not met within {nb.cap} more poses (the cap): "
                "loosen [session] target_std or improve the noise"
            )
        if nb.rebolt_q_rad is not None and len(nb.rebolt_q_rad):
            lines.append(
                f"{len(nb.rebolt_q_rad)} pose(s) the design wanted need another measurer branch: a new session "
                "(re-bolting the flange changes the tool frame; calibrate it as its own session); next.json "
                "lists them (rebolt_q_deg)"
            )
        if nb.session is not None:
            from optcal.planners.session.session_export import session_summary

            lines.append(session_summary(nb.session))
        return "\n".join(lines)


def next_poses(setup, data, *, n_next: int = 1, pool: int = 20000, seed: int = 0, allow_duplicates: bool = False):
    """Calibrate the measured poses ``data`` (lm, datum rule), then the ``n_next`` best next poses (``optcal next``)."""
    from optcal.planners.scoring.next_best_poses import next_best_poses
    from optcal.planners.session.resume import resume_from

    setup = as_setup(setup)
    if isinstance(data, str | Path):
        poses, not_measured = read_measured(data, setup, require_measurements=True)
    else:
        poses, not_measured = as_poses(data, setup, require_measurements=True), ()
    refuse_copies(poses, allow_duplicates)
    sessions = pose_sessions(poses)[0]
    if sessions:
        raise DataError(
            f"{poses.source}: has {len(sessions)} sessions ({', '.join(sessions)}); next plans within one "
            "mounting: give the current session's rows"
        )
    result = solve_calibration(setup, poses, method="lm")
    try:
        resume = resume_from(setup, poses, result, not_measured) if setup.measurer is not None else None
    except SetupError:  # a measurer without the closed form: no session to resume, the poses alone
        resume = None
    nb = next_best_poses(
        setup,
        result.problem,
        result.x,
        n_next,
        identifiability=result.identifiability,
        pool_size=pool,
        seed=seed,
        resume=resume,
    )
    return NextPoses(setup, poses, result, nb, not_measured)
