"""The ``validate`` job: a calibration's errors on independent poses, three ways, with ISO 9283 figures.

::

    import optcal
    val = optcal.validate("examples/setup.toml", "out/cal/calibration.json", "day2.csv")
    val.write("out/val")                 # validation.json (schema optcal.validation/1)
    print(val.summary())

The three predictions (:mod:`optcal.results.validation`): the calibrated model
as is, the calibrated robot with base and tool re-registered on the data, and
the nominal robot re-registered the same way (the "before").
"""

from __future__ import annotations

from dataclasses import dataclass

from optcal.app.job_inputs import as_poses, as_setup
from optcal.app.job_result import ReportedResult
from optcal.errors import DataError
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.pose_set import PoseSet, duplicate_rows
from optcal.files.setup_file import Setup
from optcal.results.calibration_file import CalibratedModel, calibrated_model
from optcal.results.data_fingerprint import pose_digests
from optcal.results.validation import ValidationResult, error_figures, validate_model

__all__ = ["Validation", "validate", "validation_table"]

CASE_WORDS = {
    "nominal_reregistered": "before: nominal, re-registered",
    "calibrated_as_is": "calibrated, as is",
    "calibrated_reregistered": "calibrated, re-registered",
}


def _cell(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def validation_table(result: ValidationResult) -> list[str]:
    """The before/after table: per case mean, rms, max, p95 of the position [mm] and orientation [deg] errors."""
    # 9 wide: a 3-digit figure in exponent form (8.67e-14, 1.01e+03) keeps a space before it
    head = f"{'':<32}{'position mm':^36}{'orientation deg':^36}"
    cols = "".join(f"{k:>9}" for k in ("mean", "rms", "max", "p95"))
    lines = [head, f"{'':<32}{cols}{cols}"]
    for name in CASE_WORDS:
        errors = result.case(name).errors
        row = f"{CASE_WORDS[name]:<32}"
        for values in (errors.position_mm, errors.orientation_deg):
            fig = error_figures(values) or {}
            row += "".join(f"{_cell(fig.get(k)):>9}" for k in ("mean", "rms", "max", "p95"))
        lines.append(row)
    lines.append(
        f"{'noise floor (sigma*sqrt(3))':<32}{'':>9}{_cell(result.noise_floor_mm):>9}{'':>18}"
        f"{'':>9}{_cell(result.noise_floor_deg):>9}"
    )
    return lines


@dataclass(frozen=True)
class Validation(ReportedResult):
    """The ``validate`` job's result.

    Attributes:
        setup: the setup; poses: the validation measurements; model: the calibration read back.
        result: the three predictions (:class:`~optcal.results.validation.ValidationResult`).
    """

    setup: Setup
    poses: PoseSet
    model: CalibratedModel
    result: ValidationResult

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(p for p in (self.setup.path, self.poses.source, self.model.source) if p != "<memory>")

    @property
    def shared_poses(self) -> int | None:
        """How many validation poses the calibration fitted (0: independent; None: the file keeps no digests)."""
        fitted = (self.model.data or {}).get("pose_digests")
        if not isinstance(fitted, list):
            return None
        p, known = self.poses, set(map(str, fitted))
        return sum(d in known for d in pose_digests(p.q_rad, p.T_world_tool, p.p_markers_m))

    def to_json(self) -> JsonObject:
        """``validation.json`` (schema ``optcal.validation/1``), with ``shared_poses``: the validation poses the
        calibration fitted (null: not known)."""
        return {**self.result.to_json(), "shared_poses": self.shared_poses}

    def files(self) -> dict:
        """File name -> text: ``validation.json``."""
        return {"validation.json": json_text(self.to_json())}

    def render_report(self):
        from optcal.reports.validation_report import render_validation_report

        return render_validation_report(self.result)

    def summary(self) -> str:
        r = self.result
        lines = [f"validation on {len(r.labels)} poses of {r.source} (calibration {r.calibration}):"]
        if self.shared_poses:
            lines.append(
                f"  WARNING: {self.shared_poses} of these {len(r.labels)} poses are the calibration's own (its data): "
                "on them the figures are fit residuals, not predictions; validate on poses it has not seen"
            )
        lines += [f"  warning: {w}" for w in r.warnings]
        lines += ["  " + line for line in validation_table(r)]
        for name in ("calibrated_reregistered", "nominal_reregistered"):
            case = r.case(name)
            if not case.converged:
                lines.append(f"  WARNING: the re-registration of '{CASE_WORDS[name]}' did not converge ({case.solver_message})")
        rr = r.case("calibrated_reregistered")
        for prefix, mm, deg in rr.shift:
            lines.append(f"  re-registered {prefix}: {mm:.3g} mm, {deg:.3g} deg from the calibration's")
        std = rr.frame_std
        if rr.frames_determined(r.sigma_position_mm, r.sigma_orientation_deg) is False and std is not None:
            lines.append(
                f"  WARNING: these poses determine base and tool poorly (std up to {std[0]:.3g} mm, "
                f"{std[1]:.3g} deg): the re-registered errors are optimistic for every model; re-register "
                "on poses spread in position and orientation, or read 'as is'"
            )
        iso, before = r.case("calibrated_reregistered").iso, r.case("nominal_reregistered").iso
        if iso is not None and before is not None:
            lines.append(
                f"  ISO 9283 ({len(iso.poses)} poses, {min(p.n_cycles for p in iso.poses)}+ cycles): "
                f"max AP {max(p.AP_mm for p in before.poses):.3g} mm before -> {max(p.AP_mm for p in iso.poses):.3g} mm "
                f"after; max RP {max(p.RP_mm for p in iso.poses):.3g} mm"
            )
        return "\n".join(lines)


def validate(setup, calibration, data, *, session: str | None = None, max_evaluations: int = 200) -> Validation:
    """Validate a calibration on independent measured poses (``optcal validate``).

    Args:
        setup: a setup file (TOML) or :class:`~optcal.files.setup_file.Setup` (the calibration's).
        calibration: a ``calibration.json`` (or its folder), a :class:`~optcal.app.calibrate_job.Calibration`,
            a :class:`~optcal.results.calibration_result.CalibrationResult` or a parsed document.
        data: the validation measurements (file, :class:`PoseSet` or :class:`~optcal.app.simulate_job.Simulation`);
            a ``cycle`` column or repeated pose labels add the ISO 9283 figures.
        session: the calibration's session whose base the "as is" case uses (needed with several).
        max_evaluations: cap on each re-registration's residual evaluations.
    """
    setup = as_setup(setup)
    model = calibrated_model(setup, calibration)
    poses = as_poses(data, setup, require_measurements=True)
    copies = duplicate_rows(poses)
    if copies:  # a copy would count one measured pose twice in every figure (and fit it twice when re-registering)
        a, b = copies[0]
        raise DataError(
            f"{poses.source}: poses {a} and {b} are identical rows (joints and measurement; {len(copies)} copied row(s) in "
            "all): a copy, not a second measurement; remove the copies (repeated cycles of a pose differ by their noise)"
        )
    return Validation(setup, poses, model, validate_model(setup, model, poses, session, max_evaluations))
