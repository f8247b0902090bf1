"""The quick call: setup + poses in, :class:`CalibrationResult` out (:func:`solve_calibration`).

The ``calibrate`` job (:func:`optcal.calibrate`, ``optcal calibrate``) reads files, refuses copied rows,
warns of joints outside the limits, adds the held-out validation and writes the files; it calls this
solve. For the full picture build the problem yourself (:func:`build_problem`),
inspect it, then call a solver from :mod:`optcal.solvers`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.errors import ArgumentError, SetupError
from optcal.files.convention_check import check_conventions
from optcal.files.frame_names import frame_names
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import MAX_EVALUATIONS
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.identification.enough_poses import generic_rank, require_enough_poses
from optcal.identification.excitation import excitation_warnings
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.initialisation import initial_frames
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.session_rank import require_session_poses
from optcal.identification.sessions import pose_sessions
from optcal.kinematics.markers import marker_start, most_seen_marker
from optcal.results.calibration_result import NOMINAL_START, CalibrationResult
from optcal.results.fit_records import AppliedTorques, NoiseFromData
from optcal.results.noise_estimate import METHOD as NOISE_METHOD
from optcal.results.noise_estimate import robust_noise
from optcal.solvers import SOLVERS
from optcal.solvers.evaluations import Evaluations

if TYPE_CHECKING:
    from optcal.identification.identifiability import Identifiability
    from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["check_file_conventions", "solve_calibration"]


def solve_calibration(
    setup: Setup,
    poses: PoseSet,
    method: str = "lm",
    std_from: str = "model",
    backend: str = "numpy",
    loss: str = "linear",
    max_evaluations: int | None = None,
    noise_from_data: bool | None = None,
    check_units: bool = True,
) -> CalibrationResult:
    """Calibrate the setup's limb on measured poses (already read: the job :func:`optcal.calibrate` reads files).

    A setup without ``[base]`` and/or ``[tool]`` starts from frames found in
    closed form from the data (:mod:`optcal.identification.initialisation`); the result's
    ``start`` says how.

    Args:
        max_evaluations: cap on the ``lm`` solver's residual evaluations (default: the
            setup's ``[model] max_evaluations``, else 200); hitting it is "not converged".
        noise_from_data: stds and the outlier test from a robust scale of the residuals
            (:mod:`optcal.results.noise_estimate`), reported next to the model's (default: the
            setup's ``[noise] estimate``).
        check_units: before the fit, when the declared reading of the file fits far above
            the noise, try the likely unit and convention mistakes
            (:mod:`optcal.files.convention_check`).

    Raises :class:`~optcal.errors.IdentifiabilityError` when the poses
    determine fewer parameter directions than the model can identify, and
    :class:`~optcal.errors.ConventionError` when the data fit ten times better
    read with other units or another orientation convention (naming the setup keys).
    Warnings (a reading that fits better, a joint too little excited for the
    geometry level) are in ``result.warnings``.
    """
    _check_method(setup, poses, method)
    session_names, session_index = pose_sessions(poses)
    point, largest = _measured_point(poses, session_names)
    warnings: list[str] = []
    if check_units:
        warnings += check_conventions(setup, point)[1]
    warnings += excitation_warnings(setup, poses.q_rad)
    warnings += _unmodelled_loads(setup, poses)
    setup, session_base0, start = _start_frames(setup, poses, point, session_names, session_index, largest)
    problem = build_problem(setup, poses, backend=backend)
    if session_base0 is not None:
        problem = problem.replace(T_world_base0=session_base0)
    if problem.n_markers:
        problem = _marker_nominals(setup, problem)
        start = (start or NOMINAL_START) + (
            "; marker positions in closed form from the data"
        )
    require_session_poses(problem)
    # what the analysis evaluates at the nominal start, kept for the lm solve, which starts there
    seen: dict[str, Any] | None = {} if method == "lm" else None
    ident = analyse_identifiability(problem, seen=seen)
    _something_to_estimate(setup, ident)
    require_session_poses(problem, ident)
    require_enough_poses(problem, ident, generic_rank(problem))
    estimate_noise = setup.noise_from_data if noise_from_data is None else noise_from_data
    cap = max_evaluations if max_evaluations is not None else setup.max_evaluations
    if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or not 1 <= cap <= MAX_EVALUATIONS):
        raise ArgumentError("max_evaluations", f"must be a whole number in [1, {MAX_EVALUATIONS}], got {cap!r}")
    if method == "lm":
        kwargs = {} if cap is None else {"max_evaluations": cap}
        at_start = Evaluations.seen_at(problem, problem.zero(), seen or {})
        result = SOLVERS[method](problem, ident, std_from=std_from, start=start, loss=loss, evaluations=at_start, **kwargs)
        if problem.parameters.group_indices("compliance").size:
            result = _torques_at_estimate(result, ident, std_from, start, loss, kwargs)
        if estimate_noise:
            result = _with_noise_from_data(result, ident, std_from, start, loss, kwargs)
    else:
        _lm_only(setup, method, loss, noise_from_data, max_evaluations)
        result = SOLVERS[method](problem, ident, std_from=std_from, start=start)
    result = dataclasses.replace(result, words=frame_names(setup.chain, setup.measurer))
    if warnings:
        result = dataclasses.replace(result, warnings=(*result.warnings, *warnings))
    return result


def _something_to_estimate(setup: Setup, ident: Identifiability) -> None:
    """Refuse a setup that fixes everything: there is nothing to calibrate (not a lack of poses)."""
    if ident.n_estimated:
        return
    fixed = [n for n, how in zip(ident.names, ident.determined_by, strict=True) if how == "fixed"]
    raise SetupError(
        f"{setup.path}: nothing to estimate: the setup fixes every parameter ({len(fixed)} with a prior std of 0"
        f"{', e.g. ' + ', '.join(fixed[:3]) if fixed else ''}) and the datum holds the rest; remove the 0 priors of "
        "what to calibrate"
    )


def _check_method(setup: Setup, poses: PoseSet, method: str) -> None:
    """Refuse what ``method`` cannot fit on these poses, before any work."""
    if method not in SOLVERS:
        raise ArgumentError("method", f"must be one of {', '.join(SOLVERS)}, got '{method}'")
    if poses.T_world_tool is None:
        raise SetupError(f"{poses.source}: calibration needs measured poses (columns x, y, z, and a, b, c)")
    if setup.parameters.group_indices("compliance").size:
        _check_loads(setup, poses, method)  # with [model] gravity the limb's weight loads it too
    if poses.p_markers_m is not None and method != "lm":
        raise ArgumentError("method", f"'{method}' fits one measured point per pose; with several markers use 'lm'")
    if pose_sessions(poses)[0] and method != "lm":
        raise ArgumentError("method", f"'{method}' fits one base frame; with several sessions use 'lm'")
    if method == "two-step" and setup.parameters.group_indices("geom").size:
        raise ArgumentError(
            "method",
            "'two-step' (the paper's algorithm) estimates offsets, base and tool only; use 'lm' for "
            '[model] geometry = "lengths" or "full"',
        )


def check_file_conventions(setup: Setup, poses: PoseSet) -> list[str]:
    """The unit and convention check ``calibrate`` runs on a measurement file
    (:func:`~optcal.files.convention_check.check_conventions` on one measured point per pose, one
    session's poses): its warnings, or a :class:`~optcal.errors.ConventionError` naming the setup key.
    ``validate`` and ``compensate`` run it on the files they read, so a file in another unit or
    orientation convention is named there too, not turned into errors of hundreds of mm."""
    return check_conventions(setup, _measured_point(poses, pose_sessions(poses)[0])[0])[1]


def _measured_point(poses: PoseSet, session_names: Sequence[str]) -> tuple[PoseSet, int | None]:
    """The poses with one measured point each (with markers, the one seen in most poses) and, with
    several sessions, only the largest session's (the unit and convention checks fit one base);
    with the index of that session."""
    point = poses
    if poses.p_markers_m is not None:
        k, seen = most_seen_marker(poses.p_markers_m)
        point = dataclasses.replace(poses.subset(np.flatnonzero(seen)), p_markers_m=None, marker_labels=())
        T_point = point.measured_T_world_tool.copy()
        T_point[:, :3, 3] = poses.p_markers_m[seen, k]
        point = dataclasses.replace(point, T_world_tool=T_point)
    if not session_names:
        return point, None
    point_names, point_index = pose_sessions(point)
    if point_index is None:  # the point poses are of one session already
        return point, session_names.index(str(point.extra["session"][0]).strip())
    biggest = int(np.argmax(np.bincount(point_index)))
    return point.subset(np.flatnonzero(point_index == biggest)), session_names.index(point_names[biggest])


def _start_frames(
    setup: Setup,
    poses: PoseSet,
    point: PoseSet,
    session_names: Sequence[str],
    session_index: np.ndarray | None,
    largest: int | None,
) -> tuple[Setup, np.ndarray | None, str | None]:
    """``(setup with nominal base and tool, each session's base (S, 4, 4) or None, how the start was
    found or None)``: the setup's frames, else found in closed form from the data."""
    start = session_base0 = None
    # with several sessions (names, each pose's session and the largest one's all given)
    if session_index is not None and largest is not None and setup.base.T_nominal is None:
        session_base0, start = _session_bases(setup, poses, session_names, session_index)
        # the tool is then fitted on the largest session (``point``) with that session's base
        setup = dataclasses.replace(setup, base=dataclasses.replace(setup.base, T_nominal=session_base0[largest]))
    if setup.base.T_nominal is None or setup.tool.T_nominal is None:
        T_wb, T_ft, how = initial_frames(
            setup.chain,
            point.q_rad,
            point.measured_T_world_tool,
            poses.has_orientation,
            setup.base.T_nominal,
            setup.tool.T_nominal,
        )
        setup = dataclasses.replace(
            setup,
            base=dataclasses.replace(setup.base, T_nominal=T_wb),
            tool=dataclasses.replace(setup.tool, T_nominal=T_ft),
        )
        start = f"{how}, zero offsets"
    return setup, session_base0, start


def _lm_only(
    setup: Setup, method: str, loss: str, noise_from_data: bool | None, max_evaluations: int | None
) -> None:
    """What only the ``lm`` solver has: a robust loss, noise from the data, an evaluation cap."""
    if loss != "linear":
        raise ArgumentError("loss", f"'{loss}' needs method 'lm' (the paper's two-step algorithm has no robust loss)")
    if noise_from_data:
        raise ArgumentError("noise_from_data", f"needs method 'lm', not '{method}'")
    if noise_from_data is None and setup.noise_from_data:
        raise SetupError(f"{setup.path}: [noise] estimate = true needs method 'lm', not '{method}'")
    if max_evaluations is not None:
        raise ArgumentError("max_evaluations", f"caps the 'lm' solver; method '{method}' has none")


TORQUE_ITERATIONS = 5  # re-evaluations of tau at the estimate (each contracts by about c·|dtau/dx|)


def _check_loads(setup: Setup, poses: PoseSet, method: str) -> None:
    """Compliance needs loaded poses and the joint solver."""
    wrench = getattr(poses, "wrench", None)
    if (wrench is None or not np.any(wrench)) and not getattr(setup, "gravity", False):
        raise SetupError(
            f"{setup.path}: [model] compliance = true needs loaded poses, but {poses.source} has "
            f"{'no wrench columns' if wrench is None else 'no non-zero wrench'}; add the applied wrench "
            "as columns fx, fy, fz [N] (and mx, my, mz [N·m]) to the loaded rows, or set "
            "[model] compliance = false"
        )
    if method != "lm":
        raise ArgumentError("method", f"'{method}' does not identify compliances ([model] compliance); use 'lm'")


def _unmodelled_loads(setup: Setup, poses: PoseSet) -> list[str]:
    """A word when the file's wrench columns load rows the rigid model cannot explain ([model] compliance off)."""
    wrench = getattr(poses, "wrench", None)
    if wrench is None or setup.parameters.group_indices("compliance").size:
        return []
    loaded = np.flatnonzero(np.any(wrench != 0.0, axis=1))
    if not loaded.size:
        return []
    labels = poses.labels or tuple(str(i + 1) for i in range(poses.n_poses))
    shown = ", ".join(labels[i] for i in loaded[:5]) + (f" and {loaded.size - 5} more" if loaded.size > 5 else "")
    return [
        f"{poses.source}: {loaded.size} of {poses.n_poses} poses carry a wrench (fx … mz: poses {shown}) but "
        "[model] compliance = false: the rigid model ignores it, so their deflection shows as residual (outliers "
        "there are the load, not bad measurements); set [model] compliance = true to identify the joints' "
        "compliance, or calibrate on the unloaded poses"
    ]


def _torques_at_estimate(
    result: CalibrationResult,
    ident: Identifiability,
    std_from: str,
    start: str | None,
    loss: str,
    kwargs: Any,
) -> CalibrationResult:
    """Refit with ``tau`` re-evaluated at the estimate until it is steady (module
    :mod:`optcal.identification.identification_problem`: tau is data of each fit)."""
    from optcal.solvers import solve_lm

    first, refits = result, 0
    for _ in range(TORQUE_ITERATIONS):
        refits += 1
        problem = result.problem.with_torques_at(result.x)
        change = float(np.abs(problem.tau_Nm - result.problem.tau_Nm).max(initial=0.0))
        result = solve_lm(problem, ident, x0=result.x, std_from=std_from, start=start, loss=loss, **kwargs)
        if change <= 1e-9 * max(float(np.abs(problem.tau_Nm).max(initial=0.0)), 1.0):
            break
    result = dataclasses.replace(result, before=first.before, x0=first.x0)
    return dataclasses.replace(result, applied_torques=AppliedTorques(refits, change))


def _with_noise_from_data(
    result: CalibrationResult,
    ident: Identifiability,
    std_from: str,
    start: str | None,
    loss: str,
    kwargs: Any,
) -> CalibrationResult:
    """Refit with the robust noise of the residuals (two rounds), recording both noise models.

    Each round starts from the estimate it reweights: only the weights between position and orientation
    change, so the estimate moves little (restarted from the nominal with weights a million times the
    model's, an exact fit's refit stalled far from it)."""
    model_noise, first = result.problem.noise, result
    for _ in range(2):
        noise = robust_noise(result.problem, result.x, ident.n_estimated)
        problem = result.problem.replace(noise=noise)
        result = SOLVERS["lm"](problem, ident, x0=result.x, std_from=std_from, start=start, loss=loss, **kwargs)
    recorded = NoiseFromData(
        method=NOISE_METHOD,
        position_mm=float(m_to_mm(noise.sigma_position_m)),
        orientation_deg=float(rad_to_deg(noise.sigma_orientation_rad)) if problem.use_orientation else None,
        setup_position_mm=float(m_to_mm(model_noise.sigma_position_m)),
        setup_orientation_deg=float(rad_to_deg(model_noise.sigma_orientation_rad)),
    )
    return dataclasses.replace(result, before=first.before, x0=first.x0, noise_from_data=recorded)


def _marker_nominals(setup: Setup, problem: IdentificationProblem) -> IdentificationProblem:
    """The problem with each marker's nominal position: the setup's, else the closed-form start."""
    m0 = marker_start(problem.predict(problem.zero()), problem.measured_markers, problem.marker_labels)
    given = getattr(setup, "marker_xyz_m", {}) or {}
    for k, label in enumerate(problem.marker_labels):
        if label in given:
            m0[k] = given[label]
    return problem.replace(marker_xyz0=m0)


def _session_bases(
    setup: Setup, poses: PoseSet, names: Sequence[str], index: np.ndarray
) -> tuple[np.ndarray, str]:
    """Each session's base frame in closed form from its own poses (S, 4, 4), and the words."""
    bases = []
    for s, name in enumerate(names):
        part = poses.subset(np.flatnonzero(index == s))
        if part.p_markers_m is not None or part.n_poses < 3:
            raise SetupError(
                f"{setup.path}: session '{name}' needs a [base] nominal to start from (its "
                f"{part.n_poses} pose(s) cannot give one in closed form); add [base] xyz_m, rpy_rad"
            )
        T_wb, _, how = initial_frames(
            setup.chain,
            part.q_rad,
            part.measured_T_world_tool,
            part.has_orientation,
            None,
            setup.tool.T_nominal,
        )
        bases.append(T_wb)
    return np.stack(bases), f"each session's base {how.split(',')[0]} from its own poses, zero offsets"
