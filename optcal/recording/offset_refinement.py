"""The clock offset refined against the model calibrated on the plateaus (extraction's step 5).

The setup's model (offsets, base, tool; markers' positions with markers) is
calibrated on the kept plateaus at distinct poses; the measurer's samples
during the moves (between the plateaus, inside the limb's stream and outside
its gaps) are then compared with what that model predicts from the limb's
joints at ``t - offset``: the tool pose (:func:`~optcal.recording.clock_offset.pose_residuals`)
or each marker's point ``T_world_tool · m_k``
(:func:`~optcal.recording.clock_offset.point_residuals`), and the offset fitted
(:func:`~optcal.recording.clock_offset.refine_clock_offset`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from optcal.errors import DataError, OptcalError
from optcal.files.setup_file import Setup, with_geometry
from optcal.kinematics.forward_kinematics import fk
from optcal.recording.clock_offset import (
    MAX_REFINE_SAMPLES,
    RefinedOffset,
    point_residuals,
    pose_residuals,
    refine_clock_offset,
)
from optcal.recording.marker_streams import MarkerStreams
from optcal.recording.measured_pose import MeasuredPose
from optcal.recording.plateau_average import Plateau, plateau_poses
from optcal.recording.stream_faults import CleanStream

__all__ = ["MAX_REFINED_JUMP_S", "MIN_CALIBRATION_PLATEAUS", "calibrated_predictor", "refine_offset"]

MAX_REFINED_JUMP_S = 0.5
"""A refined offset this far from the coarse one means the correlation picked a wrong peak: refused."""
MIN_CALIBRATION_PLATEAUS = 4  # kept plateaus the refinement's calibration needs at least


def _distinct(plateaus: Sequence[Plateau], tolerance_rad: float) -> list[Plateau]:
    """The plateaus at distinct configurations: one per pose (loads at one pose add no geometry)."""
    out: list[Plateau] = []
    for p in plateaus:
        if all(np.abs(p.q_rad - o.q_rad).max() > tolerance_rad for o in out):
            out.append(p)
    return out


def calibrated_predictor(
    setup: Setup, plateaus: Sequence[Plateau], tolerance_rad: float
) -> tuple[Callable[[np.ndarray], np.ndarray] | None, np.ndarray, str | None]:
    """``(predict q -> T_world_tool, markers (K, 3) [m, tool frame], None)`` of the model calibrated on
    the kept plateaus, or ``(None, markers, why)``; the markers are zeros (1, 3) without several
    (one marker is the measured point: the tool frame's origin)."""
    from optcal.solvers.calibration import solve_calibration

    kept = _distinct([p for p in plateaus if p.kept], tolerance_rad)
    points = np.zeros((1, 3))
    if len(kept) < MIN_CALIBRATION_PLATEAUS:
        return None, points, (
            f"{len(kept)} kept plateaus at distinct poses; the refinement's calibration needs {MIN_CALIBRATION_PLATEAUS}"
        )
    plain = dataclasses.replace(setup, compliance=False, gravity=False)
    plain = with_geometry(plain, "offsets")
    try:
        result = solve_calibration(plain, plateau_poses(setup.chain.joint_names, kept), check_units=False)
    except OptcalError as err:
        return None, points, f"the calibration on the plateaus failed ({err})"
    problem, x = result.problem, result.x
    T_wb, T_ft = problem.frames(x)
    chain = problem.chain_at(x)
    dq = np.zeros(chain.n_joints)  # t = q + dq (no compliance here)
    for i in problem.parameters.group_indices("offset"):
        dq[chain.joint_names.index(problem.parameters[i].joint)] = x[i]

    def predict(q: np.ndarray) -> np.ndarray:
        return T_wb @ fk(chain, q + dq) @ T_ft

    return predict, problem.marker_xyz(x) if problem.n_markers else points, None


def _between_plateaus(t: np.ndarray, limb: CleanStream, still: np.ndarray, offset_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(samples, move)``: the measurer stamps ``t`` (M,) that lie between the plateaus ``still`` (P, 2)
    [limb clock] at ``offset_s``, inside the limb's stream and outside its gaps, and each one's move."""
    tl = t - offset_s
    k = np.searchsorted(still[:, 0], tl, "right") - 1
    in_plateau = (k >= 0) & (tl <= still[np.clip(k, 0, None), 1])
    inside = (tl > limb.time_s[0]) & (tl < limb.time_s[-1])
    for a, b in limb.gaps:
        inside &= (tl < a) | (tl > b)
    use = np.flatnonzero(inside & ~in_plateau)
    if use.size > MAX_REFINE_SAMPLES:  # evenly strided, before any forward kinematics
        use = use[np.linspace(0, use.size - 1, MAX_REFINE_SAMPLES).astype(int)]
    return use, k[use] + 1


def refine_offset(
    setup: Setup, limb: CleanStream, measurer: CleanStream | MarkerStreams, pose: MeasuredPose,
    still: np.ndarray, plateaus: Sequence[Plateau], coarse_s: float, tolerance_rad: float,
) -> tuple[RefinedOffset | None, str | None]:
    """The refined offset (or ``(None, why)``) against the calibrated model along the moves (module docstring)."""
    predict, points, why = calibrated_predictor(setup, plateaus, tolerance_rad)
    if predict is None:
        return None, why
    n = setup.noise
    if isinstance(measurer, MarkerStreams):
        samples = measurer.samples()
        use, move = _between_plateaus(samples.time_s, limb, still, coarse_s)
        t = samples.time_s[use]
        residuals = point_residuals(predict, samples.p_m[use], points[samples.marker[use]], n.sigma_position_m)
    else:
        use, move = _between_plateaus(measurer.time_s, limb, still, coarse_s)
        t = measurer.time_s[use]
        residuals = pose_residuals(predict, pose.poses(measurer.values[use]), n.sigma_position_m, n.sigma_orientation_rad)
    if use.size < 10:
        return None, "too few measurer samples between the plateaus"
    refined = refine_clock_offset(residuals, limb.time_s, limb.values, t, move, coarse_s)
    if abs(refined.offset_s - coarse_s) > MAX_REFINED_JUMP_S:
        raise DataError(
            f"ambiguous clock offset: the velocity correlation says {coarse_s:.3f} s, the poses along the moves "
            f"{refined.offset_s:.3f} s; set [recording] clock_offset_s"
        )
    return refined, None
