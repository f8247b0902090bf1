"""The ``rehearse`` job: a planned session in MuJoCo before the robots move, and its recording.

::

    import optcal
    job = optcal.rehearse("examples/setup.toml", "out/plan")   # the folder `optcal plan` wrote
    job.write("out/rehearsal")      # rehearsal.json, rehearsal_model.xml, recording.toml, recording/ (the bag)
    print(job.summary()); job.exit_code                       # 0 clear, 1 flagged

Files: ``rehearsal.json`` (schema ``optcal.rehearsal/1``), ``rehearsal_model.xml``
(the MuJoCo model, to open in MuJoCo's viewer), ``recording/`` (a ROS 2 bag,
mcap) and ``recording.toml`` (the ``[recording]`` table that reads it back);
with ``report``: ``report.html`` and ``figures/``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from optcal.app.job_result import ReportedResult
from optcal.app.setup_loading import load_setup
from optcal.errors import ArgumentError
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.setup_file import Setup
from optcal.synthetic.simulation import Truth, load_truth

if TYPE_CHECKING:
    from optcal.planners.rehearsal.rehearsal_result import RehearsalResult
    from optcal.planners.rehearsal.session_drive import DriveBlock

__all__ = ["Rehearsal", "rehearse", "rehearse_plan_folder"]


@dataclass(frozen=True, eq=False)
class Rehearsal(ReportedResult):
    """The ``rehearse`` job's result.

    Attributes:
        result: what the engine saw (:class:`~optcal.planners.rehearsal.rehearsal_result.RehearsalResult`).
        mjcf: the MuJoCo model's text.
        bag: the recording's files (name under the output folder -> bytes), empty without one.
        recording: the ``[recording]`` table (``recording.toml``), "" without a recording.
        checked: whether the planner's check passed first (False: ``unchecked``).
        inputs: the files read.
    """

    result: RehearsalResult
    mjcf: str
    bag: dict[str, bytes]
    recording: str
    checked: bool
    inputs: tuple[str, ...]

    @property
    def exit_code(self) -> int:
        """0 clear, 1 flagged (contact, limit, branch change): the files are written either way."""
        return self.result.exit_code

    def to_json(self) -> JsonObject:
        doc = dict(self.result.to_json())
        doc["checked"] = self.checked
        return doc

    def files(self) -> dict[str, str | bytes]:
        out: dict[str, str | bytes] = {
            "rehearsal.json": json_text(self.to_json()),
            "rehearsal_model.xml": self.mjcf,
        }
        if self.bag:
            out.update(self.bag)
            out["recording.toml"] = self.recording
        return out

    def render_report(self):
        from optcal.reports.rehearsal_report import render_rehearsal_report

        return render_rehearsal_report(self.result)

    def summary(self) -> str:
        """A few lines for the terminal: the verdict, what each robot did, the recording."""
        return _summary(self.result, self.checked)


def rehearse(
    setup,
    plan,
    truth=None,
    unchecked: bool = False,
    seed: int = 0,
    elbow_stiffness_Nm_rad: float | None = None,
    settings=None,
    record: bool = True,
    progress=None,
) -> Rehearsal:
    """Rehearse the session of the plan folder ``plan`` in MuJoCo (``optcal rehearse``).

    Args:
        setup: setup file or :class:`~optcal.files.setup_file.Setup`.
        plan: the plan folder (``leg_trajectory.yaml``, ``session.csv``; ``plan.json``, ``plan.csv``).
        truth: truth file or :class:`~optcal.synthetic.simulation.Truth`: the robot as it really is
            (offsets, base, tool); None drives the setup's nominal robot.
        unchecked: skip the planner's check of the session's waypoints (rehearse a session it refuses).
        seed: seed of the recording's instrument noise.
        elbow_stiffness_Nm_rad: null-space stiffness holding the measurer's elbow toward the plan
            [N·m/rad]; None or 0: a free elbow (overrides ``settings``).
        settings: :class:`~optcal.planners.rehearsal.rehearsal_settings.RehearsalSettings` (defaults).
        record: write the recording (the ROS 2 bag).
        progress: ``progress(step, done, total)`` callback (:class:`optcal.app.progress.Progress`), or None.
    """
    import dataclasses

    from optcal.planners.rehearsal.physics_model import build_physics_model
    from optcal.planners.rehearsal.planned_session import read_planned_session
    from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
    from optcal.planners.rehearsal.session_recording import SessionRecorder, recording_toml
    from optcal.planners.rehearsal.session_rehearsal import (
        check_planned_session,
        rehearse_session,
        true_robot,
    )

    setup = setup if isinstance(setup, Setup) else load_setup(setup)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ArgumentError("seed", f"must be a whole number >= 0, got {seed!r}")
    settings = RehearsalSettings() if settings is None else settings
    if elbow_stiffness_Nm_rad is not None:
        settings = dataclasses.replace(settings, elbow_stiffness_Nm_rad=elbow_stiffness_Nm_rad)
    truth_obj = truth if truth is None or isinstance(truth, Truth) else load_truth(truth, setup)
    session = read_planned_session(plan, setup)
    if not unchecked:
        check_planned_session(setup, session)
    limb, T_wb, T_ft, dq = true_robot(setup, truth_obj)
    physics = build_physics_model(setup, limb, T_wb, T_ft, settings)
    recorder = SessionRecorder(setup, session, settings, dq, seed=seed) if record else None
    consumers: list[Callable[[DriveBlock], None]] = [recorder] if recorder else []
    if progress is not None:
        total_ms = round(1000 * session.duration_s)
        consumers.append(lambda block: progress("rehearsing the session", min(round(1000 * block.t_s[-1]), total_ms), total_ms))
    result = rehearse_session(setup, session, truth_obj, settings, consumers, physics)
    bag: dict[str, bytes] = {}
    table = ""
    if recorder is not None:
        bag, summary = recorder.close()
        result.recording.update({**summary, "seed": seed})
        loads = any(s.wrench is not None for s in session.segments)
        table = recording_toml(setup, loads, session.wrench_frame)
    inputs = (setup.path, *session.inputs, *(() if truth is None or isinstance(truth, Truth) else (str(truth),)))
    return Rehearsal(result, physics.mjcf, bag, table, not unchecked, inputs)


def rehearse_plan_folder(setup, plan_dir, out_dir, truth=None, seed: int = 0, **kwargs) -> Path:
    """Rehearse a plan folder, write the job's files into ``out_dir`` and return the bag's folder
    (``out_dir/recording``), for ``optcal extract`` (the lab loop plan -> rehearse -> extract -> calibrate)."""
    job = rehearse(setup, plan_dir, truth=truth, seed=seed, **kwargs)
    job.write(out_dir)
    return Path(out_dir) / "recording"


def _summary(result, checked: bool) -> str:
    import numpy as np

    from optcal.files.units import m_to_mm, rad_to_deg

    doc = result.to_json()
    dev = max(result.moves, key=lambda m: m.max_deviation_rad, default=None)
    lines = [
        f"optcal rehearse: {result.duration_s:.1f} s session ({len(result.moves)} moves, {len(result.dwells)} dwells) "
        f"in MuJoCo {result.engine['mujoco']}, {result.engine['real_time_factor']:.0f}x real time"
        + ("" if checked else " (unchecked: the planner's check was skipped)"),
        f"  elbow {result.elbow}",
    ]
    if dev is not None:
        drift = [m.max_elbow_drift_rad for m in result.moves if m.max_elbow_drift_rad is not None]
        lines.append(
            f"  measurer: at most {rad_to_deg(dev.max_deviation_rad):.2f} deg from the planned a1..a7 "
            f"({dev.deviation_joint}, {dev.label})"
            + (f", elbow drift up to {rad_to_deg(max(drift)):.2f} deg" if drift else "")
            + {True: ", on its branch", False: ", LEFT its branch", None: ""}[result.branch.kept]
        )
    if np.isfinite(result.min_clearance_m):
        a, b = result.min_clearance_pair
        lines.append(f"  least distance between the bodies {m_to_mm(result.min_clearance_m):.1f} mm ({a} - {b}, t = {result.min_clearance_t_s:.2f} s)")
    for robot in ("limb", "measurer"):
        peaks = [p for p in result.torques if p.robot == robot and p.fraction is not None]
        if peaks:
            top = max(peaks, key=lambda p: p.fraction)
            lines.append(f"  {robot} torque: peak {100 * top.fraction:.0f} % of its limit ({top.joint}, {top.peak_Nm:.1f} N·m)")
    track = doc["tracking"]
    lines.append(f"  foot tracking: at most {track['foot_max_error_mm']:.2f} mm, {track['foot_max_error_deg']:.3f} deg from the commanded pose")
    moving = max(result.dwells, key=lambda d: d.limb_motion_rad, default=None)
    if moving is not None and moving.limb_motion_rad > np.deg2rad(0.01):
        lines.append(
            f"  warning: the limb is not still while it is measured: it moves up to {rad_to_deg(moving.limb_motion_rad):.2f} deg "
            f"during {moving.label} (as the controller interpolates leg_trajectory.yaml)"
        )
    lines.append(result.headline())
    return "\n".join(lines)
