"""The jobs of optcal as Python calls, each with a typed result that writes its own files.

::

    import optcal
    plan = optcal.plan("examples/setup.toml", n_poses=30)
    plan.write("out/plan")                      # plan.csv, plan.json (exactly what `optcal plan` writes)
    sim = optcal.simulate("examples/setup.toml", plan, truth="examples/truth.toml", seed=1)
    cal = optcal.calibrate("examples/setup.toml", sim)
    cal.write("out/cal"); cal.report("out/cal")

Each argument that names a file may also be the object itself (a
:class:`~optcal.files.setup_file.Setup`, a :class:`~optcal.files.measurement_file.PoseSet`,
a :class:`Plan` or :class:`Simulation`). ``write(out_dir)`` writes exactly
the files the command line writes, all produced before any is written;
``report(out_dir)`` writes ``report.html`` and its figures.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.app.measured_input import not_measured_words, read_measured
from optcal.app.output_set import write_output_set
from optcal.app.setup_loading import load_setup
from optcal.errors import ArgumentError, DataError, OutputError
from optcal.files.atomic_write import json_text
from optcal.files.dataset_file import read_dataset
from optcal.files.json_document import JsonObject
from optcal.files.measured_rows import measured_rows
from optcal.files.measurement_file import measurements_text, parse_poses, read_poses, write_pose_list_text
from optcal.files.pose_set import PoseSet, duplicate_rows, outside_limits
from optcal.files.setup_file import Setup
from optcal.identification.sessions import concatenate_sessions, pose_sessions
from optcal.results.calibrated_full_urdf import calibrated_full_urdf
from optcal.results.calibrated_model import calibrated_urdf, controller_offsets_yaml, offsets_csv
from optcal.results.calibration_comparison import CalibrationComparison, compare_calibrations
from optcal.results.calibration_file import encoder_words, read_calibration_json
from optcal.results.calibration_result import POSE_RESIDUALS_FILE, CalibrationResult
from optcal.results.compliance_result import compliance_csv, compliance_yaml
from optcal.results.holdout import HoldoutValidation, holdout_validation
from optcal.solvers.calibration import calibrate as _calibrate
from optcal.synthetic.simulation import Truth, load_truth, simulate_measurements

if TYPE_CHECKING:
    from optcal.planners.design.load_design import LoadPlan
    from optcal.planners.plan.session_plan import SessionPlan
    from optcal.planners.scoring.score_result import DatasetScore
    from optcal.planners.session.runnable_session import RunnableSession

__all__ = [
    "Calibration",
    "Comparison",
    "Plan",
    "Score",
    "SessionCheck",
    "Simulation",
    "calibrate",
    "check_session",
    "compare",
    "plan",
    "score",
    "simulate",
]


def _setup(setup) -> Setup:
    return setup if isinstance(setup, Setup) else load_setup(setup)


def as_setup(setup) -> Setup:
    """A job's ``setup`` argument (a file or a :class:`Setup`) as a :class:`Setup`."""
    return _setup(setup)


def as_poses(data, setup: Setup, require_measurements: bool = False) -> PoseSet:
    """A job's ``data`` argument (a file, :class:`PoseSet`, :class:`Simulation` or :class:`Plan`) as a
    :class:`PoseSet` of the setup's limb (a measurement file read with the setup's ``[measurements]``)."""
    return _poses(data, setup, require_measurements)


def _no_copies(poses: PoseSet, allow_duplicates: bool) -> None:
    """Identical measured rows are copies, not measurements: they would shrink every std (refused by default)."""
    if allow_duplicates or poses.T_world_tool is None:
        return
    pairs = duplicate_rows(poses)
    if pairs:
        shown = ", ".join(f"{a} and {b}" for a, b in pairs[:3]) + (f" (and {len(pairs) - 3} more)" if len(pairs) > 3 else "")
        raise DataError(
            f"{poses.source}: poses {shown} are identical rows (joints and measurement): copies, not new "
            "measurements, would shrink every std; remove the copies, or pass --allow-duplicates if they are real"
        )


def _poses_and_skipped(data, setup: Setup, require_measurements: bool = False) -> tuple[PoseSet, tuple[str, ...]]:
    """The poses of ``data`` and the labels of its rows not measured yet (files only).

    A file is read by the streaming reader first (a complete file of any size, a few MB at a
    time); a file it refuses is read again row by row, leaving out the rows not measured yet (a
    half-filled template) and via-poses: that reader names the error where the file still fails.
    """
    if not isinstance(data, str | os.PathLike):  # poses already read (or a wrong type, named by _poses)
        return _poses(data, setup, require_measurements), ()
    try:
        return _poses(data, setup, require_measurements), ()
    except DataError:
        return read_measured(data, setup, require_measurements)


def refuse_copies(poses: PoseSet, allow_duplicates: bool) -> None:
    """A DataError naming identical measured rows (copies, not measurements) unless ``allow_duplicates``."""
    _no_copies(poses, allow_duplicates)


def _poses(data, setup: Setup, require_measurements: bool = False, argument: str = "data") -> PoseSet:
    extract_job = sys.modules.get("optcal.app.extract_job")  # an Extract exists only once it is loaded
    if extract_job is not None and isinstance(data, extract_job.Extract):
        data = data.measurements
    if isinstance(data, PoseSet):
        poses = data
    elif isinstance(data, Simulation):
        poses = data.measurements
    elif isinstance(data, Plan):
        poses = data.poses
    elif require_measurements:  # a measurement file, read with the setup's [measurements]
        return read_poses(
            data, setup.chain.joint_names, True, fmt=setup.measurements, prismatic=setup.chain.prismatic,
            argument=argument,
        )
    else:  # a measurement file in the setup's [measurements] format, or optcal's pose list
        return read_dataset(data, setup.chain.joint_names, setup.measurements, setup.chain.prismatic, argument)
    if tuple(poses.joint_names) != tuple(setup.chain.joint_names):
        raise ArgumentError(
            "data", f"has joints {', '.join(poses.joint_names)}, the setup's limb {', '.join(setup.chain.joint_names)}"
        )
    if require_measurements and poses.T_world_tool is None:
        raise DataError(f"{poses.source}: calibration needs measured poses (columns x, y, z, and a, b, c)")
    return poses


# ---------------------------------------------------------------- calibrate


@dataclass(frozen=True)
class Calibration:
    """The ``calibrate`` job's result.

    Attributes:
        setup: the setup; poses: the measurements.
        result: the calibration (estimate, stds, identifiability, residuals, solver).
        holdout: the held-out validation of every geometry level, or None.
        warnings: lines the command prints as warnings (poses outside the joint limits).
        base_joint: ``calibrated_full.urdf`` gets the measured base as a fixed joint from a ``world`` link.
    """

    setup: Setup
    poses: PoseSet
    result: CalibrationResult
    holdout: HoldoutValidation | None = None
    warnings: tuple[str, ...] = ()
    base_joint: bool = False

    @property
    def converged(self) -> bool:
        return self.result.converged

    def to_json(self) -> JsonObject:
        """``calibration.json`` (schema ``optcal.calibration/2``)."""
        doc = dict(self.result.to_json())
        if self.holdout is not None:
            doc["holdout"] = self.holdout.to_json()
        doc["encoders"] = encoder_words(self.setup)
        return doc

    def files(self) -> dict:
        """File name -> text: ``calibration.json``, ``offsets.csv``, ``controller_offsets.yaml``,
        ``calibrated.urdf`` (one per session with several), ``calibrated_full.urdf`` (the model's whole URDF,
        the chain's origins calibrated; with ``base_joint`` and several sessions one per session), with
        ``[model] compliance`` ``compliance.csv`` and ``compliance.yaml``, and above
        :data:`~optcal.results.calibration_result.JSON_MAX_POSES` poses ``pose_residuals.csv`` (named in the JSON)."""
        r = self.result
        offsets = r.x[r.problem.parameters.group_indices("offset")]
        out = {
            "calibration.json": json_text(self.to_json()),
            "offsets.csv": offsets_csv(r),
            "controller_offsets.yaml": controller_offsets_yaml(r),
        }
        if r.problem.parameters.group_indices("compliance").size:
            out["compliance.csv"] = compliance_csv(r)
            out["compliance.yaml"] = compliance_yaml(r)
        if not r.per_pose_in_json:
            out[POSE_RESIDUALS_FILE] = r.pose_residuals_csv()
        chain = r.problem.chain_at(r.x)
        if r.problem.n_sessions == 1:
            T_wb, T_ft = r.frames()
            out["calibrated.urdf"] = calibrated_urdf(chain, T_wb, T_ft, offsets)
            base = T_wb if self.base_joint else None
            out["calibrated_full.urdf"] = calibrated_full_urdf(r.problem.chain, chain, offsets, base)
            return out
        # several sessions: one URDF per mounting (its own base, the shared or its own tool)
        T_wb, T_ft = r.problem.session_frames(r.x)
        if not self.base_joint:
            out["calibrated_full.urdf"] = calibrated_full_urdf(r.problem.chain, chain, offsets)
        for s, name in enumerate(r.problem.session_names):
            tool = T_ft[s] if len(T_ft) > 1 else T_ft[0]
            out[f"calibrated.{name}.urdf"] = calibrated_urdf(chain, T_wb[s], tool, offsets)
            if self.base_joint:
                out[f"calibrated_full.{name}.urdf"] = calibrated_full_urdf(r.problem.chain, chain, offsets, T_wb[s])
        return out

    @property
    def inputs(self) -> tuple[str, ...]:
        """The files this result was computed from (never overwritten by its outputs)."""
        return (self.setup.path, *self.poses.source.split(" + "))

    def write(self, out_dir) -> list[Path]:
        """Write :meth:`files` into ``out_dir`` (:func:`~optcal.app.output_set.write_output_set`); returns the paths."""
        return write_output_set(out_dir, self.files(), self.inputs)

    def render_report(self):
        from optcal.reports.calibration_report import render_calibration_report

        return render_calibration_report(self.result)

    def report(self, out_dir) -> Path:
        """Write ``out_dir/report.html`` and ``out_dir/figures/`` (with the other files); returns the page's path."""
        write_output_set(out_dir, {**self.files(), **self.render_report().files()}, self.inputs)
        return Path(out_dir) / "report.html"

    def summary(self, truth_offsets_rad=None) -> str:
        from optcal.app.summary import calibration_summary, holdout_summary

        text = calibration_summary(self.result, truth_offsets_rad)
        return text if self.holdout is None else text + "\n" + holdout_summary(self.holdout)


def calibrate(
    setup,
    data,
    *,
    method: str = "lm",
    loss: str = "linear",
    std_from: str = "model",
    holdout: float = 0.0,
    seed: int = 0,
    strict: bool = False,
    noise_from_data: bool | None = None,
    max_evaluations: int | None = None,
    allow_duplicates: bool = False,
    base_joint: bool = False,
) -> Calibration:
    """Calibrate on measured poses (``optcal calibrate``).

    Args:
        setup: a setup file (TOML) or :class:`~optcal.files.setup_file.Setup`.
        data: a measurement file (CSV), a :class:`~optcal.files.measurement_file.PoseSet` or a :class:`Simulation`;
            or a list of them, each its own session (:mod:`optcal.identification.sessions`; a file's ``session``
            column, when it has one, names its sessions instead).
        method: ``"lm"`` (joint weighted least squares) or ``"two-step"`` (the paper's baseline).
        loss: ``"linear"``, ``"huber"``, ``"soft_l1"`` or ``"cauchy"`` (lm only).
        std_from: ``"model"`` (the noise model) or ``"residuals"``.
        holdout: fraction of poses held out to validate every geometry level (0 = none).
        seed: the held-out split's seed.
        strict: a pose outside the joint limits is an error (else a warning).
        noise_from_data: stds and the outlier test from a robust scale of the residuals
            (None: the setup's ``[noise] estimate``).
        max_evaluations: cap on the lm solver's residual evaluations (None: ``[model] max_evaluations``).
        allow_duplicates: accept identical measured rows (by default an error: copies are not measurements).
        base_joint: add the measured base to ``calibrated_full.urdf`` as a fixed joint from a ``world`` link.
    """
    setup = _setup(setup)
    if isinstance(data, list | tuple):  # several measurement files: each its own session
        if not data:
            raise ArgumentError("data", "give at least one measurement file")
        read = [_poses_and_skipped(d, setup, require_measurements=True) for d in data]
        parts, skipped = [p for p, _ in read], tuple(x for _, s in read for x in s)
        poses = parts[0] if len(parts) == 1 else concatenate_sessions(parts)
    else:
        poses, skipped = _poses_and_skipped(data, setup, require_measurements=True)
    _no_copies(poses, allow_duplicates)
    outside = outside_limits(poses, setup.chain.lower_rad, setup.chain.upper_rad, prismatic=setup.chain.prismatic)
    if outside and strict:
        raise DataError(f"{outside[0]} (and {len(outside) - 1} more); fix the data or the [joints] limits_deg / limits_mm")
    warnings = outside[:10]
    if skipped:
        warnings.insert(0, not_measured_words(skipped))
    if len(outside) > 10:
        warnings.append(f"… and {len(outside) - 10} more joint values outside the limits")
    result = _calibrate(
        setup,
        poses,
        method=method,
        std_from=std_from,
        loss=loss,
        max_evaluations=max_evaluations,
        noise_from_data=noise_from_data,
    )
    warnings += list(result.warnings)
    validation = None
    if holdout:
        validation = holdout_validation(
            setup,
            poses,
            holdout,
            seed=seed,
            loss=loss,
            max_evaluations=max_evaluations,
            noise_from_data=noise_from_data,
        )
    return Calibration(setup, poses, result, validation, tuple(warnings), base_joint)


# ---------------------------------------------------------------- plan


@dataclass(frozen=True)
class Plan:
    """The ``plan`` job's result: the planned session (:class:`optcal.planners.plan.session_plan.SessionPlan`)
    and, with ``[plan] wrench_N, wrench_Nm``, its loads (:class:`optcal.planners.design.load_design.LoadPlan`)."""

    session: SessionPlan
    loads: LoadPlan | None = None

    @property
    def poses(self) -> PoseSet:
        """The planned rows as a pose list (labels as in ``plan.csv``, with the wrench when loads are planned)."""
        s = self.session
        if self.loads is None:
            return PoseSet(s.setup.chain.joint_names, s.q_rad, labels=s.pose_labels, source="plan")
        from optcal.planners.plan.plan_files import plan_csv

        text = measured_rows(plan_csv(s, self.loads)).text  # the measured rows, not the via-poses
        return parse_poses(text, s.setup.chain.joint_names, source="plan", prismatic=s.setup.chain.prismatic)

    def to_json(self) -> JsonObject:
        doc = self.session.to_json()
        if self.loads is not None:
            doc["loads"] = self.loads.to_json(self.session.setup)
        return doc

    def files(self) -> dict:
        """File name -> text: ``plan.csv``, ``plan.json`` and, with a sweep, ``sweep.csv``."""
        from optcal.planners.plan.plan_files import plan_csv, sweep_csv

        out = {"plan.csv": plan_csv(self.session, self.loads), "plan.json": json_text(self.to_json())}
        if self.session.sweep is not None:
            out["sweep.csv"] = sweep_csv(self.session)
        if self.session.session is not None:
            from optcal.planners.session.session_export import session_files

            out.update(session_files(self.session.session, self._session_loads()))
        return out

    def _session_loads(self):
        """The loaded rows for the template (:class:`~optcal.planners.session.session_export.SessionLoads`)."""
        if self.loads is None:
            return None
        from optcal.planners.session.session_export import SessionLoads

        loaded = np.flatnonzero(np.any(self.loads.wrench_tool != 0, axis=1))
        tool = self.session.setup.measurements.wrench_frame == "tool"
        wrench = (self.loads.wrench_tool if tool else self.loads.wrench_world)[loaded]
        return SessionLoads(self.loads.pose_index[loaded], wrench, "tool" if tool else "world")

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.session.setup.path,)

    def write(self, out_dir) -> list[Path]:
        return write_output_set(out_dir, self.files(), self.inputs)

    def render_report(self):
        from optcal.reports.plan_report import render_plan_report

        return render_plan_report(self.session)

    def report(self, out_dir) -> Path:
        """Write the report with the plan's files (one output set); returns the page's path."""
        write_output_set(out_dir, {**self.files(), **self.render_report().files()}, self.inputs)
        return Path(out_dir) / "report.html"

    def summary(self) -> str:
        from optcal.app.summary import plan_summary

        text = plan_summary(self.session)
        kept = self.session.kept
        if kept is not None:
            start = f"; the session starts at the {kept.session_start}" if kept.session_start else ""
            branch = f" (the measurer's branch: {kept.branch_from})" if kept.branch_from else ""
            text += (
                f"\nkept {kept.n_poses} measured poses in the design (stds and criteria include them); "
                f"{self.session.n_poses} new poses planned{start}{branch}"
            )
        if self.session.session is not None:
            from optcal.planners.session.session_export import session_summary

            text += "\n" + session_summary(self.session.session)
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

    setup = _setup(setup)
    test_set = None if test_poses is None else _poses(test_poses, setup, argument="test_poses")
    test = None if test_set is None else test_set.q_rad
    kept_poses, taken = (None, ()) if keep is None else _poses_and_skipped(keep, setup)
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

    calibration = None
    if kept.T_world_tool is not None:
        try:
            calibration = _calibrate(setup, kept, method="lm")
        except OptcalError:
            calibration = None  # too few to calibrate: the nominal model
    try:
        return resume_from(setup, kept, calibration, taken)
    except OptcalError:  # a measurer without the closed form: planned without a resumed session
        return None


@dataclass(frozen=True)
class SessionCheck:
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

    def write(self, out_dir) -> list[Path]:
        return write_output_set(out_dir, self.files(), self.inputs)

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

    setup = _setup(setup)
    if isinstance(poses, PoseSet | Simulation | Plan):
        pose_set = _poses(poses, setup)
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


# ---------------------------------------------------------------- score


@dataclass(frozen=True)
class Score:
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

    def write(self, out_dir) -> list[Path]:
        return write_output_set(out_dir, self.files(), self.inputs)

    def render_report(self):
        from optcal.reports.score_report import render_score_report

        return render_score_report(self.score, setup=self.score.setup, poses=self.poses)

    def report(self, out_dir) -> Path:
        """Write the report with the score's files (one output set); returns the page's path."""
        write_output_set(out_dir, {**self.files(), **self.render_report().files()}, self.inputs)
        return Path(out_dir) / "report.html"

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
) -> Score:
    """Score a pose list or measurement file (``optcal score``): precision, gaps, poses to add."""
    from optcal.planners.scoring.dataset_score import score_dataset

    setup = _setup(setup)
    poses = _poses(data, setup)
    _no_copies(poses, allow_duplicates)
    sessions = pose_sessions(poses)[0]
    if sessions:  # the pool, the bound and the poses to add are one mounting's
        raise DataError(
            f"{poses.source}: has {len(sessions)} sessions ({', '.join(sessions)}); score rates one session "
            "at a time: give one session's rows (calibrate takes them together)"
        )
    return Score(
        score_dataset(
            setup, poses, add=add, pool_size=pool, monte_carlo_runs=monte_carlo, seed=seed, progress=progress
        ),
        poses,
    )


# ---------------------------------------------------------------- simulate


@dataclass(frozen=True)
class Simulation:
    """The ``simulate`` job's result: synthetic measurements of a pose list on a known robot.

    Attributes:
        measurements: the measured poses; truth: the robot they were measured on; seed: the noise's.
    """

    measurements: PoseSet
    truth: Truth
    seed: int
    inputs: tuple[str, ...] = ()
    setup: Setup | None = None

    def files(self, name: str = "measurements.csv") -> dict:
        """The measurement file, in the setup's ``[measurements]`` format (as calibrate reads it)."""
        s = self.setup
        fmt, prismatic = (None, None) if s is None else (s.measurements, s.chain.prismatic)
        carry = () if s is None or s.measurer is None else tuple(n.lower() for n in s.measurer.joint_names)
        return {name: measurements_text(self.measurements, fmt, prismatic, carry)}

    def write(self, path) -> Path:
        """Write the measurement file ``path`` (a file, as ``optcal simulate --out`` takes; nothing else
        in its folder is touched)."""
        path = Path(path)
        if path.is_dir():
            raise OutputError(f"{path}: is a folder; give the measurement file to write, e.g. {path}/measurements.csv")
        (written,) = write_output_set(path.parent, self.files(path.name), self.inputs, owned=False)
        return written


def simulate(setup, poses, *, truth, seed: int = 0, position_only: bool = False) -> Simulation:
    """Synthetic measurements of ``poses`` (a pose list, :class:`PoseSet` or :class:`Plan`) on ``truth``
    (the pose list's measurer joints, ``a1..a7``, are kept in the file, as a filled template has them).

    ``truth``: a truth file (TOML) or a :class:`~optcal.synthetic.simulation.Truth`.
    """
    setup = _setup(setup)
    pose_set = _poses(poses, setup)
    sources = (setup.path, pose_set.source) + (() if isinstance(truth, Truth) else (str(truth),))
    truth = truth if isinstance(truth, Truth) else load_truth(truth, setup)
    measured = simulate_measurements(setup, pose_set, truth, seed=seed, orientation=not position_only)
    return Simulation(measured, truth, seed, sources, setup)


# ---------------------------------------------------------------- compare


@dataclass(frozen=True)
class Comparison:
    """The ``compare`` job's result: two calibrations compared
    (:class:`~optcal.results.calibration_comparison.CalibrationComparison`)."""

    comparison: CalibrationComparison
    inputs: tuple[str, ...] = ()

    def to_json(self) -> JsonObject:
        return self.comparison.to_json()

    def files(self) -> dict:
        """File name -> text: ``compare.json``."""
        return {"compare.json": json_text(self.to_json())}

    def write(self, out_dir) -> list[Path]:
        return write_output_set(out_dir, self.files(), self.inputs)

    def summary(self) -> str:
        from optcal.app.summary import comparison_summary

        return comparison_summary(self.comparison)


def _calibration_json(doc, label: str) -> tuple[Mapping[str, Any], str]:
    if isinstance(doc, Calibration):
        return doc.to_json(), label
    if isinstance(doc, CalibrationResult):
        return doc.to_json(), label
    if isinstance(doc, dict):
        return doc, label
    return read_calibration_json(doc, label.lower())


def compare(a, b, *, alpha: float = 0.01) -> Comparison:
    """Compare two calibrations (``optcal compare``): each parameter's difference with its combined
    std, the chi-square test of "same robot, same calibration", the parameters that differ.

    ``a``, ``b``: ``calibration.json`` files (or their folders), :class:`Calibration` results or
    parsed documents.
    """
    (doc_a, label_a), (doc_b, label_b) = _calibration_json(a, "A"), _calibration_json(b, "B")
    result = compare_calibrations(doc_a, doc_b, (label_a, label_b), alpha=alpha)
    inputs = tuple(x for x in (label_a, label_b) if x not in ("A", "B"))
    return Comparison(result, inputs)
