"""Still poses: where a stream is still (a sliding window's peak-to-peak under a threshold), and plateaus.

A stream is still at a sample when, over the window of ``window_s`` centred
on it, every column's peak-to-peak stays within its threshold; a still stretch
runs from the first sample of its first still window to the last of its last
(so every sample in it lies in a still window). Stretches never span a gap of
the stream. A *plateau* is where the limb and the measurer (and the wrench,
when recorded) are still together, on the limb's clock, for at least
``min_dwell_s``; ``trim_s`` is then cut from both ends (the settling after the
arrival and the start of the departure).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

__all__ = [
    "BLOCKS_PER_WINDOW",
    "Stillness",
    "intersect_intervals",
    "plateau_intervals",
    "still_intervals",
    "union_intervals",
]

BLOCKS_PER_WINDOW = 20
"""A window of more samples is slid in blocks of ``window / BLOCKS_PER_WINDOW`` samples."""


@dataclass(frozen=True)
class Stillness:
    """Where one stream is still.

    Attributes:
        intervals: (K, 2) ``[start, end]`` of the still stretches [s, the stream's clock].
        stillest_ratio: the smallest over all windows of the largest peak-to-peak / threshold
            (<= 1 is still), or inf when no window fits between the gaps.
        stillest_time_s: the centre of that window [s].
        stillest_column: the column that moved most in it.
        stillest_ptp: that column's peak-to-peak in it [its unit].
    """

    intervals: np.ndarray
    stillest_ratio: float
    stillest_time_s: float
    stillest_column: int
    stillest_ptp: float


def _segments(time_s: np.ndarray, gaps: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop)]`` sample ranges between the gaps."""
    cuts = np.searchsorted(time_s, gaps[:, 1]) if gaps.size else np.zeros(0, int)
    bounds = [0, *cuts.tolist(), time_s.size]
    return [(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def _blocks(t: np.ndarray, v: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Blocks of ``size`` consecutive samples: first and last stamps (B,), max and min (B, k)."""
    n = t.size
    full = n // size * size
    starts = np.arange(0, n, size)
    vmax = np.empty((starts.size, v.shape[1]))
    vmin = np.empty_like(vmax)
    if full:
        body = v[:full].reshape(-1, size, v.shape[1])
        vmax[: full // size], vmin[: full // size] = body.max(axis=1), body.min(axis=1)
    if full < n:
        vmax[-1], vmin[-1] = v[full:].max(axis=0), v[full:].min(axis=0)
    return t[starts], t[np.minimum(starts + size, n) - 1], vmax, vmin


def still_intervals(
    time_s: np.ndarray, values: np.ndarray, thresholds: np.ndarray, window_s: float, gaps: np.ndarray
) -> Stillness:
    """The still stretches of a stream (module docstring).

    A high-rate stream is first cut into blocks of a twentieth of the window (their max and
    min), and the window slides block by block: the same test on windows a block longer at
    most, at a twentieth of the cost (1 kHz over an hour: 3.6 million samples, 18 000 windows).

    Args:
        time_s: (N,) sorted stamps [s]; values: (N, k); thresholds: (k,) peak-to-peak limits
            (same units as ``values``); window_s: the window [s]; gaps: (G, 2) its gaps.
    """
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values)
    thr = np.asarray(thresholds, dtype=float)
    intervals = []
    best = (np.inf, np.nan, -1, np.nan)
    for a, b in _segments(time_s, np.asarray(gaps, dtype=float).reshape(-1, 2)):
        t = time_s[a:b]
        if t.size < 3 or t[-1] - t[0] < window_s:
            continue
        w = min(max(3, round(window_s / float(np.median(np.diff(t))))), t.size)
        size = max(1, w // BLOCKS_PER_WINDOW)
        first, last, vmax, vmin = _blocks(t, values[a:b], size)
        wb = min(max(1, -(-w // size)), first.size)  # the window in blocks
        ratio = np.zeros(first.size)
        worst = np.zeros(first.size, dtype=int)
        for k in range(values.shape[1]):
            r = (maximum_filter1d(vmax[:, k], wb, mode="nearest") - minimum_filter1d(vmin[:, k], wb, mode="nearest")) / thr[k]
            worse = r > ratio
            ratio[worse], worst[worse] = r[worse], k
        lo, hi = wb // 2, (wb - 1) // 2  # the centred window of block i: i - lo .. i + hi
        inner = ratio[lo : first.size - hi] if first.size - hi > lo else ratio[:0]
        if inner.size:
            i = int(np.argmin(inner)) + lo
            if inner[i - lo] < best[0]:
                k = worst[i]
                ptp = vmax[i - lo : i + hi + 1, k].max() - vmin[i - lo : i + hi + 1, k].min()
                best = (float(ratio[i]), float(0.5 * (first[i - lo] + last[i + hi])), int(k), float(ptp))
        still = ratio <= 1.0
        still[:lo] = False
        if hi:
            still[first.size - hi :] = False
        edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
        for s_, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True):
            intervals.append((first[max(0, int(s_) - lo)], last[min(first.size - 1, int(e) + hi)]))
    return Stillness(np.array(intervals, dtype=float).reshape(-1, 2), *best)


def intersect_intervals(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 2) the intersection of two sorted lists of disjoint intervals (K_a, 2) and (K_b, 2)."""
    out = []
    i = j = 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i, 0], b[j, 0]), min(a[i, 1], b[j, 1])
        if hi > lo:
            out.append((lo, hi))
        if a[i, 1] < b[j, 1]:
            i += 1
        else:
            j += 1
    return np.array(out, dtype=float).reshape(-1, 2)


def union_intervals(intervals: np.ndarray) -> np.ndarray:
    """(K, 2) sorted disjoint intervals covering the intervals (M, 2) given in any order."""
    iv = np.asarray(intervals, dtype=float).reshape(-1, 2)
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    out: list[list[float]] = []
    for a, b in iv:
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out, dtype=float).reshape(-1, 2)


def plateau_intervals(
    stretches: Sequence[np.ndarray], min_dwell_s: float, trim_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(untrimmed (P, 2), trimmed (P, 2))`` plateaus where every stream of ``stretches`` is still.

    ``stretches``: still intervals (K_i, 2) per stream, all on one clock [s].
    """
    common = stretches[0]
    for other in stretches[1:]:
        common = intersect_intervals(common, other)
    long = common[common[:, 1] - common[:, 0] >= min_dwell_s]
    return long, long + np.array([trim_s, -trim_s])
