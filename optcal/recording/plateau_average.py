"""One plateau averaged: the limb's joints, the measured pose (a proper rotation mean), the wrench.

Each stream's samples inside the trimmed plateau (the measurer's and the
wrench's read on the limb's clock through the clock offset) are averaged:
joints and positions arithmetically, rotations by
:func:`~optcal.recording.rotation_mean.rotation_mean` (a joint-state measurer:
the pose of its mean joints, :mod:`optcal.recording.measured_pose`). Per plateau the sample
counts and the scatter (per-axis sample std) are kept: the scatter is the
instrument's repeatability at rest. A plateau without a wrench sample is
unloaded (a wrench stream may be published during the loads only). A
plateau is dropped, with the reason,
when it has fewer than ``min_samples`` measurer samples or a scatter above
``max_scatter_*``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.recording.measured_pose import MeasuredPose
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.stream_faults import CleanStream

__all__ = ["Plateau", "average_plateau"]


@dataclass(frozen=True)
class Plateau:
    """A still pose of the recording.

    Attributes:
        still_s: ``(start, end)`` where both streams are still [s, limb clock, after the epoch].
        window_s: ``(start, end)`` averaged, ``still_s`` trimmed [s, limb clock].
        q_rad: (n,) mean limb joints [rad]; q_std_rad: (n,) their sample std [rad]; n_limb: samples.
        T_world_tool: (4, 4) the mean measured pose; position_std_m: (3,) per-axis sample std [m];
            orientation_std_rad: (3,) per-axis std of the deviations from the mean rotation [rad];
            n_measurer: samples.
        wrench: (6,) mean recorded wrench [N, N·m] in its recorded axes (zero without a sample: unloaded),
            or None (no wrench stream); wrench_std: (6,); n_wrench: samples.
        dropped: why the plateau is not kept, or None.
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
        if self.wrench is not None:
            samples["wrench"] = self.n_wrench
            out["wrench"] = [float(v) for v in self.wrench]
            scatter["wrench"] = [] if self.wrench_std is None else [float(v) for v in self.wrench_std]
        return out


def _inside(stream: CleanStream, a: float, b: float) -> slice:
    return slice(int(np.searchsorted(stream.time_s, a, "left")), int(np.searchsorted(stream.time_s, b, "right")))


def _std(v: np.ndarray) -> np.ndarray:
    return v.std(axis=0, ddof=1) if v.shape[0] > 1 else np.zeros(v.shape[1])


def average_plateau(
    still_s: tuple[float, float],
    window_s: tuple[float, float],
    limb: CleanStream,
    measurer: CleanStream,
    wrench: CleanStream | None,
    offset_s: float,
    settings: RecordingSettings,
    pose: MeasuredPose | None = None,
) -> Plateau:
    """The plateau ``window_s`` (limb clock) averaged over each stream (module docstring); ``pose``:
    how the measurer's samples become poses (default: they are poses)."""
    a, b = window_s
    q = limb.values[_inside(limb, a, b)]
    m = measurer.values[_inside(measurer, a + offset_s, b + offset_s)]
    n_l, n_m = q.shape[0], m.shape[0]
    T = np.eye(4)
    p_std = o_std = np.full(3, np.nan)
    if n_m:
        T, p_std, o_std = (pose or MeasuredPose()).average(m)
    w = w_std = None
    n_w = 0
    if wrench is not None:
        wv = wrench.values[_inside(wrench, a + offset_s, b + offset_s)]
        n_w = wv.shape[0]
        w, w_std = (wv.mean(axis=0), _std(wv)) if n_w else (np.zeros(6), np.zeros(6))  # no sample: unloaded
    dropped = None
    if n_m < settings.min_samples or n_l < 2:
        dropped = (
            f"too few samples: {n_m} of the measurer, {n_l} of the limb (min_samples = {settings.min_samples})"
        )
    elif p_std.max() > settings.max_scatter_position_m:
        k = int(np.argmax(p_std))
        dropped = (
            f"too much scatter: position std {p_std[k] * 1e3:.3g} mm along {'xyz'[k]} > max_scatter_position_mm "
            f"= {settings.max_scatter_position_m * 1e3:.3g}"
        )
    elif o_std.max() > settings.max_scatter_orientation_rad:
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
    )

