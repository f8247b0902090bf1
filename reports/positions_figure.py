"""A 3-D figure of positions [mm]: points coloured by a value, highlighted ones ringed, robots as sticks.

Takes plain arrays (positions in mm) and returns a :class:`matplotlib.figure.Figure` drawn by
the Agg canvas; labels far apart are kept, those that would overlap on the page dropped.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from optcal.errors import ArgumentError
from optcal.reports.figure_layout import PAD_PT, text_size_pt
from optcal.reports.figure_style import (
    AFTER,
    HIGHLIGHT,
    INK,
    MUTED,
    OUTLIER,
    TEXT_PT,
    TITLE_PT,
    laid_out,
    new_figure,
    text_box,
)
from optcal.reports.pose_figures import as_mask, as_matrix

__all__ = ["STICK_COLOURS", "positions_3d", "spread_picks"]


def spread_picks(p: np.ndarray, n: int, first: np.ndarray) -> list[int]:
    """Up to ``n`` indices of ``p`` (k, 3) far apart (farthest-point order), after those in ``first``."""
    picks = [int(i) for i in first]
    if not len(p) or n <= len(picks):
        return picks
    d = np.full(len(p), np.inf)
    for i in picks or [0]:
        d = np.minimum(d, np.linalg.norm(p - p[i], axis=1))
    if not picks:
        picks = [0]
    while len(picks) < min(n, len(p)):
        i = int(np.argmax(d))
        if d[i] <= 0:
            break
        picks.append(i)
        d = np.minimum(d, np.linalg.norm(p - p[i], axis=1))
    return picks


def _drop_overlapping(fig, fixed, texts) -> None:
    """Hide each of ``texts`` whose box overlaps one of ``fixed`` or one kept before it, or leaves the canvas."""
    renderer = laid_out(fig)
    kept = [text_box(t, renderer) for t in fixed if t.get_visible()]
    for t in texts:
        box = text_box(t, renderer)
        if (
            any(box.overlaps(k) for k in kept)
            or not fig.bbox.contains(box.x0, box.y0)
            or not fig.bbox.contains(box.x1, box.y1)
        ):
            t.set_visible(False)
        else:
            kept.append(box)


STICK_COLOURS = ("#374151", HIGHLIGHT, "#7c3aed", "#0f766e")


def positions_3d(
    p_mm,
    values=None,
    value_label: str = "",
    highlight=None,
    labels=None,
    highlight_label: str = "highlighted",
    path: str | None = None,
    landmarks: dict | None = None,
    title: str = "Tool positions",
    cmap: str = "viridis",
    vmin: float | None = None,
    sticks: dict | None = None,
    numbered: int = 8,
) -> Figure:
    """A 3-D scatter of k positions [mm], optionally coloured by a value per point.

    Args:
        p_mm: (k, 3) positions [mm] in one frame (the axes are labelled x, y, z [mm]).
        values: (k,) colour of each point (colour bar ``value_label``), or None for one colour.
            The colour scale runs from ``vmin`` (None: the smallest value) to the largest
            value of the points not highlighted: a highlighted outlier would otherwise flatten it.
        highlight: (k,) boolean mask of points ringed in red and labelled ``"pose <label>"``
            from ``labels`` ((k,) strings); ``highlight_label`` in the legend.
        labels: (k,) pose labels; up to ``numbered`` points far apart (and every
            highlighted one) carry theirs, fewer where two would overlap on the page.
        path: join the points in their order by a thin line with this legend label
            (e.g. ``"measuring order"``), or None.
        landmarks: label -> (3,) position [mm] drawn as a black marker with its label
            (e.g. the frame's origin); they count in the axes' extent.
        sticks: legend label -> a list of (m, 3) polylines [mm] (e.g. a robot's base,
            joint origins and tool at a few poses), drawn as lines through dots; they
            count in the axes' extent.
    """
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    p_mm = as_matrix(p_mm, 3, "p_mm")
    k = p_mm.shape[0]
    flagged = as_mask(highlight, k, "highlight")
    if labels is not None and len(labels) != k:
        raise ArgumentError("labels", f"has {len(labels)} entries; `p_mm` has {k} points: they must match")
    marks = {name: np.asarray(xyz, dtype=float).reshape(3) for name, xyz in (landmarks or {}).items()}
    lines = {
        name: [as_matrix(line, 3, f"sticks['{name}']") for line in polylines]
        for name, polylines in (sticks or {}).items()
    }
    fig = new_figure(6.9, 5.9)
    ax = fig.add_subplot(projection="3d")
    if path and k > 1:
        ax.plot(p_mm[:, 0], p_mm[:, 1], p_mm[:, 2], color=MUTED, linewidth=0.7, alpha=0.7, label=path)
    values = None if values is None else np.asarray(values, dtype=float).reshape(-1)
    points = _points(ax, p_mm, values, flagged, cmap, vmin)
    _sticks(ax, lines)
    numbers = _labels(ax, p_mm, flagged, labels, numbered, highlight_label)
    for name, xyz in marks.items():
        ax.plot(*([v] for v in xyz), marker="s", color=INK, markersize=5, linestyle="none")
        ax.text(*xyz, f"  {name}", color=INK, fontsize=TEXT_PT)
    if flagged.any() or (path and k > 1) or lines:
        ax.legend(fontsize=TEXT_PT, frameon=False, loc="upper left", bbox_to_anchor=(0.0, 1.0))
    extent = np.vstack([p_mm, *marks.values(), *(line for ls in lines.values() for line in ls)])
    _axes_3d(ax, extent, title)
    _place(fig, ax, points if values is not None else None, values, value_label, bool(flagged.any()))
    if numbers:
        _drop_overlapping(fig, [t for t in ax.texts if t not in numbers], numbers)
    return fig


def _points(ax, p_mm: np.ndarray, values, flagged: np.ndarray, cmap: str, vmin):
    """The scatter of the points, in one colour or coloured by ``values`` (scale: the points not flagged)."""
    style = {"s": 28, "depthshade": False, "edgecolors": "none"}
    if values is None:
        return ax.scatter(p_mm[:, 0], p_mm[:, 1], p_mm[:, 2], color=AFTER, **style)
    k = p_mm.shape[0]
    if values.shape != (k,):
        raise ArgumentError("values", f"must have one value per point ({k}), got {values.shape}")
    inliers = values[~flagged] if (~flagged).any() else values
    vmin = float(inliers.min()) if vmin is None else float(vmin)
    vmax = float(inliers.max())
    return ax.scatter(
        p_mm[:, 0],
        p_mm[:, 1],
        p_mm[:, 2],
        c=values,
        cmap=cmap,
        vmin=vmin,
        vmax=max(vmax, vmin + 1e-12),
        **style,
    )


def _sticks(ax, lines: dict) -> None:
    """Each named set of polylines as lines through dots, one colour per name."""
    for colour, (name, polylines) in zip(STICK_COLOURS * len(lines), lines.items(), strict=False):
        for j, line in enumerate(polylines):
            ax.plot(
                line[:, 0],
                line[:, 1],
                line[:, 2],
                color=colour,
                linewidth=1.8,
                marker="o",
                markersize=3,
                label=name if j == 0 else None,
            )


def _labels(ax, p_mm: np.ndarray, flagged: np.ndarray, labels, numbered: int, highlight_label: str) -> list:
    """Ring and name the flagged points; label up to ``numbered`` others far apart (returned: may be dropped)."""
    numbers = []
    if flagged.any():
        ax.scatter(
            p_mm[flagged, 0],
            p_mm[flagged, 1],
            p_mm[flagged, 2],
            s=120,
            facecolors="none",
            edgecolors=OUTLIER,
            linewidths=1.5,
            depthshade=False,
            label=highlight_label,
        )
        if labels is not None:
            for i in np.flatnonzero(flagged):
                ax.text(*p_mm[i], f"  pose {labels[i]}", color=OUTLIER, fontsize=TEXT_PT)
    if labels is not None and numbered > 0:
        for pick in spread_picks(p_mm, numbered + int(flagged.sum()), np.flatnonzero(flagged))[
            int(flagged.sum()) :
        ]:
            numbers.append(ax.text(*p_mm[pick], f" {labels[pick]}", color=INK, fontsize=TEXT_PT))
    return numbers


def _axes_3d(ax, extent: np.ndarray, title: str) -> None:
    """Equal-scale box over ``extent`` (m, 3) [mm], labelled axes, few ticks, the title."""
    ax.set_box_aspect(np.maximum(np.ptp(extent, axis=0), 1e-3 * max(np.ptp(extent), 1.0)), zoom=0.86)
    for set_label, axis in ((ax.set_xlabel, "x"), (ax.set_ylabel, "y"), (ax.set_zlabel, "z")):
        set_label(f"{axis} [mm]", fontsize=TEXT_PT, labelpad=14)
    ax.tick_params(labelsize=TEXT_PT)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=4))
    ax.set_title(title, fontsize=TITLE_PT, color=INK)


_BAR_PT = 12.0  # the colour bar's width


def _place(fig, ax, points, values, value_label: str, flagged: bool) -> None:
    """The 3-D axes under its title, a colour bar (if ``points`` is given: its label on the right) beside it."""
    W, H = (v * 72.0 for v in fig.get_size_inches())
    top = PAD_PT + text_size_pt(ax.get_title(), TITLE_PT)[1] + 6.0
    right = PAD_PT
    if points is not None:
        ticks = max(text_size_pt(f"{v:.3g}", TEXT_PT)[0] for v in (np.nanmin(values), np.nanmax(values), 0.125))
        right += _BAR_PT + 7.0 + ticks + 4.0 + text_size_pt(value_label, TEXT_PT)[1]
    ax.set_position((0.0, 0.0, 1.0 - right / W, 1.0 - top / H))
    if points is not None:
        height = 0.55 * (1.0 - top / H)
        cax = fig.add_axes((1.0 - right / W, 0.5 * (1.0 - top / H - height), _BAR_PT / W, height))
        _colour_bar(fig, cax, points, values, value_label, flagged)


def _colour_bar(fig, cax, points, values: np.ndarray, value_label: str, flagged: bool) -> None:
    cbar = fig.colorbar(points, cax=cax, extend="max" if flagged else "neither")
    cbar.set_label(value_label, fontsize=TEXT_PT)
    cbar.ax.tick_params(labelsize=TEXT_PT)
    if np.array_equal(values, np.round(values)):  # counts, orders: integer ticks
        cbar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
