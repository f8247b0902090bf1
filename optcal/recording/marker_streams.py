"""The measurer as markers on the tool body: one position stream per marker, still, averaged, moving.

A motion-capture system measures the positions of K markers fixed on the tool
body in its world frame (the iiwa base frame of the setup), each on its own
topic (:mod:`optcal.recording.recorded_streams`), all on the measurer's clock.
Each marker's stream is cleaned (:mod:`optcal.recording.stream_faults`) and its
frozen runs removed on its own. Then:

- **still**: each marker within ``still_position_mm`` peak to peak per axis over
  the window (:func:`~optcal.recording.plateau_detection.still_intervals`) where
  it has samples: a marker's silence (tracking loss: it is hidden) does not cut
  the others' still stretches. The silence is widened by a window at each end,
  so that the stretches on either side, which end half a window inside the
  samples, join across it; the limb and the other markers still test those
  instants. A plateau where no marker has samples is dropped for too few samples;
- **averaged** (:meth:`MarkerStreams.average`): each marker's mean position, its
  per-axis sample std and its sample count over the plateau; a marker with
  fewer than ``min_samples`` is left out of that plateau (its columns empty in
  ``measurements.csv``: calibrate drops that marker in that pose);
- **moving**: the markers' mean velocity (over the markers seen at each
  instant) for the coarse clock offset, and every marker sample during the
  moves for the refinement, which predicts the marker's point
  ``T_world_tool(q) · m_k`` (:mod:`optcal.recording.offset_refinement`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from optcal.recording.clock_offset import velocity_on_grid
from optcal.recording.plateau_detection import Stillness, still_intervals, union_intervals
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.stream_faults import CleanStream, frozen_runs

__all__ = ["MarkerAverage", "MarkerSamples", "MarkerStreams"]


class MarkerAverage(NamedTuple):
    """The markers over one plateau.

    Attributes:
        p_m: (K, 3) each marker's mean position [m, world frame]; NaN for a marker left out.
        std_m: (K, 3) its per-axis sample std [m] (NaN: left out).
        n: (K,) its samples in the plateau.
        used: (K,) bool: it has at least ``min_samples``.
    """

    p_m: np.ndarray
    std_m: np.ndarray
    n: np.ndarray
    used: np.ndarray


class MarkerSamples(NamedTuple):
    """Every marker sample, pooled: ``time_s`` (M,) [s, measurer clock], ``marker`` (M,) its index,
    ``p_m`` (M, 3) its position [m]."""

    time_s: np.ndarray
    marker: np.ndarray
    p_m: np.ndarray


def _silences(stream: CleanStream, widen_s: float) -> np.ndarray:
    """(G + 2, 2) where the stream has no sample (before, in its gaps, after), widened by ``widen_s``."""
    t = stream.time_s
    if not t.size:
        return np.array([[-np.inf, np.inf]])
    return np.r_[[[-np.inf, t[0] + widen_s]], stream.gaps + [-widen_s, widen_s], [[t[-1] - widen_s, np.inf]]]


@dataclass(frozen=True)
class MarkerStreams:
    """The markers' cleaned streams.

    Attributes:
        labels: (K,) the marker numbers as text (``[recording] measurer_markers``' keys).
        streams: (K,) each marker's positions (N_k, 3) [m] on the measurer's clock.
    """

    labels: tuple[str, ...]
    streams: tuple[CleanStream, ...]

    @property
    def span_s(self) -> tuple[float, float]:
        """``(first, last)`` stamp of any marker [s]."""
        return min(s.span_s[0] for s in self.streams), max(s.span_s[1] for s in self.streams)

    def without_frozen(self, moving: Callable[[np.ndarray], np.ndarray]) -> MarkerStreams:
        """The markers without their frozen runs (:func:`~optcal.recording.stream_faults.frozen_runs`)."""
        out = []
        for s in self.streams:
            frozen = frozen_runs(s, moving)
            out.append(s.without(frozen, "frozen") if frozen.any() else s)
        return MarkerStreams(self.labels, tuple(out))

    def stillness(self, settings: RecordingSettings) -> tuple[list[np.ndarray], list[Stillness]]:
        """``(still stretches per marker (K_i, 2) with its silences joined, Stillness per marker)``."""
        thr = np.full(3, settings.still_position_m)
        still = [still_intervals(s.time_s, s.values, thr, settings.window_s, s.gaps) for s in self.streams]
        stretches = [union_intervals(np.r_[st.intervals, _silences(s, settings.window_s)]) for st, s in zip(still, self.streams, strict=True)]
        return stretches, still

    def stillest_text(self, still: list[Stillness], settings: RecordingSettings) -> str:
        """What moved most in the least still marker's stillest window (for the no-plateau error)."""
        k = int(np.argmax([st.stillest_ratio for st in still]))
        st = still[k]
        moved = f"position {'xyz'[st.stillest_column]} moved {st.stillest_ptp * 1e3:.3g} mm" if st.stillest_column >= 0 else "had no window"
        return (
            f"the least still marker's ({self.labels[k]}) stillest window, at t = {st.stillest_time_s:.2f} s, {moved} "
            f"peak to peak, against still_position_mm = {settings.still_position_m * 1e3:.3g}"
        )

    def velocity_on_grid(self, grid: np.ndarray, fresh_only: bool = True) -> np.ndarray:
        """(G, 3) the markers' mean velocity [m/s] on ``grid`` [s, measurer clock], over the markers
        with samples there (NaN where none has); ``fresh_only``: without exact repeats."""
        v = []
        for s in self.streams:
            keep = ~s.repeat if fresh_only else np.ones(s.n_samples, bool)
            if keep.sum() < 2:
                continue
            outside = np.r_[[[grid[0] - 1.0, s.time_s[0]]], s.gaps, [[s.time_s[-1], grid[-1] + 1.0]]]
            v.append(velocity_on_grid(s.time_s[keep], s.values[keep], outside, grid))
        if not v:
            return np.full((grid.size, 3), np.nan)
        with warnings.catch_warnings():  # no marker at some instants: NaN there, as meant
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(np.nanmean(np.stack(v), axis=0))

    def average(self, a_s: float, b_s: float, min_samples: int) -> MarkerAverage:
        """The markers' samples in ``[a_s, b_s]`` [s, measurer clock] averaged (module docstring)."""
        K = len(self.streams)
        p, std, n = np.full((K, 3), np.nan), np.full((K, 3), np.nan), np.zeros(K, dtype=int)
        for k, s in enumerate(self.streams):
            v = s.values[int(np.searchsorted(s.time_s, a_s, "left")) : int(np.searchsorted(s.time_s, b_s, "right"))]
            n[k] = v.shape[0]
            if n[k] >= max(min_samples, 2):
                p[k], std[k] = v.mean(axis=0), v.std(axis=0, ddof=1)
        return MarkerAverage(p, std, n, np.isfinite(p).all(axis=1))

    def samples(self) -> MarkerSamples:
        """Every marker sample, pooled in marker order."""
        return MarkerSamples(
            np.concatenate([s.time_s for s in self.streams]),
            np.concatenate([np.full(s.n_samples, k) for k, s in enumerate(self.streams)]),
            np.concatenate([s.values for s in self.streams]).reshape(-1, 3),
        )
