"""Every figure of the reports, by name: the facade over the figure modules.

- :mod:`optcal.reports.calibration_figures`: figures of a calibration result (residual
  histograms, offsets with error bars, correlations, residual per pose, joint
  coverage, tool positions);
- :mod:`optcal.reports.pose_figures` and :mod:`optcal.reports.positions_figure`: the generic
  figures over plain arrays (:func:`joint_strips`, :func:`pose_bars`, :func:`positions_3d`);
- :mod:`optcal.reports.sweep_figure`: :func:`sweep_plot`;
- :mod:`optcal.reports.figure_style`: colours and the pyplot-free Agg figure they share.

Each returns a :class:`matplotlib.figure.Figure` drawn by the Agg canvas; none estimates anything.
"""

from __future__ import annotations

from optcal.reports.calibration_figures import (
    correlation_heatmap,
    joint_coverage,
    pose_residual_bars,
    residual_histograms,
    tool_positions_3d,
)
from optcal.reports.offset_figure import offset_errorbars
from optcal.reports.pose_figures import joint_strips, pose_bars
from optcal.reports.positions_figure import positions_3d
from optcal.reports.sweep_figure import sweep_plot

__all__ = [
    "correlation_heatmap",
    "joint_coverage",
    "joint_strips",
    "offset_errorbars",
    "pose_bars",
    "pose_residual_bars",
    "positions_3d",
    "residual_histograms",
    "sweep_plot",
    "tool_positions_3d",
]
