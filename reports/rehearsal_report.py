"""The rehearsal report: a rehearsed session's time lines on one self-contained page, its figures as PNGs beside it.

Reads a :class:`~optcal.planners.rehearsal.rehearsal_result.RehearsalResult`: the
verdict, then four time lines over the session with the moves marked (dwells
shaded, each move's start a thin line): the measurer's largest joint deviation
from the plan and its elbow drift [deg], the least distance between the
robots' collision bodies [mm] (contacts below 0 in red), and the largest drive
torque of each robot as a share of its limit [%]; a table per move.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from optcal.files.units import m_to_mm, rad_to_deg
from optcal.planners.rehearsal.rehearsal_result import MoveReport, RehearsalResult, deg_or_none, mm_or_none
from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import AFTER, HIGHLIGHT, MUTED, OUTLIER, TEXT_PT, new_figure, style_axes
from optcal.reports.html_page import (
    RenderedReport,
    figure_html,
    figure_png,
    html_table,
    render_page,
    verdict_html,
)

__all__ = ["rehearsal_timeline_figure", "render_rehearsal_report"]


def _mark_moves(ax, result: RehearsalResult) -> None:
    for d in result.dwells:
        ax.axvspan(d.start_s, d.end_s, color=MUTED, alpha=0.12, lw=0)
    for m in result.moves:
        ax.axvline(m.start_s, color=MUTED, lw=0.5, alpha=0.6)


def rehearsal_timeline_figure(result: RehearsalResult):
    """Four stacked time lines (module docstring) against the session's time [s]."""
    tl = result.timeline
    fig = new_figure(9.0, 7.2)
    axes = fig.subplots(4, 1, sharex=True)
    axes[0].plot(tl.t_s, rad_to_deg(tl.deviation_rad), color=AFTER, lw=1.0)
    axes[0].set_ylabel("measurer from\nthe plan [deg]")
    axes[1].plot(tl.t_s, rad_to_deg(tl.elbow_drift_rad), color=AFTER, lw=1.0)
    axes[1].set_ylabel("elbow drift [deg]")
    clear = m_to_mm(np.where(np.isfinite(tl.clearance_m), tl.clearance_m, np.nan))
    axes[2].plot(tl.t_s, clear, color=AFTER, lw=1.0)
    touching = clear < 0
    if touching.any():
        axes[2].plot(tl.t_s[touching], clear[touching], ".", color=OUTLIER, ms=3, label="contact")
        axes[2].legend(fontsize=TEXT_PT, frameon=False, loc="upper right")
    axes[2].axhline(0.0, color=OUTLIER, lw=0.8, ls="--")
    axes[2].set_ylabel("least body\ndistance [mm]")
    axes[3].plot(tl.t_s, 100 * tl.limb_torque_fraction, color=AFTER, lw=1.0, label="limb")
    axes[3].plot(tl.t_s, 100 * tl.measurer_torque_fraction, color=HIGHLIGHT, lw=1.0, label="measurer")
    axes[3].axhline(100.0, color=OUTLIER, lw=0.8, ls="--")
    axes[3].set_ylabel("largest torque\n[% of limit]")
    axes[3].legend(fontsize=TEXT_PT, frameon=False, loc="upper right", ncol=2)
    axes[3].set_xlabel("time from the session's start [s] (shaded: dwells; thin lines: moves begin)")
    for ax in axes:
        _mark_moves(ax, result)
        style_axes(ax)
    fit_grid(fig)
    return fig


def _fmt(v, digits: int = 1) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _moves_table(moves: Sequence[MoveReport]) -> str:
    rows = [
        [
            m.label,
            f"{m.start_s:.1f}–{m.end_s:.1f}",
            f"{float(rad_to_deg(m.max_deviation_rad)):.2f} ({m.deviation_joint})",
            _fmt(deg_or_none(m.max_elbow_drift_rad), 2),
            _fmt(mm_or_none(m.min_clearance_m)),
            _fmt(mm_or_none(m.planned_min_clearance_m)),
            f"{float(m_to_mm(m.max_foot_error_m)):.2f}",
        ]
        for m in moves
    ]
    header = ["move", "time [s]", "measurer from plan [deg]", "elbow drift [deg]", "least distance [mm]"]
    header += ["planned clearance [mm]", "foot error [mm]"]
    return html_table(header, rows, numeric=(1, 2, 3, 4, 5, 6))


def render_rehearsal_report(result: RehearsalResult) -> RenderedReport:
    """Render the report of ``result`` (figures and HTML) without writing anything."""
    png = figure_png(rehearsal_timeline_figure(result))
    lines = [("fail", f) for f in result.flags()] or [("ok", "no contact, no limit passed, the measurer on its branch")]
    lines += [("info", note) for note in result.notes]
    actions = [] if result.clear else ["fix what the lines above name before the robots move (replan, hold the elbow, or move the limb)"]
    sections = [
        ("", verdict_html("ok" if result.clear else "fail", result.headline(), lines, actions, "nothing to fix: run the session")),
        (
            "Time lines",
            figure_html(
                png,
                "time lines of the rehearsal",
                "The measurer's deviation from the planned a1..a7 and its elbow drift, the least distance "
                "between the robots' collision bodies (below 0: contact), and each robot's largest drive torque "
                "as a share of its limit, over the session.",
            ),
        ),
        ("Moves", _moves_table(result.moves)),
    ]
    subtitle = f"{result.plan}: {result.duration_s:.1f} s rehearsed in MuJoCo {result.engine['mujoco']}; elbow {result.elbow}"
    page = render_page("Session rehearsal", sections, subtitle, footer="optcal rehearse report. Figures also saved as PNG in figures/.")
    return RenderedReport(page, {"rehearsal_timeline": png})
