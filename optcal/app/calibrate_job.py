"""The ``calibrate`` job: calibrate on measured poses; its result writes ``calibration.json``, the URDFs, the offsets.

::

    import optcal
    cal = optcal.calibrate("examples/setup.toml", "examples/measurements.csv")
    cal.write("out/cal"); cal.report("out/cal")
"""

from __future__ import annotations

from dataclasses import dataclass

from optcal.app.job_inputs import as_setup, poses_and_skipped, refuse_copies
from optcal.app.job_result import ReportedResult
from optcal.app.measured_input import not_measured_words
from optcal.errors import ArgumentError, DataError
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.pose_set import PoseSet, outside_limits
from optcal.files.setup_file import Setup
from optcal.identification.sessions import concatenate_sessions
from optcal.results.calibrated_full_urdf import calibrated_full_urdf
from optcal.results.calibrated_model import calibrated_urdf, controller_offsets_yaml, offsets_csv
from optcal.results.calibration_file import encoder_words
from optcal.results.calibration_result import POSE_RESIDUALS_FILE, CalibrationResult
from optcal.results.compliance_result import compliance_csv, compliance_yaml
from optcal.results.holdout import HoldoutValidation, holdout_validation
from optcal.solvers.calibration import solve_calibration

__all__ = ["Calibration", "calibrate"]


@dataclass(frozen=True)
class Calibration(ReportedResult):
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

    def render_report(self):
        from optcal.reports.calibration_report import render_calibration_report

        return render_calibration_report(self.result)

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
        data: a measurement file (CSV), a :class:`~optcal.files.measurement_file.PoseSet` or a :class:`~optcal.app.simulate_job.Simulation`;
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
    setup = as_setup(setup)
    if isinstance(data, list | tuple):  # several measurement files: each its own session
        if not data:
            raise ArgumentError("data", "give at least one measurement file")
        read = [poses_and_skipped(d, setup, require_measurements=True) for d in data]
        parts, skipped = [p for p, _ in read], tuple(x for _, s in read for x in s)
        poses = parts[0] if len(parts) == 1 else concatenate_sessions(parts)
    else:
        poses, skipped = poses_and_skipped(data, setup, require_measurements=True)
    refuse_copies(poses, allow_duplicates)
    outside = outside_limits(poses, setup.chain.lower_rad, setup.chain.upper_rad, prismatic=setup.chain.prismatic)
    if outside and strict:
        raise DataError(f"{outside[0]} (and {len(outside) - 1} more); fix the data or the [joints] limits_deg / limits_mm")
    warnings = outside[:10]
    if skipped:
        warnings.insert(0, not_measured_words(skipped))
    if len(outside) > 10:
        warnings.append(f"… and {len(outside) - 10} more joint values outside the limits")
    result = solve_calibration(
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
