"""Generic figures over plain arrays: joint strips against the limits, bars per pose (3-D positions:
:mod:`optcal.reports.positions_figure`).

None estimates anything; each takes arrays (positions in mm, angles in degrees) and
returns a :class:`matplotlib.figure.Figure` drawn by the Agg canvas.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from optcal.errors import ArgumentError
from optcal.files.units import joint_to_display
from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import (
    AFTER,
    HIGHLIGHT,
    INK,
    MUTED,
    OUTLIER,
    TEXT_PT,
    TITLE_PT,
    new_figure,
    pose_ticks,
    style_axes,
)

__all__ = ["as_mask", "as_matrix", "joint_strip_values", "joint_strips", "pose_bars"]


def as_matrix(q_deg, n_cols: int | None, name: str) -> np.ndarray:
    """``q_deg`` as a float (k, n_cols) array; :class:`~optcal.errors.ArgumentError` naming ``name`` otherwise."""
    q = np.asarray(q_deg, dtype=float)
    if q.ndim != 2 or (n_cols is not None and q.shape[1] != n_cols):
        want = f"(k, {n_cols})" if n_cols is not None else "(k, n)"
        raise ArgumentError(name, f"must have shape {want}, got {q.shape}")
    return q


def as_mask(mask, k: int, name: str) -> np.ndarray:
    """``mask`` as a (k,) bool array (None: all False); :class:`~optcal.errors.ArgumentError` naming ``name`` otherwise."""
    if mask is None:
        return np.zeros(k, bool)
    m = np.asarray(mask, dtype=bool)
    if m.shape != (k,):
        raise ArgumentError(name, f"must be a boolean mask of shape ({k},), got {m.shape}")
    return m


def _strip(ax, values: np.ndarray, lo: float, hi: float, marked: np.ndarray, margin, name: str, highlight_label: str):
    """One joint's strip: its readings as ticks in the limits' band, those outside as red crosses, a note."""
    row = np.zeros(values.shape[0])
    span = max(hi - lo, 1e-9)
    outside = (values < lo - 1e-9) | (values > hi + 1e-9)
    ax.axvspan(lo, hi, color="#eef2f7", linewidth=0)
    ax.axvline(lo, color=MUTED, linewidth=1.2)
    ax.axvline(hi, color=MUTED, linewidth=1.2)
    if margin is not None and 0 < margin < span / 2:
        for edge in (lo + margin, hi - margin):
            ax.axvline(edge, color=MUTED, linewidth=1.0, linestyle=":")
    plain = ~outside & ~marked
    ax.scatter(values[plain], row[plain], s=150, marker="|", color=AFTER, linewidths=1.1)
    if (marked & ~outside).any():
        ax.scatter(
            values[marked & ~outside],
            row[marked & ~outside],
            s=260,
            marker="|",
            color=HIGHLIGHT,
            linewidths=2.2,
            label=highlight_label,
        )
    if outside.any():
        ax.scatter(values[outside], row[outside], s=40, marker="x", color=OUTLIER, linewidths=1.2)
    used = (values.max() - values.min()) / span if values.size else 0.0
    note = f"{np.unique(np.round(values, 6)).size} distinct, {100 * used:.0f} % of range"
    if outside.any():
        note += f", {int(outside.sum())} outside"
    ax.text(1.01, 0.5, note, transform=ax.transAxes, va="center", fontsize=TEXT_PT, color=MUTED)
    ax.set_xlim(lo - 0.06 * span, hi + 0.06 * span)
    ax.set_ylim(-0.5, 0.5)
    ax.set_yticks([])
    ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=TEXT_PT)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    ax.tick_params(labelsize=TEXT_PT, colors=INK)


def _strip_legend(ax, highlight_label: str) -> None:
    handles = [
        Line2D([], [], color=AFTER, marker="|", linestyle="none", markersize=9, label="pose"),
        Line2D(
            [],
            [],
            color=HIGHLIGHT,
            marker="|",
            linestyle="none",
            markersize=10,
            mew=2.2,
            label=highlight_label,
        ),
    ]
    ax.legend(
        handles=handles,
        fontsize=TEXT_PT,
        frameon=False,
        loc="lower right",
        bbox_to_anchor=(1.0, 1.0),
        ncols=2,
    )


def joint_strip_values(
    q_rad: npt.ArrayLike,
    lower_rad: npt.ArrayLike,
    upper_rad: npt.ArrayLike,
    names: Sequence[str],
    prismatic: npt.ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """``(q, lower, upper, names)`` for :func:`joint_strips` from SI values: revolute joints in deg, prismatic
    ones in mm, their names marked ``[mm]`` (a lift's 300 mm is not 17 degrees)."""
    slides = np.zeros(len(names), bool) if prismatic is None else np.asarray(prismatic, bool)
    return (
        joint_to_display(q_rad, slides),
        joint_to_display(lower_rad, slides),
        joint_to_display(upper_rad, slides),
        [f"{n} [mm]" if s else n for n, s in zip(names, slides, strict=True)],
    )


def joint_strips(
    q_deg,
    lower_deg,
    upper_deg,
    names,
    highlight=None,
    highlight_label: str = "highlighted",
    title: str = "Joint coverage against the joint limits",
    margin_deg=None,
) -> Figure:
    """One strip per joint: joint angles [deg] of k poses against the joint limits.

    Args:
        q_deg: (k, n) joint angles [deg].
        lower_deg, upper_deg: (n,) joint limits [deg].
        names: (n,) joint names (the strips' labels).
        highlight: (k,) boolean mask of poses drawn in another colour (``highlight_label``
            in the legend), or None.
        margin_deg: the planning margin [deg] inside the limits (a scalar or one per
            joint), drawn as dotted lines, or None.
    Every reading is a tick at its angle (no jitter: coincident readings coincide;
    the note says how many distinct values a strip has). A reading outside the limits
    is a red cross; each strip notes how many distinct values it has and the share of
    the range they span.
    """
    names = list(names)
    q_deg = as_matrix(q_deg, len(names), "q_deg")
    lower, upper = (np.asarray(v, dtype=float).reshape(-1) for v in (lower_deg, upper_deg))
    if lower.shape != (len(names),) or upper.shape != (len(names),):
        raise ArgumentError(
            "lower_deg", f"and `upper_deg` must have one limit per joint ({len(names)}), "
            f"got {lower.shape} and {upper.shape}"
        )
    marked = as_mask(highlight, q_deg.shape[0], "highlight")
    n = len(names)
    margin = None if margin_deg is None else np.broadcast_to(np.asarray(margin_deg, dtype=float), (n,))
    fig = new_figure(9.0, 0.72 * n + 1.0 + 0.3 * marked.any())
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for k, ax in enumerate(axes):
        _strip(ax, q_deg[:, k], float(lower[k]), float(upper[k]), marked, None if margin is None else margin[k],
               names[k], highlight_label)
    fig.suptitle(title, fontsize=TITLE_PT, color=INK)
    if marked.any():
        _strip_legend(axes[0], highlight_label)
    unit = "joint angle [deg]" + ("; [mm] where marked" if any(str(n).endswith("[mm]") for n in names) else "")
    xlabel = f"{unit}; grey band: the limits" + (
        "; dotted: the planning margin" if margin is not None else ""
    )
    axes[-1].set_xlabel(xlabel, fontsize=TEXT_PT)
    fit_grid(fig)
    return fig


def pose_bars(
    labels,
    panels: dict,
    highlight=None,
    highlight_label: str = "highlighted",
    title: str = "",
    top: int = 0,
) -> Figure:
    """One bar per pose, one panel per quantity (stacked, sharing the pose axis).

    Args:
        labels: (k,) pose labels (the x ticks).
        panels: y label -> (k,) values, one panel each, in order. An infinite value
            (e.g. a pose without which a parameter is lost) is drawn hatched to the
            panel's top and marked ``∞``; NaN leaves the bar out.
        highlight: (k,) boolean mask of bars drawn in another colour, or None.
        top: when > 0, highlight instead the ``top`` tallest bars of each panel (an
            infinite one tallest): what a reader sees as "the top bars".
    """
    labels = [str(v) for v in labels]
    k = len(labels)
    if not panels:
        raise ArgumentError("panels", "is empty: give at least one quantity to draw")
    given = as_mask(highlight, k, "highlight")
    fig = new_figure(9.0, 2.1 * len(panels) + 0.9)
    any_marked = False
    axes = fig.subplots(len(panels), 1, squeeze=False, sharex=True)[:, 0]
    x = np.arange(k)
    for ax, (ylabel, values) in zip(axes, panels.items(), strict=True):
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (k,):
            raise ArgumentError("panels", f"entry '{ylabel}' has {v.size} values; `labels` has {k}: they must match")
        marked = _tallest(v, top) if top > 0 else given
        any_marked |= bool(marked.any())
        finite = np.isfinite(v)
        height = float(np.max(v[finite], initial=0.0)) * 1.15 or 1.0
        heights = np.where(np.isinf(v), height, np.where(finite, v, 0.0))
        colors = np.where(marked, HIGHLIGHT, AFTER)
        bars = ax.bar(x, heights, width=0.8, color=colors)
        for i in np.flatnonzero(np.isinf(v)):
            bars[i].set_hatch("///")
            bars[i].set_facecolor("white")
            bars[i].set_edgecolor(HIGHLIGHT if marked[i] else OUTLIER)
            ax.annotate(
                "∞", (i, height), xytext=(0, 2), textcoords="offset points", ha="center", fontsize=TEXT_PT
            )
        ax.set_ylim(0, height * 1.1)
        ax.set_ylabel(ylabel, fontsize=TEXT_PT)
        style_axes(ax)
        ax.grid(False, axis="x")
    handles = [Patch(color=AFTER, label="pose")]
    if any_marked:
        handles.append(Patch(color=HIGHLIGHT, label=highlight_label))
    if any(np.isinf(np.asarray(v, dtype=float)).any() for v in panels.values()):
        handles.append(Patch(facecolor="white", edgecolor=OUTLIER, hatch="///", label="∞ (beyond the scale)"))
    if len(handles) > 1:
        axes[0].legend(
            handles=handles,
            fontsize=TEXT_PT,
            frameon=False,
            loc="lower left",
            bbox_to_anchor=(0.0, 1.0),
            ncols=3,
        )
    if title:
        fig.suptitle(title, fontsize=TITLE_PT, color=INK)
    pose_ticks(axes[-1], labels)
    axes[-1].set_xlabel("pose", fontsize=TEXT_PT)
    fit_grid(fig)
    return fig


def _tallest(v: np.ndarray, n: int) -> np.ndarray:
    """Mask of the ``n`` largest of ``v`` (+inf largest, NaN never), ties broken by order."""
    key = np.where(np.isnan(v), -np.inf, v)
    picked = np.argsort(-key, kind="stable")[: min(n, int((~np.isnan(v)).sum()))]
    mask = np.zeros(v.shape, bool)
    mask[picked] = True
    return mask
