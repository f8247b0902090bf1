"""Faults of a recorded stream: unreadable, out-of-order, duplicated and frozen samples, and gaps.

- non-finite samples (a tracker's NaN on tracking loss) are removed;
- samples are put in stamp order (out-of-order arrivals counted);
- a message recorded twice (same stamp, same values) is kept once; a second
  message with the same stamp but other values is dropped (counted);
- a run of samples repeating the previous values bit for bit is a candidate
  for a frozen stream (a tracker republishing its last pose): it is removed
  when the limb moves during it (:func:`frozen_runs`; at rest an encoder's
  repeated reading is a real one);
- a silence longer than ``max_gap_s`` (default :data:`GAP_PERIODS` sample
  periods) is a gap: no plateau spans one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["GAP_PERIODS", "CleanStream", "clean_stream", "frozen_runs", "stream_gaps"]

GAP_PERIODS = 10.0
"""Default gap: this many median sample periods without a sample."""


@dataclass(frozen=True)
class CleanStream:
    """A stream's samples in stamp order, without its faults.

    Attributes:
        time_s: (N,) strictly increasing stamps [s] (the stream's own clock).
        values: (N, k) the samples.
        repeat: (N,) bool: the sample repeats the previous one exactly.
        period_s: the median sample period [s].
        max_gap_s: the gap threshold used [s].
        gaps: (G, 2) ``[last sample before, first sample after]`` of each gap [s].
        counts: fault -> samples: ``non_finite``, ``out_of_order``, ``duplicates``,
            ``same_stamp``, ``frozen`` (filled by :func:`frozen_runs`' caller).
    """

    time_s: np.ndarray
    values: np.ndarray
    repeat: np.ndarray
    period_s: float
    max_gap_s: float
    gaps: np.ndarray
    counts: dict[str, int]

    @property
    def n_samples(self) -> int:
        return int(self.time_s.size)

    def without(self, remove: np.ndarray, fault: str) -> CleanStream:
        """The stream without the samples ``remove`` (bool (N,)), counted as ``fault``; gaps recomputed."""
        keep = ~remove
        time_s = self.time_s[keep]
        repeat = self.repeat[keep]
        counts = {**self.counts, fault: self.counts.get(fault, 0) + int(remove.sum())}
        return CleanStream(
            time_s, self.values[keep], repeat, self.period_s, self.max_gap_s, stream_gaps(time_s, self.max_gap_s), counts
        )


def stream_gaps(time_s: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(G, 2) ``[before, after]`` of every silence longer than ``max_gap_s`` in sorted stamps ``time_s``."""
    if time_s.size < 2:
        return np.zeros((0, 2))
    k = np.flatnonzero(np.diff(time_s) > max_gap_s)
    return np.stack([time_s[k], time_s[k + 1]], axis=1)


def clean_stream(time_s: np.ndarray, values: np.ndarray, max_gap_s: float | None = None) -> CleanStream:
    """The stream ``(time_s (N,), values (N, k))`` in stamp order without its faults (module docstring)."""
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    finite = np.isfinite(values).all(axis=1) & np.isfinite(time_s)
    counts = {"non_finite": int((~finite).sum())}
    if counts["non_finite"]:  # each step copies only when it changes something (an hour at 1 kHz: 350 MB)
        time_s, values = time_s[finite], values[finite]
    late = time_s[1:] < np.maximum.accumulate(time_s)[:-1]
    counts["out_of_order"] = int(np.count_nonzero(late))
    if counts["out_of_order"]:
        order = np.argsort(time_s, kind="stable")
        time_s, values = time_s[order], values[order]
    same_time = np.concatenate([[False], np.diff(time_s) == 0])
    if same_time.any():
        same_values = np.concatenate([[False], np.all(values[1:] == values[:-1], axis=1)])
        counts["duplicates"] = int(np.count_nonzero(same_time & same_values))
        counts["same_stamp"] = int(np.count_nonzero(same_time & ~same_values))
        time_s, values = time_s[~same_time], values[~same_time]
    else:
        counts["duplicates"] = counts["same_stamp"] = 0
    repeat = np.concatenate([[False], np.all(values[1:] == values[:-1], axis=1)])
    period = float(np.median(np.diff(time_s))) if time_s.size > 1 else 0.0
    gap = float(max_gap_s) if max_gap_s is not None else GAP_PERIODS * period
    return CleanStream(time_s, values, repeat, period, gap, stream_gaps(time_s, gap), counts)


def frozen_runs(stream: CleanStream, moving: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """(N,) bool: the repeats of every run of exact repeats during which the limb moved.

    ``moving(t)``: (M,) bool of stamps ``t`` (M,) [s, this stream's clock]: whether the
    limb moves then. A run's first sample (the last real one) is kept.
    """
    rep = stream.repeat
    if not rep.any():
        return np.zeros_like(rep)
    starts = np.flatnonzero(rep & ~np.concatenate([[False], rep[:-1]]))
    run_id = np.cumsum(np.isin(np.arange(rep.size), starts)) - 1
    idx = np.flatnonzero(rep)
    moved = np.zeros(starts.size, dtype=bool)
    np.logical_or.at(moved, run_id[idx], moving(stream.time_s[idx]))
    out = np.zeros_like(rep)
    out[idx] = moved[run_id[idx]]
    return out
