"""The clock offset between the limb's and the measurer's streams: coarse by correlation, then refined.

Convention: ``offset_s`` = measurer clock - limb clock; a measurer sample
stamped ``t`` was taken at limb time ``t - offset_s``.

1. **Coarse** (:func:`coarse_clock_offset`): the cross-correlation of two speed
   profiles on a common grid: the tool speed predicted from the limb's joints
   (nominal model) and the measured tool speed. On smooth rest-to-rest moves
   its peak is tens of ms off: the nominal model's errors skew one profile
   against the other. A second peak nearly as high as the first is an
   ambiguous offset (periodic moves), refused.
2. **Refined** (:func:`refine_clock_offset`): Gauss-Newton on the one parameter
   ``offset_s`` of the noise-weighted residuals between the measured poses
   during the moves and the poses predicted from the limb's joints interpolated
   at ``t - offset_s``, the prediction by the model calibrated on the
   plateaus (so its errors do not bias the offset). Each move also gives its
   own estimate; the reported std is the larger of the formal one and the
   scatter of the per-move estimates (residuals along a move are correlated,
   which the formal std ignores).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from optcal.errors import DataError
from optcal.files.json_document import JsonObject
from optcal.kinematics.rigid_motion import log_so3, matmul3

__all__ = [
    "AMBIGUITY_RATIO",
    "CoarseOffset",
    "RefinedOffset",
    "coarse_clock_offset",
    "refine_clock_offset",
    "velocity_on_grid",
]

AMBIGUITY_RATIO = 0.9
"""A second correlation peak above this fraction of the first makes the offset ambiguous."""
GRID_S = 0.01  # the coarse correlation's grid [s] (its peak interpolated; refined after)
MAX_REFINE_SAMPLES = 30_000  # measurer samples the refinement uses at most (evenly strided)
DERIVATIVE_S = 0.002  # half step of the central difference of the prediction in time [s]


@dataclass(frozen=True)
class CoarseOffset:
    """The velocity correlation's answer.

    Attributes:
        offset_s: measurer clock - limb clock at the correlation peak [s].
        peak: the normalised correlation there (1: identical profiles).
        second_ratio: the highest other peak (outside the main lobe) over the peak.
        second_offset_s: where that other peak lies [s].
    """

    offset_s: float
    peak: float
    second_ratio: float
    second_offset_s: float

    def to_json(self) -> JsonObject:
        return {
            "offset_s": self.offset_s,
            "peak_correlation": self.peak,
            "second_peak_ratio": self.second_ratio,
            "second_peak_offset_s": self.second_offset_s,
        }


@dataclass(frozen=True)
class RefinedOffset:
    """The refinement's answer.

    Attributes:
        offset_s: the estimate [s]; std_s: its std [s] (the larger of formal and per-move).
        formal_std_s: from the residual scale and the information; per_move_std_s: from the
            scatter of the per-move estimates (None with fewer than 3 moves).
        per_move_s: (K,) each move's own estimate [s]; n_samples: measurer samples used;
        rms_residual: the RMS weighted residual at the estimate [sigma].
    """

    offset_s: float
    std_s: float
    formal_std_s: float
    per_move_std_s: float | None
    per_move_s: np.ndarray
    n_samples: int
    rms_residual: float

    def to_json(self) -> JsonObject:
        return {
            "offset_s": self.offset_s,
            "std_s": self.std_s,
            "formal_std_s": self.formal_std_s,
            "per_move_std_s": self.per_move_std_s,
            "per_move_offset_s": [float(v) for v in self.per_move_s],
            "samples": self.n_samples,
            "rms_weighted_residual": self.rms_residual,
        }


def velocity_on_grid(time_s: np.ndarray, position_m: np.ndarray, gaps: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Velocity [m/s] (G, 3) of positions (N, 3) at stamps ``time_s``, on the uniform ``grid`` (G,) [s];
    NaN outside the stream and in its gaps (no data, not a stop)."""
    p = np.stack([np.interp(grid, time_s, position_m[:, k]) for k in range(3)], axis=1)
    v = np.gradient(p, grid[1] - grid[0], axis=0)
    outside = (grid < time_s[0]) | (grid > time_s[-1])
    for a, b in np.asarray(gaps).reshape(-1, 2):
        outside |= (grid >= a) & (grid <= b)
    v[outside] = np.nan
    return v


def _correlate(x: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """``c[k] = sum_t x(t) y(t + k)`` for all lags (circular over ``n`` >= 2 len; negative lags at the end)."""
    return np.fft.irfft(np.conj(np.fft.rfft(x, n)) * np.fft.rfft(y, n), n)


def coarse_clock_offset(grid: np.ndarray, limb: np.ndarray, measured: np.ndarray, max_offset_s: float) -> CoarseOffset:
    """The offset maximising the correlation of two motion profiles on one uniform ``grid`` (G,) [s],
    searched within ``±max_offset_s``.

    ``limb``, ``measured``: (G, d) signals (NaN rows: no data), e.g. the tool velocity (d = 3)
    predicted from the limb's joints and measured: vectors, so that moves of similar speed but
    other directions do not look alike; with d = 1 (speeds) each is centred on its mean. The
    correlation is normalised over the samples both have at each lag, so a gap in one stream
    neither counts as a stop nor biases the lag.
    """
    dt = float(grid[1] - grid[0])
    limb, measured = np.asarray(limb, float).reshape(grid.size, -1), np.asarray(measured, float).reshape(grid.size, -1)
    ma, mb = np.isfinite(limb).all(axis=1), np.isfinite(measured).all(axis=1)
    if not ma.any() or not mb.any():
        raise DataError("the clock offset cannot be estimated: a stream has no samples on the common time line")
    a, b = np.where(ma[:, None], limb, 0.0), np.where(mb[:, None], measured, 0.0)
    if a.shape[1] == 1:
        a = np.where(ma[:, None], a - a[ma].mean(), 0.0)
        b = np.where(mb[:, None], b - b[mb].mean(), 0.0)
    n = 1 << int(np.ceil(np.log2(2 * grid.size)))
    fa, fb = ma.astype(float), mb.astype(float)
    num = _correlate(a[:, 0], b[:, 0], n)
    for d in range(1, a.shape[1]):  # summed in order, as sum() would
        num = num + _correlate(a[:, d], b[:, d], n)
    energy_a = _correlate((a * a).sum(axis=1), fb, n)
    energy_b = _correlate(fa, (b * b).sum(axis=1), n)
    den = np.sqrt(np.clip(energy_a, 0, None) * np.clip(energy_b, 0, None))
    overlap = _correlate(fa, fb, n)
    k_max = min(int(max_offset_s / dt), grid.size - 1)
    lags = np.arange(-k_max, k_max + 1)
    ok = (overlap[lags % n] > 0.5 * min(ma.sum(), mb.sum())) & (den[lags % n] > 0)
    if not ok.any() or np.max(den[lags % n]) == 0.0:
        raise DataError(
            "the clock offset cannot be estimated: the streams show no motion; set [recording] clock_offset_s"
        )
    c = np.where(ok, num[lags % n] / np.where(ok, den[lags % n], 1.0), -np.inf)
    i = int(np.argmax(c))
    peak = float(c[i])
    frac = 0.0
    if 0 < i < c.size - 1 and np.isfinite(c[i - 1]) and np.isfinite(c[i + 1]):  # parabolic interpolation
        denom = c[i - 1] - 2 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / denom if denom < 0 else 0.0
    lo = i
    while lo > 0 and c[lo - 1] > 0.5 * peak:
        lo -= 1
    hi = i
    while hi < c.size - 1 and c[hi + 1] > 0.5 * peak:
        hi += 1
    outside = np.ones(c.size, dtype=bool)
    outside[lo : hi + 1] = False
    j = int(np.argmax(np.where(outside, c, -np.inf))) if outside.any() else i
    second = float(c[j]) / peak if outside.any() and peak > 0 and np.isfinite(c[j]) else 0.0
    return CoarseOffset(float((lags[i] + frac) * dt), peak, max(second, 0.0), float(lags[j] * dt))


def _pose_residuals(
    predict: Callable[[np.ndarray], np.ndarray],
    q: np.ndarray, T_meas: np.ndarray, sigma_p: float, sigma_o: float) -> np.ndarray:
    """(M, 6) weighted residuals ``measured - model`` (position / sigma_p, orientation / sigma_o)."""
    T = predict(q)
    r = np.empty((q.shape[0], 6))
    r[:, :3] = (T_meas[:, :3, 3] - T[:, :3, 3]) / sigma_p
    r[:, 3:] = log_so3(matmul3(np.swapaxes(T[:, :3, :3], 1, 2), T_meas[:, :3, :3])) / sigma_o
    return r


def _limb_at(time_s: np.ndarray, q_rad: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, time_s, q_rad[:, k]) for k in range(q_rad.shape[1])], axis=1)


def refine_clock_offset(
    predict: Callable[[np.ndarray], np.ndarray],
    limb_time_s: np.ndarray,
    limb_q_rad: np.ndarray,
    measured_time_s: np.ndarray,
    T_world_tool: np.ndarray,
    move_index: np.ndarray,
    offset0_s: float,
    sigma_p: float,
    sigma_o: float,
    iterations: int = 8,
) -> RefinedOffset:
    """Gauss-Newton on the clock offset (module docstring, step 2).

    Args:
        predict: ``q (M, n) [rad] -> T_world_tool (M, 4, 4)``, the calibrated model.
        limb_time_s, limb_q_rad: the limb's stamps (N,) [s] and joints (N, n) [rad].
        measured_time_s, T_world_tool: the measurer's samples during the moves (M,), (M, 4, 4).
        move_index: (M,) which move each sample belongs to (for the per-move estimates).
        offset0_s: the start (the coarse offset) [s]; sigma_p [m], sigma_o [rad]: the noise model.
    """
    if measured_time_s.size > MAX_REFINE_SAMPLES:
        take = np.linspace(0, measured_time_s.size - 1, MAX_REFINE_SAMPLES).astype(int)
        measured_time_s, T_world_tool, move_index = measured_time_s[take], T_world_tool[take], move_index[take]
    offset = float(offset0_s)

    def residuals(o: float) -> np.ndarray:
        return _pose_residuals(predict, _limb_at(limb_time_s, limb_q_rad, measured_time_s - o), T_world_tool, sigma_p, sigma_o)

    def derivative(o: float) -> np.ndarray:  # d r / d offset: a larger offset reads the limb earlier
        return (residuals(o + DERIVATIVE_S) - residuals(o - DERIVATIVE_S)) / (2 * DERIVATIVE_S)

    g = derivative(offset)  # kept while the steps shrink (the chord method), refreshed at the end
    info = float(np.sum(g * g))
    if info <= 0.0:
        raise DataError("the clock offset cannot be refined: the limb does not move between the plateaus")
    for _ in range(iterations):
        step = -float(np.sum(g * residuals(offset))) / info
        offset += step
        if abs(step) < 1e-6:
            break
    g = derivative(offset)
    info = float(np.sum(g * g))
    r = residuals(offset)
    t = measured_time_s - offset
    dof = max(r.size - 1, 1)
    scale = float(np.sqrt(np.sum(r * r) / dof))
    formal = scale / np.sqrt(info)
    _, move = np.unique(move_index, return_inverse=True)
    w_all = np.bincount(move, np.sum(g * g, axis=1))
    gr = np.bincount(move, np.sum(g * r, axis=1))
    informative = w_all > 0
    per_move_arr = offset - gr[informative] / w_all[informative]
    w_arr = w_all[informative]
    per_move_std = None
    if per_move_arr.size >= 3:
        mean = float(np.sum(w_arr * per_move_arr) / w_arr.sum())
        var = float(np.sum(w_arr * (per_move_arr - mean) ** 2) / ((per_move_arr.size - 1) * w_arr.sum()))
        per_move_std = float(np.sqrt(var))
    std = max(formal, per_move_std or 0.0)
    return RefinedOffset(offset, std, formal, per_move_std, per_move_arr, int(t.size), float(np.sqrt(np.mean(r * r))))
