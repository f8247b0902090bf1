"""Generic figures over plain arrays: joint strips against the limits, 3-D positions, bars per pose.

None estimates anything; each takes arrays (positions in mm, angles in degrees) and
returns a :class:`matplotlib.figure.Figure` drawn by the Agg canvas.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from optcal.errors import ArgumentError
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
    text_box,
)

__all__ = ["joint_strips", "pose_bars", "positions_3d"]


def _as_matrix(q_deg, n_cols: int | None, name: str) -> np.ndarray:
    q = np.asarray(q_deg, dtype=float)
    if q.ndim != 2 or (n_cols is not None and q.shape[1] != n_cols):
        want = f"(k, {n_cols})" if n_cols is not None else "(k, n)"
        raise ArgumentError(f"`{name}` must have shape {want}, got {q.shape}")
    return q


def _as_mask(mask, k: int, name: str) -> np.ndarray:
    if mask is None:
        return np.zeros(k, bool)
    m = np.asarray(mask, dtype=bool)
    if m.shape != (k,):
        raise ArgumentError(f"`{name}` must be a boolean mask of shape ({k},), got {m.shape}")
    return m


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
    q_deg = _as_matrix(q_deg, len(names), "q_deg")
    lower, upper = (np.asarray(v, dtype=float).reshape(-1) for v in (lower_deg, upper_deg))
    if lower.shape != (len(names),) or upper.shape != (len(names),):
        raise ArgumentError(
            f"`lower_deg` and `upper_deg` must have one limit per joint ({len(names)}), "
            f"got {lower.shape} and {upper.shape}"
        )
    marked = _as_mask(highlight, q_deg.shape[0], "highlight")
    n = len(names)
    margin = None if margin_deg is None else np.broadcast_to(np.asarray(margin_deg, dtype=float), (n,))
    fig = new_figure(9.0, 0.72 * n + 1.0 + 0.3 * marked.any())
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    row = np.zeros(q_deg.shape[0])
    for k, ax in enumerate(axes):
        lo, hi = float(lower[k]), float(upper[k])
        span = max(hi - lo, 1e-9)
        values = q_deg[:, k]
        outside = (values < lo - 1e-9) | (values > hi + 1e-9)
        ax.axvspan(lo, hi, color="#eef2f7", linewidth=0)
        ax.axvline(lo, color=MUTED, linewidth=1.2)
        ax.axvline(hi, color=MUTED, linewidth=1.2)
        if margin is not None and 0 < margin[k] < span / 2:
            for edge in (lo + margin[k], hi - margin[k]):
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
        ax.set_ylabel(names[k], rotation=0, ha="right", va="center", fontsize=TEXT_PT)
        for side in ("top", "right", "left"):
            ax.spines[side].set_visible(False)
        ax.tick_params(labelsize=TEXT_PT, colors=INK)
    fig.suptitle(title, fontsize=TITLE_PT, color=INK)
    if marked.any():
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
        axes[0].legend(
            handles=handles,
            fontsize=TEXT_PT,
            frameon=False,
            loc="lower right",
            bbox_to_anchor=(1.0, 1.0),
            ncols=2,
        )
    xlabel = "joint angle [deg]; grey band: the limits" + (
        "; dotted: the planning margin" if margin is not None else ""
    )
    axes[-1].set_xlabel(xlabel, fontsize=TEXT_PT)
    return fig


def _spread_picks(p: np.ndarray, n: int, first: np.ndarray) -> list[int]:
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
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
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

    p_mm = _as_matrix(p_mm, 3, "p_mm")
    k = p_mm.shape[0]
    flagged = _as_mask(highlight, k, "highlight")
    if labels is not None and len(labels) != k:
        raise ArgumentError(f"`labels` has {len(labels)} entries; `p_mm` has {k} points: they must match")
    marks = {name: np.asarray(xyz, dtype=float).reshape(3) for name, xyz in (landmarks or {}).items()}
    lines = {
        name: [_as_matrix(line, 3, f"sticks['{name}']") for line in polylines]
        for name, polylines in (sticks or {}).items()
    }
    fig = new_figure(6.9, 5.9)
    ax = fig.add_subplot(projection="3d")
    if path and k > 1:
        ax.plot(p_mm[:, 0], p_mm[:, 1], p_mm[:, 2], color=MUTED, linewidth=0.7, alpha=0.7, label=path)
    style = {"s": 28, "depthshade": False, "edgecolors": "none"}
    if values is None:
        points = ax.scatter(p_mm[:, 0], p_mm[:, 1], p_mm[:, 2], color=AFTER, **style)
    else:
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != (k,):
            raise ArgumentError(f"`values` must have one value per point ({k}), got {values.shape}")
        inliers = values[~flagged] if (~flagged).any() else values
        vmin = float(inliers.min()) if vmin is None else float(vmin)
        vmax = float(inliers.max())
        points = ax.scatter(
            p_mm[:, 0],
            p_mm[:, 1],
            p_mm[:, 2],
            c=values,
            cmap=cmap,
            vmin=vmin,
            vmax=max(vmax, vmin + 1e-12),
            **style,
        )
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
        for i in _spread_picks(p_mm, numbered + int(flagged.sum()), np.flatnonzero(flagged))[
            int(flagged.sum()) :
        ]:
            numbers.append(ax.text(*p_mm[i], f" {labels[i]}", color=INK, fontsize=TEXT_PT))
    for name, xyz in marks.items():
        ax.plot(*([v] for v in xyz), marker="s", color=INK, markersize=5, linestyle="none")
        ax.text(*xyz, f"  {name}", color=INK, fontsize=TEXT_PT)
    if flagged.any() or (path and k > 1) or lines:
        ax.legend(fontsize=TEXT_PT, frameon=False, loc="upper left", bbox_to_anchor=(0.0, 1.02))
    extent = np.vstack([p_mm, *marks.values(), *(line for ls in lines.values() for line in ls)])
    ax.set_box_aspect(np.maximum(np.ptp(extent, axis=0), 1e-3 * max(np.ptp(extent), 1.0)), zoom=0.86)
    for set_label, axis in ((ax.set_xlabel, "x"), (ax.set_ylabel, "y"), (ax.set_zlabel, "z")):
        set_label(f"{axis} [mm]", fontsize=TEXT_PT, labelpad=14)
    ax.tick_params(labelsize=TEXT_PT)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=4))
    ax.set_title(title, fontsize=TITLE_PT, color=INK)
    if values is not None:
        cbar = fig.colorbar(
            points, ax=ax, shrink=0.55, pad=0.0, fraction=0.04, extend="max" if flagged.any() else "neither"
        )
        cbar.set_label(value_label, fontsize=TEXT_PT)
        cbar.ax.tick_params(labelsize=TEXT_PT)
        if np.array_equal(values, np.round(values)):  # counts, orders: integer ticks
            cbar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    if numbers:
        _drop_overlapping(fig, [t for t in ax.texts if t not in numbers], numbers)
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
        raise ArgumentError("`panels` is empty: give at least one quantity to draw")
    given = _as_mask(highlight, k, "highlight")
    fig = new_figure(9.0, 2.1 * len(panels) + 0.9)
    any_marked = False
    axes = fig.subplots(len(panels), 1, squeeze=False, sharex=True)[:, 0]
    x = np.arange(k)
    for ax, (ylabel, values) in zip(axes, panels.items(), strict=True):
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (k,):
            raise ArgumentError(
                f"`panels['{ylabel}']` has {v.size} values; `labels` has {k}: they must match"
            )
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
    return fig


def _tallest(v: np.ndarray, n: int) -> np.ndarray:
    """Mask of the ``n`` largest of ``v`` (+inf largest, NaN never), ties broken by order."""
    key = np.where(np.isnan(v), -np.inf, v)
    picked = np.argsort(-key, kind="stable")[: min(n, int((~np.isnan(v)).sum()))]
    mask = np.zeros(v.shape, bool)
    mask[picked] = True
    return mask
