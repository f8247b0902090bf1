"""The ``next`` job: calibrate what has been measured, then the next best poses and the stopping rule.

::

    import optcal.app.next_job as nj
    job = nj.next_poses("examples/setup.toml", "measured.csv", n_next=5)
    job.write("out/next")     # next.csv (the pose list with the measurer's a1..a7), next.json
    print(job.summary())
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from optcal.app.jobs import _no_copies, _poses, _setup
from optcal.app.output_set import write_output_set
from optcal.errors import DataError
from optcal.files.atomic_write import json_text
from optcal.files.measurement_file import write_pose_list_text
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.identification.sessions import pose_sessions
from optcal.results.calibration_result import CalibrationResult
from optcal.solvers.calibration import calibrate as _calibrate

__all__ = ["NextPoses", "next_poses"]


@dataclass(frozen=True)
class NextPoses:
    """The ``next`` job's result.

    Attributes:
        setup: the setup; poses: the measured poses; calibration: their calibration (lm, the setup's datum).
        next: the next best poses and the stopping rule (:class:`optcal.planners.scoring.next_best_poses.NextBest`).
    """

    setup: Setup
    poses: PoseSet
    calibration: CalibrationResult
    next: object

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.setup.path, self.poses.source)

    def to_json(self) -> dict:
        return {"schema": "optcal.next/1", "converged": self.calibration.converged, **self.next.to_json()}

    def files(self) -> dict:
        """File name -> text: ``next.csv`` (the pose list with the measurer's joints) and ``next.json``."""
        nb = self.next
        text = write_pose_list_text(
            nb.joint_names,
            nb.q_rad,
            {n: list(np.rad2deg(nb.q_measurer_rad[:, k])) for k, n in enumerate(nb.measurer_joint_names)},
            prismatic=self.setup.chain.prismatic,
        )
        return {"next.csv": text, "next.json": json_text(self.to_json())}

    def write(self, out_dir) -> list[Path]:
        return write_output_set(out_dir, self.files(), self.inputs)

    def summary(self) -> str:
        nb = self.next
        lines = [
            f"calibrated {nb.n_measured} measured poses ({'converged' if self.calibration.converged else 'NOT converged'})",
            f"next {nb.q_rad.shape[0]} poses from {nb.pool.feasible} feasible candidates, in order from the last measured pose",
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
        return "\n".join(lines)


def next_poses(setup, data, *, n_next: int = 1, pool: int = 20000, seed: int = 0, allow_duplicates: bool = False):
    """Calibrate the measured poses ``data`` (lm, datum rule), then the ``n_next`` best next poses (``optcal next``)."""
    from optcal.planners.scoring.next_best_poses import next_best_poses

    setup = _setup(setup)
    poses = _poses(data, setup, require_measurements=True)
    _no_copies(poses, allow_duplicates)
    sessions = pose_sessions(poses)[0]
    if sessions:
        raise DataError(
            f"{poses.source}: has {len(sessions)} sessions ({', '.join(sessions)}); next plans within one "
            "mounting: give the current session's rows"
        )
    result = _calibrate(setup, poses, method="lm")
    nb = next_best_poses(
        setup, result.problem, result.x, n_next, identifiability=result.identifiability, pool_size=pool, seed=seed
    )
    return NextPoses(setup, poses, result, nb)
