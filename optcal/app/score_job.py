"""The ``score`` job: score a pose list or measurement file; its result writes ``score.json`` (and ``add.csv``).

::

    import optcal
    scored = optcal.score("examples/setup.toml", "examples/measurements.csv", add=5)
    scored.write("out/score")
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optcal.app.job_inputs import as_poses, as_setup, refuse_copies
from optcal.app.job_result import ReportedResult
from optcal.errors import DataError
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.measurement_file import write_pose_list_text
from optcal.files.pose_set import PoseSet
from optcal.identification.sessions import pose_sessions

if TYPE_CHECKING:
    from optcal.planners.scoring.score_result import DatasetScore

__all__ = ["Score", "score"]


@dataclass(frozen=True)
class Score(ReportedResult):
    """The ``score`` job's result: the scored dataset (:class:`optcal.planners.scoring.dataset_score.DatasetScore`)."""

    score: DatasetScore
    poses: PoseSet

    def to_json(self) -> JsonObject:
        return self.score.to_json()

    def files(self) -> dict:
        """File name -> text: ``score.json`` and, with poses to add, ``add.csv``."""
        out = {"score.json": json_text(self.to_json())}
        add = self.score.add
        if add is not None:
            out["add.csv"] = write_pose_list_text(
                add.joint_names,
                add.q_rad,
                {n: list(np.rad2deg(add.q_measurer_rad[:, k])) for k, n in enumerate(add.measurer_joint_names)},
                prismatic=self.score.setup.chain.prismatic,
            )
        return out

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.score.setup.path, self.poses.source)

    def render_report(self):
        from optcal.reports.score_report import render_score_report

        return render_score_report(self.score, setup=self.score.setup, poses=self.poses)

    def summary(self) -> str:
        from optcal.app.summary import score_summary

        return score_summary(self.score)


def score(
    setup,
    data,
    *,
    add: int = 0,
    pool: int = 20000,
    monte_carlo: int = 0,
    seed: int = 0,
    progress=None,
    allow_duplicates: bool = False,
    compare_plan: bool = False,
) -> Score:
    """Score a pose list or measurement file (``optcal score``): precision, gaps, poses to add.

    The D-efficiency is against the certified bound; ``compare_plan`` (``--compare-plan``) also plans
    an optimised plan of the same size and compares against it (~1 s more).
    """
    from optcal.planners.scoring.dataset_score import score_dataset

    setup = as_setup(setup)
    poses = as_poses(data, setup)
    refuse_copies(poses, allow_duplicates)
    sessions = pose_sessions(poses)[0]
    if sessions:  # the pool, the bound and the poses to add are one mounting's
        raise DataError(
            f"{poses.source}: has {len(sessions)} sessions ({', '.join(sessions)}); score rates one session "
            "at a time: give one session's rows (calibrate takes them together)"
        )
    return Score(
        score_dataset(
            setup, poses, add=add, pool_size=pool, monte_carlo_runs=monte_carlo, seed=seed, progress=progress,
            compare_plan=compare_plan,
        ),
        poses,
    )
