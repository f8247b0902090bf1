"""One plateau averaged: the limb's joints, the measured pose (a proper rotation mean), the wrench.

Each stream's samples inside the trimmed plateau (the measurer's and the
wrench's read on the limb's clock through the clock offset) are averaged:
joints and positions arithmetically, rotations by
:func:`~optcal.recording.rotation_mean.rotation_mean` (a joint-state measurer:
the pose of its mean joints, :mod:`optcal.recording.measured_pose`). Per plateau the sample
counts and the scatter (per-axis sample std) are kept: the scatter is the
instrument's repeatability at rest. Markers on the tool body
(:mod:`optcal.recording.marker_streams`) are averaged one by one, a marker with
fewer than ``min_samples`` left out of the plateau. A plateau without a wrench sample is
unloaded (a wrench stream may be published during the loads only). A
plateau is dropped, with the reason,
when it has fewer than ``min_samples`` measurer samples (markers: no marker
with that many) or a scatter above ``max_scatter_*`` (markers: of any marker).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.pose_set import PoseSet
from optcal.recording.marker_streams import MarkerStreams
from optcal.recording.measured_pose import MeasuredPose
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.stream_faults import CleanStream

__all__ = ["Plateau", "average_plateau", "plateau_poses"]


@dataclass(frozen=True)
class Plateau:
    """A still pose of the recording.

    Attributes:
        still_s: ``(start, end)`` where both streams are still [s, limb clock, after the epoch].
        window_s: ``(start, end)`` averaged, ``still_s`` trimmed [s, limb clock].
        q_rad: (n,) mean limb joints [rad]; q_std_rad: (n,) their sample std [rad]; n_limb: samples.
        T_world_tool: (4, 4) the mean measured pose (markers: no rotation, the first marker's mean
            position, NaN when it is left out); position_std_m: (3,) per-axis sample std [m]
            (markers: the root mean square over the markers used); orientation_std_rad: (3,)
            per-axis std of the deviations from the mean rotation [rad] (markers: (0,), none);
            n_measurer: samples (markers: the fewest of a marker used).
        wrench: (6,) mean recorded wrench [N, N·m] in its recorded axes (zero without a sample: unloaded),
            or None (no wrench stream); wrench_std: (6,); n_wrench: samples.
        dropped: why the plateau is not kept, or None.
        marker_labels: (K,) the markers' numbers (empty: no markers); p_markers_m: (K, 3) their mean
            positions [m] (NaN: left out), marker_std_m: (K, 3) their per-axis sample std [m],
            n_markers: (K,) their samples; None without markers.
    """

    still_s: tuple[float, float]
    window_s: tuple[float, float]
    q_rad: np.ndarray
    q_std_rad: np.ndarray
    n_limb: int
    T_world_tool: np.ndarray
    position_std_m: np.ndarray
    orientation_std_rad: np.ndarray
    n_measurer: int
    wrench: np.ndarray | None = None
    wrench_std: np.ndarray | None = None
    n_wrench: int = 0
    dropped: str | None = None
    marker_labels: tuple[str, ...] = ()
    p_markers_m: np.ndarray | None = None
    marker_std_m: np.ndarray | None = None
    n_markers: np.ndarray | None = None

    @property
    def kept(self) -> bool:
        return self.dropped is None

    def to_json(self) -> JsonObject:
        """The plateau in extract.json's units (s, deg, mm)."""
        samples: dict[str, JsonValue] = {"limb": self.n_limb, "measurer": self.n_measurer}
        scatter: dict[str, JsonValue] = {
            "joints_deg": [math.degrees(v) for v in self.q_std_rad],
            "position_mm": [v * 1e3 for v in self.position_std_m],
            "orientation_deg": [math.degrees(v) for v in self.orientation_std_rad],
        }
        out: dict[str, JsonValue] = {
            "still_s": list(self.still_s),
            "start_s": self.window_s[0],
            "end_s": self.window_s[1],
            "samples": samples,
            "q_deg": [math.degrees(v) for v in self.q_rad],
            "scatter": scatter,
            "kept": self.kept,
            "dropped": self.dropped,
        }
        if self.p_markers_m is not None and self.marker_std_m is not None and self.n_markers is not None:
            samples["markers"] = {k: int(n) for k, n in zip(self.marker_labels, self.n_markers, strict=True)}
            out["markers_mm"] = {k: _mm(p) for k, p in zip(self.marker_labels, self.p_markers_m, strict=True)}
            scatter["markers_mm"] = {k: _mm(s) for k, s in zip(self.marker_labels, self.marker_std_m, strict=True)}
        if self.wrench is not None:
            samples["wrench"] = self.n_wrench
            out["wrench"] = [float(v) for v in self.wrench]
            scatter["wrench"] = [] if self.wrench_std is None else [float(v) for v in self.wrench_std]
        return out


def _mm(v: np.ndarray) -> list[float] | None:
    """A marker's position or scatter [mm] for JSON, None when it is left out (NaN)."""
    return [float(x) * 1e3 for x in v] if np.isfinite(v).all() else None


def _inside(stream: CleanStream, a: float, b: float) -> slice:
    return slice(int(np.searchsorted(stream.time_s, a, "left")), int(np.searchsorted(stream.time_s, b, "right")))


def _std(v: np.ndarray) -> np.ndarray:
    return v.std(axis=0, ddof=1) if v.shape[0] > 1 else np.zeros(v.shape[1])


def average_plateau(
    still_s: tuple[float, float],
    window_s: tuple[float, float],
    limb: CleanStream,
    measurer: CleanStream | MarkerStreams,
    wrench: CleanStream | None,
    offset_s: float,
    settings: RecordingSettings,
    pose: MeasuredPose | None = None,
) -> Plateau:
    """The plateau ``window_s`` (limb clock) averaged over each stream (module docstring); ``pose``:
    how the measurer's samples become poses (default: they are poses)."""
    a, b = window_s
    q = limb.values[_inside(limb, a, b)]
    n_l = q.shape[0]
    T = np.eye(4)
    p_std = o_std = scatter = np.full(3, np.nan)
    markers = None
    marker_labels: tuple[str, ...] = ()
    if isinstance(measurer, MarkerStreams):
        marker_labels = measurer.labels
        markers = measurer.average(a + offset_s, b + offset_s, settings.min_samples)
        used = markers.used
        n_m = int(markers.n[used].min()) if used.any() else 0
        T[:3, 3], o_std = markers.p_m[0], np.zeros(0)
        if used.any():
            p_std = np.sqrt(np.mean(markers.std_m[used] ** 2, axis=0))
            scatter = markers.std_m[used].max(axis=0)
    else:
        m = measurer.values[_inside(measurer, a + offset_s, b + offset_s)]
        n_m = m.shape[0]
        if n_m:
            T, p_std, o_std = (pose or MeasuredPose()).average(m)
            scatter = p_std
    w = w_std = None
    n_w = 0
    if wrench is not None:
        wv = wrench.values[_inside(wrench, a + offset_s, b + offset_s)]
        n_w = wv.shape[0]
        w, w_std = (wv.mean(axis=0), _std(wv)) if n_w else (np.zeros(6), np.zeros(6))  # no sample: unloaded
    dropped = None
    if n_m < settings.min_samples or n_l < 2:
        what = f"{n_m} of the measurer" if markers is None else ", ".join(
            f"{n} of marker {label}" for label, n in zip(marker_labels, markers.n, strict=True)
        )
        dropped = f"too few samples: {what}, {n_l} of the limb (min_samples = {settings.min_samples})"
    elif scatter.max() > settings.max_scatter_position_m:
        k = int(np.argmax(scatter))
        dropped = (
            f"too much scatter: position std {scatter[k] * 1e3:.3g} mm along {'xyz'[k]} > max_scatter_position_mm "
            f"= {settings.max_scatter_position_m * 1e3:.3g}"
        )
    elif o_std.size and o_std.max() > settings.max_scatter_orientation_rad:
        k = int(np.argmax(o_std))
        dropped = (
            f"too much scatter: orientation std {math.degrees(o_std[k]):.3g} deg about {'xyz'[k]} > "
            f"max_scatter_orientation_deg = {math.degrees(settings.max_scatter_orientation_rad):.3g}"
        )
    return Plateau(
        (float(still_s[0]), float(still_s[1])),
        (float(a), float(b)),
        q.mean(axis=0) if n_l else np.full(limb.values.shape[1], np.nan),
        _std(q) if n_l else np.full(limb.values.shape[1], np.nan),
        n_l,
        T,
        p_std,
        o_std,
        n_m,
        w,
        w_std,
        n_w,
        dropped,
        marker_labels,
        None if markers is None else markers.p_m,
        None if markers is None else markers.std_m,
        None if markers is None else markers.n,
    )


def plateau_poses(
    joint_names: tuple[str, ...], plateaus: list[Plateau], labels: tuple[str, ...] = (), source: str = "<memory>",
    extra: dict[str, list[str]] | None = None, wrench: np.ndarray | None = None,
) -> PoseSet:
    """The plateaus as measured poses (calibrate's :class:`~optcal.files.pose_set.PoseSet`): the mean
    joints and poses; with several markers their positions (NaN: left out), position-only; one marker
    is the measured point."""
    n = len(joint_names)
    q = np.array([p.q_rad for p in plateaus]).reshape(-1, n)
    T = np.array([p.T_world_tool for p in plateaus]).reshape(-1, 4, 4)
    labels_k = plateaus[0].marker_labels if plateaus else ()
    p_markers = None
    if len(labels_k) > 1:
        p_markers = np.array([p.p_markers_m for p in plateaus]).reshape(-1, len(labels_k), 3)
    return PoseSet(
        joint_names, q, T, not labels_k, labels, source, extra or {}, p_markers,
        labels_k if p_markers is not None else (), wrench=wrench,
    )

