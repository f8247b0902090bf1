"""The offsets figure of a calibration: one small panel per joint, the estimate with ±1σ and ±2σ, each on its own scale.

Reads a :class:`optcal.results.calibration_result.CalibrationResult`; offsets in degrees
(millimetres for a prismatic joint) through the registry's display factors.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import AFTER, INK, MUTED, TEXT_PT, TITLE_PT, new_figure, style_axes
from optcal.reports.html_page import decimals_for_std
from optcal.results.calibration_result import CalibrationResult

__all__ = ["offset_errorbars"]


def offset_errorbars(
    result: CalibrationResult,
    reference_deg: Mapping[str, float] | None = None,
    reference_label: str = "reference",
) -> Figure:
    """One small panel per joint: the offset dq [deg], ±1σ (thick) and ±2σ (thin), each on its own scale.

    Args:
        reference_deg: joint name -> a reference offset [deg] (the truth of a
            simulation, the paper's Table II, a previous calibration), drawn as a
            black diamond labelled ``reference_label`` in the joint's panel, or None.

    Each panel's scale fits its own estimate ± 2.5σ (and the reference), so a ±0.01°
    bar is as visible as a ±1° one; the value ± σ is written under it. Offsets held by
    the datum convention are hollow circles at 0 labelled "not identifiable (held at 0)";
    offsets fixed by a zero prior std are hollow squares labelled "fixed".
    """
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    idx = reg.group_indices("offset")
    reference = dict(reference_deg or {})
    n = len(idx)
    per_row = min(max(n, 1), 6)
    rows = int(np.ceil(n / per_row)) if n else 1
    fig = new_figure(9.0, 2.55 * rows + 0.7)
    axes = fig.subplots(rows, per_row, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_axis_off()
    shown_reference = False
    for ax, i in zip(axes, idx, strict=False):
        p = reg[i]
        ref = reference.get(p.joint)
        _panel(ax, float(result.x[i] * p.to_display), float(result.std[i] * p.to_display), by[i], ref, p.joint)
        shown_reference = shown_reference or ref is not None
    if n:
        axes[0].set_ylabel("offset dq [deg]", fontsize=TEXT_PT)
    _legend(fig, shown_reference, any(by[i] == "convention" for i in idx), reference_label)
    fig.suptitle("Joint offsets dq [deg] (t = q + dq), each on its own scale", fontsize=TITLE_PT, color=INK)
    fit_grid(fig)
    return fig


def _estimate(ax, value: float, std: float, how: str) -> tuple[str, list[float]]:
    """Draw one offset by what determines it; ``(the words under it, the values its scale must show)``."""
    if how == "convention":
        ax.plot([0], [value], "o", markerfacecolor="none", markeredgecolor=MUTED, markersize=9)
        ax.text(
            0.5,
            0.78,
            "not\nidentifiable:\nheld at 0",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=TEXT_PT,
            color=MUTED,
        )
        return "convention", [value - 1.0, value + 1.0]
    if how == "fixed" or not np.isfinite(std):
        ax.plot([0], [value], "s", markerfacecolor="none", markeredgecolor=MUTED, markersize=8)
        return f"{value:+.4f}\nfixed", [value - 1e-3, value + 1e-3]
    ax.errorbar([0], [value], yerr=[2 * std], fmt="none", ecolor=AFTER, elinewidth=1.0, capsize=7, alpha=0.6)
    ax.errorbar(
        [0],
        [value],
        yerr=[std],
        fmt="o",
        color=AFTER,
        ecolor=AFTER,
        elinewidth=3.0,
        capsize=0,
        markersize=6,
    )
    d = decimals_for_std(std)
    words = f"{value:+.{d}f}\n± {std:.{d}f}" + (" (prior)" if how == "prior" else "")
    return words, [value - 2.5 * std, value + 2.5 * std]


def _panel(ax, value: float, std: float, how: str, ref, joint: str) -> None:
    """One joint's panel: the estimate, the reference (a diamond) if any, its own scale and words."""
    words, span = _estimate(ax, value, std, how)
    if ref is not None:
        ax.plot([0.32], [float(ref)], "D", color=INK, markersize=5)
        ax.annotate(
            "",
            (0.32, float(ref)),
            xytext=(0.0, float(ref)),
            arrowprops={"arrowstyle": "-", "color": INK, "linewidth": 0.8, "linestyle": ":"},
        )
        span += [float(ref)]
    lo, hi = min(span), max(span)
    pad = 0.12 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlim(-0.6, 0.6)
    ax.set_xticks([])
    ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
    if how == "convention" and ref is None:
        ax.set_yticks([0.0])
    ax.yaxis.get_major_formatter().set_useOffset(False)
    # pinned at the top (matplotlib's own place, without measuring the y axis for it) unless the y labels may take
    # a ×10^n above the axes (scientific notation: largest |tick| < 1e-4 or >= 1e6), which would push it up
    pinned = 1e-3 <= max(abs(lo - pad), abs(hi + pad)) < 1e5
    ax.set_title(joint, fontsize=TITLE_PT, color=INK, y=1.0 if pinned else None)
    ax.set_xlabel(words, fontsize=TEXT_PT, color=MUTED if how in ("convention", "fixed") else INK)
    style_axes(ax)
    ax.grid(False, axis="x")


def _legend(fig, shown_reference: bool, any_convention: bool, reference_label: str) -> None:
    handles = [
        Line2D([], [], color=AFTER, marker="o", linewidth=3.0, label="estimate ±1σ"),
        Line2D([], [], color=AFTER, alpha=0.6, linewidth=1.0, label="±2σ"),
    ]
    if shown_reference:
        handles.append(
            Line2D([], [], color=INK, marker="D", linestyle="none", markersize=5, label=reference_label)
        )
    if any_convention:
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                markerfacecolor="none",
                markeredgecolor=MUTED,
                linestyle="none",
                label="held at 0 by convention",
            )
        )
    fig.legend(
        handles=handles, loc="outside lower center", ncols=len(handles), fontsize=TEXT_PT, frameon=False
    )
