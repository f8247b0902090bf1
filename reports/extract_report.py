"""The extract report: the recording's time line (speeds, plateaus, the clock offset) on one page.

The figure :func:`extract_timeline` draws the limb's joint speed and the
measured tool speed (read on the limb's clock through the estimated offset)
over the recording, the kept plateaus shaded, the dropped ones hatched; the
page adds the clock offset, the streams and their faults, and the plateaus.
"""

from __future__ import annotations

import html
import math

import numpy as np

from optcal.recording.extraction_result import Extraction
from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import (
    AFTER,
    HIGHLIGHT,
    INK,
    NOISE,
    OUTLIER,
    TEXT_PT,
    TITLE_PT,
    new_figure,
    style_axes,
)
from optcal.reports.html_page import (
    RenderedReport,
    cards_html,
    figure_html,
    figure_png,
    html_table,
    render_page,
)

__all__ = ["extract_timeline", "render_extract_report"]


def extract_timeline(ex: Extraction):
    """Joint speed [deg/s] and tool speed [mm/s] over time [s], plateaus shaded, the offset in the title."""
    tr = ex.trace
    fig = new_figure(9.2, 4.2)
    ax_q, ax_p = fig.subplots(2, 1, sharex=True)
    for ax in (ax_q, ax_p):
        style_axes(ax)
        for p in ex.plateaus:
            a, b = p.window_s
            if p.kept:
                ax.axvspan(a, b, color=NOISE, alpha=0.18, lw=0)
            else:
                ax.axvspan(a, b, facecolor="none", edgecolor=OUTLIER, hatch="///", lw=0)
    if tr is not None:  # always there in an extraction's result
        ax_q.plot(tr.time_s, np.degrees(tr.joint_speed_rad_s), color=AFTER, lw=0.9)
        ax_p.plot(tr.time_s, tr.tool_speed_m_s * 1e3, color=HIGHLIGHT, lw=0.9)
    ax_q.set_ylabel("limb joint speed [deg/s]", fontsize=TEXT_PT, color=INK)
    ax_p.set_ylabel("measured tool speed [mm/s]", fontsize=TEXT_PT, color=INK)
    ax_p.set_xlabel("time on the limb's clock [s]", fontsize=TEXT_PT, color=INK)
    c = ex.clock
    std = f" ± {c.std_s * 1e3:.2g} ms" if c.std_s is not None else ""
    ax_q.set_title(
        f"{len(ex.kept)} plateaus kept (shaded), {len(ex.plateaus) - len(ex.kept)} dropped (hatched); "
        f"measurer clock - limb clock = {c.offset_s:.4f} s{std}",
        fontsize=TITLE_PT,
        color=INK,
        loc="left",
    )
    fit_grid(fig)
    return fig


def _stream_rows(ex: Extraction) -> list:
    return [
        (
            s.role,
            s.topic,
            s.msgtype,
            s.messages,
            f"{s.rate_hz:.4g}",
            ", ".join(f"{k}: {v}" for k, v in s.faults.items()) or "none",
            len(s.gaps_s),
        )
        for s in ex.streams
    ]


def _plateau_rows(ex: Extraction) -> list[tuple[object, ...]]:
    rows: list[tuple[object, ...]] = []
    for i, (p, match) in enumerate(zip(ex.plateaus, ex.plateau_matches(), strict=True)):
        rows.append(
            (
                i + 1,
                f"{p.window_s[0]:.2f}-{p.window_s[1]:.2f}",
                p.n_measurer,
                f"{max(v * 1e3 for v in p.position_std_m):.3g}",
                f"{max(math.degrees(v) for v in p.orientation_std_rad):.3g}" if p.orientation_std_rad.size else "-",
                "" if match is None else match.pose or match.status or "",
                "kept" if p.kept else p.dropped,
            )
        )
    return rows


def render_extract_report(ex: Extraction) -> RenderedReport:
    """The page and its figure, in memory (``.files()`` for an output set)."""
    png = figure_png(extract_timeline(ex))
    c = ex.clock
    cards = [
        ("measurements", str(ex.measurements().n_poses)),
        ("plateaus kept", f"{len(ex.kept)} of {len(ex.plateaus)}"),
        ("clock offset", f"{c.offset_s:.4f} s"),
        ("its std", "-" if c.std_s is None else f"{c.std_s * 1e3:.2g} ms"),
    ]
    caption = (
        f"The limb's joint speed and the measured tool speed, the measurer read at t + {c.offset_s:.4f} s "
        f"({c.method}). A plateau is where both are still for min_dwell_s = {ex.settings.min_dwell_s:g} s; "
        f"{ex.settings.trim_s:g} s is cut from each end before averaging."
    )
    rep = ex.repeatability()
    rep_text = ""
    if rep is not None:
        ori = f", {', '.join(f'{v:.3g}' for v in rep.orientation_deg)} deg" if rep.orientation_deg else " (positions only)"
        rep_text = (
            f"<p>Plateau scatter, pooled per axis (the instrument's repeatability at rest): "
            f"{', '.join(f'{v:.3g}' for v in rep.position_mm)} mm{ori}; the noise model: "
            f"{rep.noise_position_mm:.3g} mm, {rep.noise_orientation_deg:.3g} deg.</p>"
        )
    sections = [
        ("", cards_html(cards)),
        ("Time line", figure_html(png, "speeds over time with the plateaus", caption) + rep_text),
        (
            "Streams",
            html_table(
                ["role", "topic", "type", "messages", "rate [Hz]", "faults", "gaps"], _stream_rows(ex), numeric=(3, 4, 6)
            ),
        ),
        (
            "Plateaus",
            html_table(
                ["#", "t [s]", "samples", "pos. std [mm]", "ori. std [deg]", "plan pose", "kept"],
                _plateau_rows(ex),
                numeric=(0, 2, 3, 4),
            ),
        ),
    ]
    if ex.warnings:
        sections.append(("Warnings", "".join(f"<p>{html.escape(w)}</p>" for w in ex.warnings)))
    page = render_page(
        "Extraction report",
        sections,
        f"{', '.join(ex.recordings)}: {ex.stamps} stamps, session '{ex.session}'",
        footer="optcal extract report. The figure is also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, {"timeline": png})

