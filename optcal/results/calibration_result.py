"""The result of a calibration: estimates, uncertainties, residuals, convergence, JSON.

Schema ``optcal.calibration/2`` (written by ``optcal calibrate`` as
``calibration.json``); see the README for every field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from optcal.files.frame_names import FrameNames, frame_names
from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.units import m_to_mm, rad_to_deg, transform_to_xyz_rpy
from optcal.identification.identifiability import Identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.parameters import FRAME_COMPONENTS
from optcal.results.data_fingerprint import data_fingerprint
from optcal.results.fit_records import AppliedTorques, NoiseFromData, TwoStepRecord, fit_records_json
from optcal.results.joint_compliance import compliance_section
from optcal.results.noise_check import NoiseCheck, NoiseVerdict, noise_check, noise_verdict
from optcal.results.outliers import ROBUST_SCALE, FlaggedPose, OutlierReport
from optcal.results.pose_residuals_file import pose_rows_csv
from optcal.results.residual_stats import ResidualStats, residual_stats  # noqa: F401 (their old home)
from optcal.results.solver_report import SolverReport

__all__ = [
    "JSON_MAX_POSES",
    "NOMINAL_START",
    "POSE_RESIDUALS_FILE",
    "SCHEMA",
    "STD_KINDS",
    "CalibrationResult",
]

SCHEMA = "optcal.calibration/2"
# Per-pose arrays (residuals after, outlier statistics) go into the JSON up to this many
# poses; above it into POSE_RESIDUALS_FILE beside it, which the JSON names (10^6 poses
# would make an 80 MB JSON).
JSON_MAX_POSES = 10_000
POSE_RESIDUALS_FILE = "pose_residuals.csv"
RPY_SINGULAR_DEG = 1.0  # |pitch| this close to 90 deg: rpy angles are ill-defined, read the matrix

# What a reported std is: one of these, named in the result, its JSON, summary and report.
NOMINAL_START = "the setup's nominal base and tool, zero offsets"
"""How a fit started without frames found from the data (:attr:`CalibrationResult.start`)."""
STD_KINDS = {
    "cramer_rao": "Cramér–Rao: (JᵀJ)⁻¹ of the joint problem under the noise model",
    "residual_scaled": "Cramér–Rao scaled by chi2/dof (noise taken from the residuals)",
    "robust": "(JᵀWJ)⁻¹ with the robust loss's weights at the solution",
    "two_step_own": "the two-step estimator's own covariance (first order, its flat valley by a score-type "
    "interval; not the joint problem's)",
    "none": "no stds: the solver did not reach a fixed point",
}


@dataclass(frozen=True)
class CalibrationResult:
    """A solved calibration.

    Attributes:
        problem: the identification problem it solved.
        identifiability: rank, datum and what determines each parameter.
        x: (n,) estimate, SI, registry order (convention-held and fixed entries at 0).
        std: (n,) 1-sigma, SI; NaN where nothing determines it, 0 where fixed.
        covariance: (n, n) SI; NaN rows/columns where not estimated.
        solver: the :class:`SolverReport`.
        before, after: residuals at the nominal start and at the estimate.
        noise_position_mm, noise_orientation_deg: noise estimated from the residuals.
        chi2_per_dof: weighted RSS / degrees of freedom (≈ 1 when the noise model fits).
        std_from: ``"model"`` (noise model, Cramér-Rao) or ``"residuals"`` (scaled by chi2/dof).
        x0: (n,) where the solver started.
        start: how the start was found (words).
        outliers: studentised pose residuals and the flagged poses.
        loss: ``"linear"`` or the robust loss used.
        warnings: what the fit warns of (a reading of the file that fits better, a joint too
            little excited for the geometry level), set by :func:`optcal.solvers.calibration.solve_calibration`.
        two_step: the two-step's record (its echoed offsets and checks); None for ``lm``.
        applied_torques: how the loads' torques were re-evaluated (a compliance fit), or None.
        noise_from_data: the noise from the residuals the fit used instead of the setup's, or None.
        words: what to call the robots and frames (set by :func:`optcal.solvers.calibration.solve_calibration`).
        std_kind: what ``std`` and ``covariance`` are, a key of :data:`STD_KINDS`.
    """

    problem: IdentificationProblem
    identifiability: Identifiability
    x: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    solver: SolverReport
    before: ResidualStats
    after: ResidualStats
    noise_position_mm: float
    noise_orientation_deg: float | None
    chi2_per_dof: float
    std_from: str = "model"
    x0: np.ndarray | None = None
    start: str = NOMINAL_START
    outliers: OutlierReport | None = None
    loss: str = "linear"
    std_kind: str = "cramer_rao"
    warnings: tuple[str, ...] = ()
    two_step: TwoStepRecord | None = None
    applied_torques: AppliedTorques | None = None
    noise_from_data: NoiseFromData | None = None
    words: FrameNames | None = None

    @property
    def frame_names(self) -> FrameNames:
        """What to call the robots and frames (from the setup; the measurer unnamed without it)."""
        return self.words if self.words is not None else frame_names(self.problem.chain)

    @property
    def converged(self) -> bool:
        return self.solver.converged

    @property
    def dof(self) -> int:
        """Residual degrees of freedom: data and prior rows minus estimated parameters."""
        n_est = int(np.count_nonzero(self.identifiability.estimated))
        return max(self.problem.n_data_rows + len(self.problem.prior_index) - n_est, 1)

    @property
    def noise_check(self) -> NoiseCheck:
        """Does the noise model fit the residuals (:mod:`optcal.results.noise_check`, the one rule)."""
        return noise_check(self.chi2_per_dof, self.dof)

    @property
    def noise_verdict(self) -> NoiseVerdict:
        """:attr:`noise_check` in words, for this fit's method, stds, outliers and loss (the one text
        the summaries and the reports print)."""
        flagged = self.outliers is not None and bool(self.outliers.flagged.any())
        return noise_verdict(self.noise_check, self.solver.method, self.std_from, flagged, self.loss)

    @property
    def names(self) -> tuple[str, ...]:
        return self.problem.parameters.names

    def value(self, name: str) -> float:
        """Estimate of one parameter in SI (rad, m)."""
        return float(self.x[self.problem.parameters.index(name)])

    def std_of(self, name: str) -> float:
        """1-sigma of one parameter in SI (NaN where undetermined)."""
        return float(self.std[self.problem.parameters.index(name)])

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated ``(T_world_base, T_foot_tool)`` (one session; else :meth:`frame_list`)."""
        return self.problem.frames(self.x)

    def frame_list(self) -> list[tuple[str, str, str, np.ndarray]]:
        """Every calibrated frame: ``(parameter prefix, group, session, T (4, 4))``, e.g.
        ``("base.day1", "base", "day1", T_world_base)``; one base and one tool for one session."""
        p = self.problem
        T_wb, T_ft = p.session_frames(self.x)
        sessions = p.session_names or ("",)
        out = []
        for group, Ts in (("base", T_wb), ("tool", T_ft)):
            own = len(Ts) > 1
            for s, T in enumerate(Ts):
                name = sessions[s] if own else ""
                out.append((f"{group}.{name}" if name else group, group, name, T))
        return out

    def session_residuals(self) -> dict[str, tuple[ResidualStats, ResidualStats]]:
        """Session name -> residuals ``(before, after)`` of its poses (several sessions only)."""
        p = self.problem
        out = {}
        for s, name in enumerate(p.session_names):
            rows = p.session_index == s
            before, after = (
                ResidualStats(r.position_mm[rows], None if r.orientation_deg is None else r.orientation_deg[rows])
                for r in (self.before, self.after)
            )
            out[name] = (before, after)
        return out

    def robot(self) -> JsonObject:
        """What was calibrated (``robot`` in calibration.json, checked by ``optcal compare``)."""
        chain, words = self.problem.chain, self.frame_names
        return {
            "limb": words.limb,
            "joints": list(chain.joint_names),
            "joint_types": ["prismatic" if v else "revolute" for v in chain.prismatic],
            "base_link": chain.base_link,
            "tip_link": chain.tip_link,
            "measurer": words.measurer,
        }

    def correlation(self) -> tuple[tuple[str, ...], np.ndarray]:
        """Names and correlation matrix of the parameters with a (non-zero) std."""
        est = np.flatnonzero(np.isfinite(self.std) & (self.std > 0))
        C = self.covariance[np.ix_(est, est)]
        d = np.sqrt(np.diag(C))
        with np.errstate(invalid="ignore", divide="ignore"):
            R = C / np.outer(d, d)
        return tuple(self.names[i] for i in est), R

    def outlier_poses(self) -> list[FlaggedPose]:
        """The flagged poses, worst first: label, residuals, statistic, p-value."""
        if self.outliers is None:
            return []
        ori = self.after.orientation_deg
        rows = [
            FlaggedPose(
                pose=self.problem.pose_labels[i],
                index=int(i),
                position_mm=float(self.after.position_mm[i]),
                orientation_deg=None if ori is None else float(ori[i]),
                statistic=float(self.outliers.statistic[i]),
                p_value=float(self.outliers.p_value[i]),
            )
            for i in np.flatnonzero(self.outliers.flagged)
        ]
        return sorted(rows, key=lambda r: -r.statistic)

    @property
    def per_pose_in_json(self) -> bool:
        """Whether the per-pose arrays are in :meth:`to_json` (at most :data:`JSON_MAX_POSES`
        poses), else in :meth:`pose_residuals_csv`."""
        return self.problem.n_poses <= JSON_MAX_POSES

    def pose_residuals_csv(self) -> str:
        """``pose_residuals.csv``: one row per pose (label, residuals after [mm, deg], outlier
        statistic and p-value; empty cells where there are none)."""
        out, labels = self.outliers, self.problem.pose_labels
        values: dict[str, np.ndarray | None] = {"position_mm": self.after.position_mm}
        values["orientation_deg"] = self.after.orientation_deg
        values["outlier_statistic"] = None if out is None else out.statistic
        values["outlier_p_value"] = None if out is None else out.p_value
        return pose_rows_csv(labels, values)

    def _per_pose_json(self) -> tuple[JsonObject, JsonValue]:
        """``(pose_residuals_after, statistic_per_pose)`` of the JSON: arrays, or the CSV's name."""
        if not self.per_pose_in_json:
            ref: JsonObject = {"file": POSE_RESIDUALS_FILE, "n_poses": self.problem.n_poses}
            return (
                {**ref, "columns": ["pose", "position_mm", "orientation_deg"]},
                {**ref, "column": "outlier_statistic"},
            )
        after: JsonObject = {
            "position_mm": [float(v) for v in self.after.position_mm],
            "orientation_deg": None
            if self.after.orientation_deg is None
            else [float(v) for v in self.after.orientation_deg],
        }
        stats = None if self.outliers is None else [float(v) for v in self.outliers.statistic]
        return after, stats

    def _std_display(self, i: int) -> float | None:
        s = self.std[i]
        return None if not np.isfinite(s) else float(s * self.problem.parameters[i].to_display)

    def _frame_json(self, prefix: str, T: np.ndarray) -> JsonObject:
        reg = self.problem.parameters
        xyz, rpy = transform_to_xyz_rpy(T)
        idx = [reg.index(f"{prefix}.{c}") for c in FRAME_COMPONENTS]
        return {
            "xyz_mm": [float(v) for v in m_to_mm(xyz)],
            "rpy_deg": [float(v) for v in rad_to_deg(rpy)],
            "rpy_near_singular": bool(abs(abs(rad_to_deg(rpy[1])) - 90.0) < RPY_SINGULAR_DEG),
            "rotation_matrix": [[float(v) for v in row] for row in T[:3, :3]],
            "std_xyz_mm": [self._std_display(i) for i in idx[:3]],
            "std_rot_deg": [self._std_display(i) for i in idx[3:]],
            "error_xyz_mm": [float(m_to_mm(self.x[i])) for i in idx[:3]],
            "error_rot_deg": [float(rad_to_deg(self.x[i])) for i in idx[3:]],
            "determined_by": [self.identifiability.determined_by[i] for i in idx],
        }

    def _estimates_json(self) -> tuple[JsonObject, JsonObject]:
        """``(offsets, parameters)`` of the JSON: each offset and each parameter in display units."""
        reg = self.problem.parameters
        ident = self.identifiability
        offsets = {}
        for i in reg.group_indices("offset"):
            p = reg[i]
            unit = p.unit  # deg, or mm for a prismatic joint
            offsets[p.joint] = {
                f"value_{unit}": float(self.x[i] * p.to_display),
                f"std_{unit}": self._std_display(i),
                "identifiable": bool(ident.identifiable[i]),
                "determined_by": ident.determined_by[i],
            }
        params = {}
        for i, p in enumerate(reg):
            params[p.name] = {
                "value": float(self.x[i] * p.to_display),
                "std": self._std_display(i),
                "unit": p.unit,
                "identifiable": bool(ident.identifiable[i]),
                "determined_by": ident.determined_by[i],
                "prior_std": None if p.prior_std is None else float(p.prior_std * p.to_display),
            }
        return offsets, params

    def _sessions_json(self, frames: Mapping[str, JsonValue]) -> JsonObject:
        """Session name -> its poses, frames and residuals (empty for one session)."""
        sessions = {}
        for s, (name, (before, after)) in enumerate(self.session_residuals().items()):
            sessions[name] = {
                "n_poses": int(np.count_nonzero(self.problem.session_index == s)),
                "base": frames[f"base.{name}"],
                **({"tool": frames[f"tool.{name}"]} if f"tool.{name}" in frames else {}),
                "residuals": {"before": before.to_json(), "after": after.to_json()},
            }
        return sessions

    def _markers_json(self) -> JsonObject:
        """Marker label -> its calibrated position in the tool frame [mm] and std."""
        reg = self.problem.parameters
        markers: dict[str, JsonValue] = {}
        for k, label in enumerate(self.problem.marker_labels):
            idx = [reg.index(f"marker.{label}.{c}") for c in "xyz"]
            markers[label] = {
                "xyz_mm": [float(v) for v in m_to_mm(self.problem.marker_xyz(self.x)[k])],
                "std_mm": [self._std_display(i) for i in idx],
                "determined_by": [self.identifiability.determined_by[i] for i in idx],
            }
        return markers

    def _outlier_test_json(self, per_pose_statistic: JsonValue) -> JsonObject | None:
        if self.outliers is None:
            return None
        return {
            "statistic": f"studentised pose residual, chi-square with {self.outliers.dof} dof",
            "alpha": self.outliers.alpha,
            "threshold_p": self.outliers.alpha / self.problem.n_poses,
            "statistic_per_pose": per_pose_statistic,
        }

    def to_json(self) -> JsonObject:
        """The ``optcal.calibration/2`` document (lengths in mm, angles in deg)."""
        reg = self.problem.parameters
        ident = self.identifiability
        offsets, params = self._estimates_json()
        names, R = self.correlation()
        frames = {prefix: self._frame_json(prefix, T) for prefix, _, _, T in self.frame_list()}
        sessions = self._sessions_json(frames)
        per_pose_after, per_pose_statistic = self._per_pose_json()
        noise = self.problem.noise
        markers = self._markers_json()
        compliance = {}
        if reg.group_indices("compliance").size:
            compliance = {"compliance": compliance_section(reg, self.x, self.std, ident)}
        return {
            "schema": SCHEMA,
            "method": self.solver.method,
            "converged": self.converged,
            "offsets": offsets,
            "robot": self.robot(),
            **compliance,
            "base": frames.get("base"),
            "tool": frames.get("tool"),
            **({"sessions": sessions} if sessions else {}),
            **({"markers": markers} if markers else {}),
            "identifiability": ident.to_json(),
            "residuals": {"before": self.before.to_json(), "after": self.after.to_json()},
            "noise_estimate": {
                "position_mm": self.noise_position_mm,
                "orientation_deg": self.noise_orientation_deg,
            },
            "noise_model": {
                "position_mm": float(m_to_mm(noise.sigma_position_m)),
                "orientation_deg": float(rad_to_deg(noise.sigma_orientation_rad)),
            },
            "chi2_per_dof": self.chi2_per_dof,
            "std_from": self.std_from,
            "std_kind": self.std_kind,
            "start": self.start,
            "n_poses": self.problem.n_poses,
            "orientation_measured": self.problem.use_orientation,
            "solver": self.solver.to_json(),
            "loss": {"name": self.loss, "scale_sigma": ROBUST_SCALE if self.loss != "linear" else None},
            "outliers": [o.to_json() for o in self.outlier_poses()],
            "outlier_test": self._outlier_test_json(per_pose_statistic),
            "parameters": params,
            "correlation": {"names": list(names), "matrix": [[float(v) for v in row] for row in R]},
            "pose_residuals_after": per_pose_after,
            "data": data_fingerprint(self.problem),
            **fit_records_json(self.applied_torques, self.noise_from_data, self.two_step, self.warnings),
        }

