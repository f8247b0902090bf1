"""Validation on independent poses: the calibration as is, re-registered, and the nominal re-registered.

Three predictions of the same measured poses (a second session, another day),
each pose's error ``|p_model - p_measured|`` [mm] and orientation angle of
``R_measuredᵀ R_model`` [deg]:

- ``calibrated_as_is``: the calibrated model with its calibrated base and tool;
- ``calibrated_reregistered``: the calibrated robot (offsets, geometry and
  compliances held at the calibration's values) with base and tool
  re-registered on these data: what a re-mounted limb, or another day, needs;
- ``nominal_reregistered`` (the "before"): the nominal robot, base and tool
  re-registered the same way.

Re-registering is the identification problem with the robot's parameters
fixed and only the frames (and markers) free: built by
:func:`~optcal.identification.identification_problem.build_problem` on the
calibration's registry, solved by :func:`~optcal.solvers.lm.solve_lm` from the
calibrated frames. Several ``session`` values in the data re-register one base
per session. Mean, rms, max and the 95th percentile of each error are set
against the noise floor, ``σ·√3``: the rms of ``|noise|`` of one pose under the
setup's noise model (a re-registered model at its floor has nothing left to
learn from these poses but the frames). With repeated cycles
(:func:`~optcal.results.iso9283.cycle_groups`) each prediction also gets its
ISO 9283 figures.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import ArgumentError
from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.files.units import m_to_mm, rad_to_deg, transform_to_xyz_rpy
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.sessions import SESSION_COLUMN
from optcal.kinematics.rigid_motion import inverse_transform, log_so3
from optcal.results.calibration_file import ROBOT_GROUPS, CalibratedModel
from optcal.results.iso9283 import CycleGroups, Iso9283, cycle_groups, iso9283
from optcal.results.residual_stats import ResidualStats, residual_stats
from optcal.solvers.lm import solve_lm

if TYPE_CHECKING:
    from optcal.results.calibration_result import CalibrationResult

__all__ = ["CASES", "SCHEMA", "ValidationCase", "ValidationResult", "error_figures", "reregister", "validate_model"]

SCHEMA = "optcal.validation/1"
CASES = {
    "calibrated_as_is": "the calibrated model with its calibrated base and tool",
    "calibrated_reregistered": "the calibrated robot, base and tool re-registered on these poses",
    "nominal_reregistered": "the nominal robot (before calibration), base and tool re-registered on these poses",
}
MIN_POSES = 3  # fewest poses that re-register a base and a tool


def error_figures(v: np.ndarray | None) -> dict[str, float] | None:
    """Mean, rms, max and 95th percentile of per-pose errors (None stays None)."""
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    return {
        "mean": float(v.mean()),
        "rms": float(np.sqrt(np.mean(v**2))),
        "max": float(v.max()),
        "p95": float(np.percentile(v, 95)),
    }


@dataclass(frozen=True)
class ValidationCase:
    """One prediction of the validation poses.

    Attributes:
        name: a key of :data:`CASES`.
        problem: the problem it was evaluated on; x: (n,) its parameters (SI).
        errors: per-pose position [mm] and orientation [deg] errors.
        converged: the re-registration's solver converged (None: nothing fitted).
        frames: ``(prefix, T (4, 4))`` of the frames used (re-registered or calibrated).
        shift: per base, ``(prefix, shift [mm], rotation [deg])`` of the re-registered base
            against the calibrated one (empty when nothing was re-registered).
        iso: ISO 9283 figures of this prediction, or None (no repeated cycles).
        frame_std: ``(largest translation std [mm], largest rotation std [deg])`` of the re-registered
            frames (None when nothing was re-registered): poses that barely determine them (a small
            cube at one orientation) let base and tool absorb much of any model's error.
    """

    name: str
    problem: IdentificationProblem
    x: np.ndarray
    errors: ResidualStats
    converged: bool | None
    frames: tuple[tuple[str, np.ndarray], ...]
    shift: tuple[tuple[str, float, float], ...] = ()
    iso: Iso9283 | None = None
    solver_message: str = ""
    frame_std: tuple[float, float] | None = None

    def frames_determined(self, sigma_position_mm: float, sigma_orientation_deg: float) -> bool | None:
        """Whether the re-registered frames are known to within 10 noise sigmas (None: not re-registered)."""
        if self.frame_std is None:
            return None
        return self.frame_std[0] <= 10 * sigma_position_mm and self.frame_std[1] <= 10 * sigma_orientation_deg

    def to_json(self) -> JsonObject:
        frames: dict[str, JsonValue] = {}
        for prefix, T in self.frames:
            xyz, rpy = transform_to_xyz_rpy(T)
            frames[prefix] = {
                "xyz_mm": [float(v) for v in m_to_mm(xyz)],
                "rpy_deg": [float(v) for v in rad_to_deg(rpy)],
                "rotation_matrix": [[float(v) for v in row] for row in T[:3, :3]],
            }
        return {
            "description": CASES[self.name],
            "position_mm": error_figures(self.errors.position_mm),
            "orientation_deg": error_figures(self.errors.orientation_deg),
            "converged": self.converged,
            "solver_message": self.solver_message,
            "frames": frames,
            "base_shift": [{"frame": p, "shift_mm": s, "rotation_deg": r} for p, s, r in self.shift],
            "frames_std": None
            if self.frame_std is None
            else {"max_xyz_mm": self.frame_std[0], "max_rot_deg": self.frame_std[1]},
            "iso9283": None if self.iso is None else self.iso.to_json(),
        }


@dataclass(frozen=True)
class ValidationResult:
    """A calibration validated on independent poses (``validation.json``, :data:`SCHEMA`).

    Attributes:
        cases: the three predictions, in :data:`CASES` order.
        labels: (N,) the poses; source: the data file; calibration: the calibration's file.
        noise_floor_mm, noise_floor_deg: ``σ·√3`` of the setup's noise model (None: position-only).
        encoder_side: what the encoders read (``[measurements] encoder_side``).
    """

    cases: tuple[ValidationCase, ...]
    labels: tuple[str, ...]
    source: str
    calibration: str
    noise_floor_mm: float
    noise_floor_deg: float | None
    sigma_position_mm: float
    sigma_orientation_deg: float
    encoder_side: str = "link"

    def case(self, name: str) -> ValidationCase:
        for c in self.cases:
            if c.name == name:
                return c
        raise KeyError(f"unknown case {name!r}; valid: {', '.join(CASES)}")

    def to_json(self) -> JsonObject:
        per_pose: dict[str, JsonValue] = {"pose": list(self.labels)}
        for c in self.cases:
            ori = c.errors.orientation_deg
            per_pose[c.name] = {
                "position_mm": [float(v) for v in c.errors.position_mm],
                "orientation_deg": None if ori is None else [float(v) for v in ori],
            }
        return {
            "schema": SCHEMA,
            "calibration": self.calibration,
            "data": self.source,
            "n_poses": len(self.labels),
            "orientation_measured": self.noise_floor_deg is not None,
            "encoder_side": self.encoder_side,
            "noise_model": {"position_mm": self.sigma_position_mm, "orientation_deg": self.sigma_orientation_deg},
            "noise_floor": {
                "position_mm": self.noise_floor_mm,
                "orientation_deg": self.noise_floor_deg,
                "meaning": "sigma * sqrt(3): the rms of |noise| of one pose under the noise model",
            },
            "cases": {
                c.name: {
                    **c.to_json(),
                    "frames_determined": c.frames_determined(self.sigma_position_mm, self.sigma_orientation_deg),
                }
                for c in self.cases
            },
            "per_pose": per_pose,
        }


def _start_base(model: CalibratedModel, session: str | None) -> np.ndarray:
    if session is None and model.T_world_base is None:
        return next(iter(model.session_bases.values()))  # a start only: re-registration moves it
    return model.base(session)


def reregister(
    setup: Setup, model: CalibratedModel, poses: PoseSet, session: str | None = None, max_evaluations: int = 200
) -> CalibrationResult:
    """Base and tool (and markers) re-registered on ``poses`` with the robot held at ``model``.

    Returns the :class:`~optcal.results.calibration_result.CalibrationResult` of the frames-only fit
    (its robot parameters are ``fixed``), started from the model's frames (``session``'s base).
    """
    if poses.n_poses < MIN_POSES:
        raise ArgumentError("data", f"has {poses.n_poses} poses; re-registering base and tool needs {MIN_POSES} or more")
    fixed = model.parameters.with_priors({p.name: 0.0 for p in model.parameters if p.group in ROBOT_GROUPS})
    on = dataclasses.replace(model.on_setup(setup, _start_base(model, session)), parameters=fixed)
    problem = build_problem(on, poses)
    x0 = model.x_on(problem)
    compliant = problem.parameters.group_indices("compliance").size > 0
    if compliant:
        problem = problem.with_torques_at(x0)
    result = solve_lm(problem, analyse_identifiability(problem, x0), x0=x0, max_evaluations=max_evaluations)
    for _ in range(3 if compliant else 0):  # tau is data of each fit: re-evaluate it at the frames found
        problem = problem.with_torques_at(result.x)
        result = solve_lm(problem, analyse_identifiability(problem, result.x), x0=result.x, max_evaluations=max_evaluations)
    return result


def _shift(result: CalibrationResult, reference: np.ndarray) -> tuple[tuple[str, float, float], ...]:
    """Each re-registered base against ``reference`` (4, 4): ``(prefix, shift [mm], rotation [deg])``."""
    out = []
    for prefix, group, _, T in result.frame_list():
        if group == "base":
            angle = np.linalg.norm(log_so3((inverse_transform(reference) @ T)[:3, :3]))
            out.append((prefix, float(m_to_mm(np.linalg.norm(T[:3, 3] - reference[:3, 3]))), float(rad_to_deg(angle))))
    return tuple(out)


def _frame_std(result: CalibrationResult) -> tuple[float, float]:
    """Largest std of the re-registered frames' translations [mm] and rotations [deg] (inf: undetermined)."""
    reg = result.problem.parameters
    idx = [i for i, p in enumerate(reg) if p.group in ("base", "tool")]
    std = np.where(np.isfinite(result.std[idx]), result.std[idx], np.inf) * reg.to_display()[idx]
    length = np.array([reg[i].kind == "length" for i in idx])
    held = np.array([result.identifiability.determined_by[i] == "convention" for i in idx])
    std = np.where(held, 0.0, std)  # a datum-held component: the data say nothing, the fit moves nothing
    return float(std[length].max(initial=0.0)), float(std[~length].max(initial=0.0))


def _iso(
    problem: IdentificationProblem, x: np.ndarray, poses: PoseSet, groups: CycleGroups | None
) -> Iso9283 | None:
    """ISO 9283 figures of ``problem`` at ``x``: the commanded pose of each is the prediction at its mean joints."""
    if groups is None:
        return None
    first = np.array([np.flatnonzero(groups.pose_index == k)[0] for k in range(len(groups.labels))])
    q_mean = np.stack([poses.q_rad[groups.pose_index == k].mean(axis=0) for k in range(len(groups.labels))])
    part = problem.subset(first).replace(q_rad=q_mean, T_world_tool_measured=None, p_markers_measured=None)
    if part.parameters.group_indices("compliance").size:
        part = part.with_torques_at(x)
    return iso9283(poses.measured_T_world_tool, part.predict(x), groups, problem.use_orientation)


def validate_model(
    setup: Setup,
    model: CalibratedModel,
    poses: PoseSet,
    session: str | None = None,
    max_evaluations: int = 200,
) -> ValidationResult:
    """Validate ``model`` on measured ``poses`` (see the module docstring).

    ``session``: the calibration's mounting whose base the ``calibrated_as_is`` case uses (needed
    when the calibration has several sessions).
    """
    if poses.T_world_tool is None:
        raise ArgumentError("data", "must be a measurement file (measured x, y, z), not a pose list")
    unknown = [k for k in poses.marker_labels if k not in model.marker_xyz_m]
    if unknown:
        raise ArgumentError("data", f"has marker {unknown[0]}, which the calibration does not give; measure the calibrated markers")
    groups = cycle_groups(poses)
    one_mount = dataclasses.replace(poses, extra={k: v for k, v in poses.extra.items() if k != SESSION_COLUMN})
    as_is = model.problem(setup, one_mount, session)
    x_as_is = model.x_on(as_is)
    cases = [
        ValidationCase(
            "calibrated_as_is",
            as_is,
            x_as_is,
            residual_stats(as_is, x_as_is),
            None,
            (("base", model.base(session)), ("tool", model.T_foot_tool)),
            iso=_iso(as_is, x_as_is, poses, groups),
        )
    ]
    for name, m in (("calibrated_reregistered", model), ("nominal_reregistered", model.nominal())):
        fit = reregister(setup, m, poses, session, max_evaluations)
        cases.append(
            ValidationCase(
                name,
                fit.problem,
                fit.x,
                fit.after,
                fit.converged,
                tuple((prefix, T) for prefix, _, _, T in fit.frame_list()),
                _shift(fit, _start_base(model, session)),
                _iso(fit.problem, fit.x, poses, groups),
                fit.solver.message,
                _frame_std(fit),
            )
        )
    noise = setup.noise
    orientation = poses.has_orientation
    return ValidationResult(
        tuple(cases),
        tuple(as_is.pose_labels),
        poses.source,
        model.source,
        float(m_to_mm(noise.sigma_position_m) * np.sqrt(3.0)),
        float(rad_to_deg(noise.sigma_orientation_rad) * np.sqrt(3.0)) if orientation else None,
        float(m_to_mm(noise.sigma_position_m)),
        float(rad_to_deg(noise.sigma_orientation_rad)),
        setup.measurements.encoder_side,
    )
