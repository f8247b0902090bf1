"""From a recording to measurements: the streams read and cleaned, the clocks aligned, the plateaus averaged.

1. read the ``[recording]`` streams (:mod:`optcal.recording.recorded_streams`) and clean
   them (:mod:`optcal.recording.stream_faults`);
2. find where each is still (:mod:`optcal.recording.plateau_detection`): a limb that
   never stops is an error;
3. the coarse clock offset from the tool velocity profiles (:mod:`optcal.recording.clock_offset`),
   unless ``[recording] clock_offset_s`` gives it;
4. remove the measurer's frozen runs (repeats while the limb moves), then the
   plateaus on the limb's clock, averaged (:mod:`optcal.recording.plateau_average`);
5. calibrate the setup's model (offsets, base, tool) on the kept plateaus and
   refine the offset against the poses it predicts along the moves; then the
   plateaus again at the refined offset;
6. match the kept plateaus to a plan (:mod:`optcal.recording.plan_matching`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from optcal.errors import DataError, OptcalError
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup, with_geometry
from optcal.kinematics.forward_kinematics import fk
from optcal.recording.clock_offset import (
    AMBIGUITY_RATIO,
    GRID_S,
    MAX_REFINE_SAMPLES,
    CoarseOffset,
    RefinedOffset,
    coarse_clock_offset,
    refine_clock_offset,
    velocity_on_grid,
)
from optcal.recording.extraction_result import (
    ClockOffset,
    Extraction,
    SpeedTrace,
    StreamReport,
    wrench_in_frame,
)
from optcal.recording.measured_pose import MeasuredPose
from optcal.recording.plan_matching import PlanMatch, match_to_plan
from optcal.recording.plateau_average import Plateau, average_plateau
from optcal.recording.plateau_detection import Stillness, plateau_intervals, still_intervals, union_intervals
from optcal.recording.recorded_streams import RecordedStreams, read_streams
from optcal.recording.recording_settings import RecordingSettings, recording_settings
from optcal.recording.stream_faults import CleanStream, clean_stream, frozen_runs

__all__ = ["MAX_REFINED_JUMP_S", "TRACE_POINTS", "extract_measurements", "speed_trace"]

MAX_REFINED_JUMP_S = 0.5
"""A refined offset this far from the coarse one means the correlation picked a wrong peak: refused."""
TRACE_POINTS = 20_000  # points of the report's speed trace at most
TRACE_STEP_S = 0.02  # its finest step [s]
FROZEN_MARGIN_S = 0.1  # the limb's still stretches widened by this when telling frozen runs from rest [s]
MIN_CALIBRATION_PLATEAUS = 4  # kept plateaus the refinement's calibration needs at least


def _limb_thresholds(setup: Setup, settings: RecordingSettings) -> np.ndarray:
    return np.where(setup.chain.prismatic, settings.still_position_m, settings.still_joint_rad)


def _still(stream: CleanStream, thresholds: np.ndarray, settings: RecordingSettings) -> Stillness:
    return still_intervals(stream.time_s, stream.values, thresholds, settings.window_s, stream.gaps)


def _never_stops(setup: Setup, limb: Stillness, settings: RecordingSettings) -> DataError:
    if not np.isfinite(limb.stillest_ratio):
        where = "no window fits between the limb stream's gaps"
    else:
        name = setup.chain.joint_names[limb.stillest_column]
        where = (
            f"the stillest window, at t = {limb.stillest_time_s:.2f} s, has {name} moving "
            f"{np.degrees(limb.stillest_ptp):.3g} deg peak to peak"
        )
    return DataError(
        f"the limb never stops: no {settings.min_dwell_s:g} s with every joint within still_joint_deg = "
        f"{np.degrees(settings.still_joint_rad):.3g} deg over window_s = {settings.window_s:g} s ({where}); "
        "raise [recording] still_joint_deg if its encoders are noisier, or check limb_joint_states"
    )


def _no_plateau(
    limb: Stillness, measurer: Stillness, pose: MeasuredPose, offset_s: float, settings: RecordingSettings
) -> DataError:
    col = measurer.stillest_column
    if pose.from_joints:
        name = pose.joints.joint_names[col] if col >= 0 else "?"
        what = f"joint {name} moved {np.degrees(measurer.stillest_ptp):.3g} deg"
        limits = (
            f"still_position_mm = {settings.still_position_m * 1e3:.3g} (each measurer joint within "
            f"{np.degrees(settings.still_position_m / pose.reach_m):.3g} deg at its reach)"
        )
    else:
        what = (
            f"position {'xyz'[col]} moved {measurer.stillest_ptp * 1e3:.3g} mm"
            if 0 <= col < 3
            else f"orientation moved {np.degrees(measurer.stillest_ptp):.3g} deg (matrix entry)"
        )
        limits = (
            f"still_position_mm = {settings.still_position_m * 1e3:.3g}, still_orientation_deg = "
            f"{np.degrees(settings.still_orientation_rad):.3g}"
        )
    return DataError(
        f"no plateau found: the limb and the measurer are never still together for min_dwell_s = "
        f"{settings.min_dwell_s:g} s at clock offset {offset_s:.3f} s (limb still {limb.intervals.shape[0]} times; "
        f"the measurer's stillest window, at t = {measurer.stillest_time_s:.2f} s, {what} peak to peak, against "
        f"{limits}); raise those [recording] thresholds, or set clock_offset_s"
    )


def _grid_positions(
    stream: CleanStream, pose: MeasuredPose, grid: np.ndarray, keep: np.ndarray | None = None
) -> np.ndarray:
    """Tool positions (G, 3) [m] on ``grid`` [s, the stream's clock]: the samples ``keep`` (default all)
    interpolated there (a joint-state measurer's joints, then its forward kinematics)."""
    t = stream.time_s if keep is None else stream.time_s[keep]
    v = stream.values if keep is None else stream.values[keep]
    cols = v.shape[1] if pose.from_joints else 3
    at = np.stack([np.interp(grid, t, v[:, k]) for k in range(cols)], axis=1)
    return pose.positions(at) if pose.from_joints else at


def _coarse(
    setup: Setup, limb: CleanStream, measurer: CleanStream, pose: MeasuredPose, settings: RecordingSettings
) -> CoarseOffset:
    """The coarse offset (velocity correlation), or a DataError when it is ambiguous."""
    t0 = min(limb.time_s[0], measurer.time_s[0])
    t1 = max(limb.time_s[-1], measurer.time_s[-1])
    grid = np.arange(t0, t1 + GRID_S, GRID_S)
    q = np.stack([np.interp(grid, limb.time_s, limb.values[:, k]) for k in range(limb.values.shape[1])], axis=1)
    T_ft = setup.tool.T_nominal if setup.tool.T_nominal is not None else np.eye(4)
    p_limb = np.concatenate([(fk(setup.chain, q[a : a + 200_000]) @ T_ft)[:, :3, 3] for a in range(0, grid.size, 200_000)])
    fresh = ~measurer.repeat  # a frozen run would read as a stop: its samples are left out
    v_limb = velocity_on_grid(grid, p_limb, limb.gaps, grid)
    p_meas = _grid_positions(measurer, pose, grid, fresh)
    v_meas = velocity_on_grid(grid, p_meas, _outside(measurer, grid), grid)
    if setup.base.T_nominal is not None:  # velocities in the world frame: directions tell moves apart
        v_limb = v_limb @ setup.base.T_nominal[:3, :3].T
    else:  # no nominal base: only the speeds compare
        v_limb, v_meas = np.linalg.norm(v_limb, axis=1), np.linalg.norm(v_meas, axis=1)
    coarse = coarse_clock_offset(grid, v_limb, v_meas, settings.max_clock_offset_s)
    if coarse.second_ratio >= AMBIGUITY_RATIO:
        raise DataError(
            f"ambiguous clock offset: the tool velocity predicted from the limb and the measured one correlate almost as well at {coarse.second_offset_s:.3f} s "
            f"as at {coarse.offset_s:.3f} s ({coarse.second_ratio:.0%} of the peak: periodic moves); set [recording] "
            "clock_offset_s, or narrow max_clock_offset_s"
        )
    return coarse


def _outside(stream: CleanStream, grid: np.ndarray) -> np.ndarray:
    """The stream's gaps and the spans before and after it, as gaps (G, 2) [s]."""
    return np.r_[[[grid[0] - 1.0, stream.time_s[0]]], stream.gaps, [[stream.time_s[-1], grid[-1] + 1.0]]]


def _dilate(intervals: np.ndarray, margin: float) -> np.ndarray:
    return intervals + np.array([-margin, margin]) if intervals.size else intervals


def _moving(still: np.ndarray, offset_s: float) -> Callable[[np.ndarray], np.ndarray]:
    """``moving(t)`` of measurer stamps: the limb is not in a still stretch at ``t - offset_s``."""

    def moving(t: np.ndarray) -> np.ndarray:
        tl = t - offset_s
        k = np.searchsorted(still[:, 0], tl, "right") - 1
        inside = (k >= 0) & (tl <= still[np.clip(k, 0, None), 1]) if still.size else np.zeros(t.shape, bool)
        return ~inside

    return moving


def _measurer_stillness(
    measurer: CleanStream, pose: MeasuredPose, wrench: CleanStream | None, limb_still: Stillness,
    offset_s: float, settings: RecordingSettings,
) -> tuple[CleanStream, Stillness, np.ndarray | None]:
    """``(measurer without its frozen runs, its Stillness, the wrench's still stretches or None)``,
    each on its own clock; frozen runs are told from rest at ``offset_s`` (within the margin)."""
    margin = FROZEN_MARGIN_S  # a stop's edges within the coarse offset's error are not motion
    frozen = frozen_runs(measurer, _moving(_dilate(limb_still.intervals, margin), offset_s))
    measurer = measurer.without(frozen, "frozen") if frozen.any() else measurer
    meas_still = _still(measurer, pose.still_thresholds(settings), settings)
    wrench_still = None
    if wrench is not None:  # where the wrench has no samples it does not cut plateaus (published while loaded)
        thr = np.r_[np.full(3, settings.still_force_N), np.full(3, settings.still_moment_Nm)]
        m = settings.window_s  # the silence starts or ends a load: it does not join the still stretches
        silent = np.r_[[[-np.inf, wrench.time_s[0] - m]], wrench.gaps + [m, -m], [[wrench.time_s[-1] + m, np.inf]]]
        silent = silent[silent[:, 1] > silent[:, 0]]
        wrench_still = union_intervals(np.r_[_still(wrench, thr, settings).intervals, silent])
    return measurer, meas_still, wrench_still


def _plateaus(
    limb: CleanStream, measurer: CleanStream, pose: MeasuredPose, wrench: CleanStream | None,
    limb_still: Stillness, meas_still: Stillness, wrench_still: np.ndarray | None, offset_s: float,
    settings: RecordingSettings,
) -> tuple[np.ndarray, list[Plateau]]:
    """``(untrimmed (P, 2), plateaus)`` where every stream is still, read at ``offset_s``."""
    stretches = [limb_still.intervals, meas_still.intervals - offset_s]
    if wrench_still is not None:
        stretches.append(wrench_still - offset_s)
    still, trimmed = plateau_intervals(stretches, settings.min_dwell_s, settings.trim_s)
    if not still.shape[0]:
        raise _no_plateau(limb_still, meas_still, pose, offset_s, settings)
    plateaus = [
        average_plateau(s, w, limb, measurer, wrench, offset_s, settings, pose) for s, w in zip(still, trimmed, strict=True)
    ]
    return still, plateaus


def _distinct(plateaus: Sequence[Plateau], tolerance_rad: float) -> list[Plateau]:
    """The plateaus at distinct configurations: one per pose (loads at one pose add no geometry)."""
    out: list[Plateau] = []
    for p in plateaus:
        if all(np.abs(p.q_rad - o.q_rad).max() > tolerance_rad for o in out):
            out.append(p)
    return out


def _predictor(
    setup: Setup, plateaus: Sequence[Plateau], tolerance_rad: float
) -> tuple[Callable[[np.ndarray], np.ndarray] | None, str | None]:
    """``(predict q -> T_world_tool, None)`` of the model calibrated on the kept plateaus, or ``(None, why)``."""
    from optcal.solvers.calibration import calibrate

    kept = _distinct([p for p in plateaus if p.kept], tolerance_rad)
    if len(kept) < MIN_CALIBRATION_PLATEAUS:
        return None, (
            f"{len(kept)} kept plateaus at distinct poses; the refinement's calibration needs {MIN_CALIBRATION_PLATEAUS}"
        )
    plain = dataclasses.replace(setup, compliance=False, gravity=False)
    plain = with_geometry(plain, "offsets")
    poses = PoseSet(
        setup.chain.joint_names, np.array([p.q_rad for p in kept]), np.array([p.T_world_tool for p in kept]), True
    )
    try:
        result = calibrate(plain, poses, check_units=False)
    except OptcalError as err:
        return None, f"the calibration on the plateaus failed ({err})"
    problem, x = result.problem, result.x
    T_wb, T_ft = problem.frames(x)
    chain = problem.chain_at(x)
    dq = np.zeros(chain.n_joints)  # t = q + dq (no compliance here)
    for i in problem.parameters.group_indices("offset"):
        dq[chain.joint_names.index(problem.parameters[i].joint)] = x[i]

    def predict(q: np.ndarray) -> np.ndarray:
        return T_wb @ fk(chain, q + dq) @ T_ft

    return predict, None


def _refine(
    setup: Setup, limb: CleanStream, measurer: CleanStream, pose: MeasuredPose, still: np.ndarray,
    plateaus: Sequence[Plateau], coarse_s: float, tolerance_rad: float,
) -> tuple[RefinedOffset | None, str | None]:
    """The refined offset (or ``(None, why)``) against the calibrated model's poses along the moves."""
    predict, why = _predictor(setup, plateaus, tolerance_rad)
    if predict is None:
        return None, why
    tl = measurer.time_s - coarse_s
    k = np.searchsorted(still[:, 0], tl, "right") - 1
    in_plateau = (k >= 0) & (tl <= still[np.clip(k, 0, None), 1])
    inside = (tl > limb.time_s[0]) & (tl < limb.time_s[-1])
    for a, b in limb.gaps:
        inside &= (tl < a) | (tl > b)
    use = np.flatnonzero(inside & ~in_plateau)
    if use.size < 10:
        return None, "too few measurer samples between the plateaus"
    if use.size > MAX_REFINE_SAMPLES:  # evenly strided, before any forward kinematics
        use = use[np.linspace(0, use.size - 1, MAX_REFINE_SAMPLES).astype(int)]
    n = setup.noise
    refined = refine_clock_offset(
        predict, limb.time_s, limb.values, measurer.time_s[use], pose.poses(measurer.values[use]), k[use] + 1,
        coarse_s, n.sigma_position_m, n.sigma_orientation_rad,
    )
    if abs(refined.offset_s - coarse_s) > MAX_REFINED_JUMP_S:
        raise DataError(
            f"ambiguous clock offset: the velocity correlation says {coarse_s:.3f} s, the poses along the moves "
            f"{refined.offset_s:.3f} s; set [recording] clock_offset_s"
        )
    return refined, None


def _clean(
    streams: RecordedStreams, settings: RecordingSettings
) -> tuple[CleanStream, CleanStream, CleanStream | None]:
    """The three streams cleaned (:func:`clean_stream`), the wrench's None when not recorded."""
    gap = settings.max_gap_s
    limb = clean_stream(streams.limb.time_s, streams.limb.values, gap)
    measurer = clean_stream(streams.measurer.time_s, streams.measurer.values, gap)
    wrench = None if streams.wrench is None else clean_stream(streams.wrench.time_s, streams.wrench.values, gap)
    for s, name in ((limb, "limb"), (measurer, "measurer")):
        if s.n_samples < 3:
            raise DataError(f"the {name} stream has {s.n_samples} usable samples; a recording needs many")
    return limb, measurer, wrench


def _plan_match(
    setup: Setup, settings: RecordingSettings, plan: PoseSet | None, plateaus: Sequence[Plateau],
    wrench: CleanStream | None,
) -> PlanMatch | None:
    kept = [p for p in plateaus if p.kept]
    if plan is None or not kept:
        return None
    w = None
    if wrench is not None:
        w = np.array([wrench_in_frame(p, settings.wrench_frame, setup.measurements.wrench_frame) for p in kept])
    return match_to_plan(np.array([p.q_rad for p in kept]), plan.q_rad, settings.match_tolerance_rad, w, plan.wrench)


def extract_measurements(
    setup: Setup, recordings: Sequence[str | Path], *, settings: RecordingSettings | None = None,
    plan: PoseSet | None = None, T_flange_tcp: np.ndarray | None = None,
) -> Extraction:
    """Measurements from ``recordings`` (bag folders, ``.mcap``, ``.bag`` or CSV logs), by the module's steps.

    ``plan``: the planned pose list (``plan.csv``) to match the plateaus to; ``T_flange_tcp``:
    the tool frame the measurer reports in its flange frame (joint-state measurers; default identity).
    """
    settings = recording_settings(setup) if settings is None else settings
    streams = read_streams(setup, settings, recordings, T_flange_tcp)
    limb, measurer, wrench = _clean(streams, settings)
    raw = (
        streams.limb,
        dataclasses.replace(streams.measurer, time_s=np.empty(0), values=np.empty((0, 0))),
        streams.wrench,
    )
    epoch_ns, stamps, pose = streams.epoch_ns, streams.stamps, streams.pose
    del streams  # the raw measurer samples: an hour at 1 kHz is 350 MB
    limb_still = _still(limb, _limb_thresholds(setup, settings), settings)
    if not np.any(limb_still.intervals[:, 1] - limb_still.intervals[:, 0] >= settings.min_dwell_s):
        raise _never_stops(setup, limb_still, settings)
    warnings: list[str] = []
    coarse = refined = None
    if settings.clock_offset_s is None:
        coarse = _coarse(setup, limb, measurer, pose, settings)
        offset = coarse.offset_s
    else:
        offset = settings.clock_offset_s
    measurer, meas_still, wrench_still = _measurer_stillness(measurer, pose, wrench, limb_still, offset, settings)
    stills = (limb_still, meas_still, wrench_still)
    still, plateaus = _plateaus(limb, measurer, pose, wrench, *stills, offset, settings)
    if coarse is not None:
        refined, why = _refine(setup, limb, measurer, pose, still, plateaus, coarse.offset_s, settings.match_tolerance_rad)
        if refined is None:
            warnings.append(f"the clock offset is the coarse velocity correlation's, not refined: {why}")
        else:
            offset = refined.offset_s
            still, plateaus = _plateaus(limb, measurer, pose, wrench, *stills, offset, settings)
    clock = ClockOffset(offset, None if refined is None else refined.std_s, coarse, refined, settings.clock_offset_s is not None)
    reports = tuple(
        StreamReport.of(s, c)
        for s, c in zip(raw, (limb, measurer, wrench), strict=True)
        if s is not None and c is not None
    )
    return Extraction(
        setup,
        settings,
        tuple(str(r) for r in recordings),
        reports,
        epoch_ns,
        stamps,
        clock,
        tuple(plateaus),
        plan,
        _plan_match(setup, settings, plan, plateaus, wrench),
        tuple(warnings),
        speed_trace(limb, measurer, pose, offset),
    )


def speed_trace(limb: CleanStream, measurer: CleanStream, pose: MeasuredPose, offset_s: float) -> SpeedTrace:
    """The limb's joint speed and the measured tool speed on the limb's clock, at most
    :data:`TRACE_POINTS` points (for the report's figure)."""
    t0, t1 = limb.time_s[0], limb.time_s[-1]
    dt = max(TRACE_STEP_S, (t1 - t0) / TRACE_POINTS)
    grid = np.arange(t0, t1, dt)
    if grid.size < 2:
        grid = np.array([t0, t1])
    q = np.stack([np.interp(grid, limb.time_s, limb.values[:, k]) for k in range(limb.values.shape[1])], axis=1)
    joint = np.linalg.norm(np.gradient(q, grid, axis=0), axis=1)
    p = _grid_positions(measurer, pose, grid + offset_s)
    v = velocity_on_grid(grid, p, _outside(measurer, grid + offset_s) - offset_s, grid)
    return SpeedTrace(grid, joint, np.linalg.norm(v, axis=1))
