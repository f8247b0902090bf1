"""The ``extract`` job: a lab's recording in, the measurement file calibrate reads out.

::

    import optcal
    ex = optcal.extract("setup.toml", ["session.mcap"], plan="out/plan")
    ex.write("out/extract")          # measurements.csv, extract.json
    cal = optcal.calibrate("setup.toml", ex)

The maths is the core's (:mod:`optcal.recording.extraction`); this layer
reads the plan (a plan folder, its ``plan.csv``, a :class:`~optcal.app.plan_job.Plan`
or a :class:`~optcal.files.measurement_file.PoseSet`), takes the measured tool
frame from the setup's ``[measurer_tcp]`` (the planner's table), and writes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from optcal.app.job_result import ReportedResult
from optcal.app.setup_loading import load_setup
from optcal.errors import ArgumentError
from optcal.files.atomic_write import json_text
from optcal.files.input_file import input_path
from optcal.files.json_document import JsonObject
from optcal.files.measurement_file import measurements_text, read_poses
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.recording.bag_reader import bag_files
from optcal.recording.extraction import extract_measurements
from optcal.recording.extraction_result import Extraction

__all__ = ["Extract", "extract"]

PLAN_FILE = "plan.csv"


@dataclass(frozen=True)
class Extract(ReportedResult):
    """The ``extract`` job's result: the extraction (:class:`~optcal.recording.extraction_result.Extraction`)."""

    extraction: Extraction
    inputs: tuple[str, ...] = ()

    @property
    def measurements(self) -> PoseSet:
        """The extracted measurements (what ``measurements.csv`` holds); calibrate takes this job too."""
        return self.extraction.measurements()

    def to_json(self) -> JsonObject:
        return self.extraction.to_json()

    def files(self) -> dict:
        """File name -> text: ``measurements.csv`` (the setup's ``[measurements]`` format) and ``extract.json``."""
        s = self.extraction.setup
        return {
            "measurements.csv": measurements_text(self.measurements, s.measurements, s.chain.prismatic),
            "extract.json": json_text(self.to_json()),
        }

    def render_report(self):
        from optcal.reports.extract_report import render_extract_report

        return render_extract_report(self.extraction)

    def summary(self) -> str:
        from optcal.app.extract_summary import extract_summary

        return extract_summary(self.extraction)


def _plan_poses(plan, setup: Setup) -> PoseSet | None:
    if plan is None or isinstance(plan, PoseSet):
        return plan
    if isinstance(getattr(plan, "poses", None), PoseSet):  # a Plan job's result (optcal.app.plan_job)
        return plan.poses
    path = input_path(plan, "plan", "a plan folder, its plan.csv, a Plan or a PoseSet")
    if path.is_dir():
        path = path / PLAN_FILE
    return read_poses(path, setup.chain.joint_names, prismatic=setup.chain.prismatic)


def extract(setup, recordings, *, plan=None) -> Extract:
    """Measurements from a lab's recording (``optcal extract``).

    Args:
        setup: a setup file (TOML) or :class:`~optcal.files.setup_file.Setup`; its ``[recording]``
            table names the topics (:mod:`optcal.recording.recording_settings`).
        recordings: a recording or a list of them: ROS 2 bag folders, ``.mcap`` or ``.db3`` files,
            ROS 1 ``.bag`` files, CSV logs.
        plan: the planned session to match the plateaus to: a plan folder (its ``plan.csv``),
            a pose list file, a :class:`~optcal.app.plan_job.Plan` or a :class:`PoseSet` (None: no matching).
    """
    from optcal.planners.plan.plan_settings import plan_settings

    setup = setup if isinstance(setup, Setup) else load_setup(setup)
    many = isinstance(recordings, list | tuple)
    paths = [input_path(p, "recordings", "a recording (a bag folder, .mcap, .db3, .bag or a CSV log) or a list of them")
             for p in (recordings if many else [recordings])]
    if not paths:
        raise ArgumentError("recordings", "must name at least one recording (a bag, a .mcap file or CSV logs)")
    poses = _plan_poses(plan, setup)
    extraction = extract_measurements(setup, paths, plan=poses, T_flange_tcp=plan_settings(setup).T_flange_tcp)
    inputs = [setup.path, *(str(f) for p in paths for f in (bag_files(p) if Path(p).exists() else [p]))]
    if poses is not None and poses.source not in ("plan", "<memory>"):
        inputs.append(poses.source)
    return Extract(extraction, tuple(inputs))
