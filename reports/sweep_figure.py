"""The sweep figure: predicted std of each parameter against the number of poses (log y).

Offsets and frame parameters in separate panels (the frames' nuisance parameters
would otherwise crowd the offsets); each line is named at its end, the names
pushed apart vertically so none overprints another; the log axis carries 1-2-5
labels per decade (plain numbers) and the marks ("plan: 30") their own rows.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter
from matplotlib.transforms import blended_transform_factory

from optcal.errors import ArgumentError
from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import (
    INK,
    MUTED,
    TEXT_PT,
    TITLE_PT,
    laid_out,
    new_figure,
    spread_positions,
    style_axes,
    text_box,
)

__all__ = ["sweep_plot"]

_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def _panels(predicted_std: dict) -> list[tuple[str, dict]]:
    offsets = {k: v for k, v in predicted_std.items() if k.startswith("offset.")}
    frames = {k: v for k, v in predicted_std.items() if not k.startswith("offset.")}
    return [(what, group) for what, group in (("joint offsets", offsets), ("frames", frames)) if group]


def _log_ticks(ax, lo: float, hi: float) -> None:
    decades = np.log10(hi / lo)
    subs = (1.0,) if decades > 4 else (1.0, 2.0, 5.0) if decades > 1.2 else tuple(np.arange(1.0, 10.0))
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=subs))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=tuple(np.arange(1.0, 10.0))))
    ax.yaxis.set_minor_formatter(NullFormatter())


def sweep_plot(
    sizes,
    predicted_std: dict[str, list],
    ylabel: str = "predicted 1σ",
    title: str = "Predicted std against the number of poses",
    marks: dict | None = None,
) -> Figure:
    """Predicted std against the number of poses (log y), one line per parameter.

    Args:
        sizes: (K,) numbers of poses.
        predicted_std: parameter name -> (K,) predicted std (in the unit named by ``ylabel``);
            non-finite or non-positive entries are left out of the line. Names starting
            ``offset.`` go to one panel, the others (frames) to a second one.
        marks: label -> number of poses, each drawn as a vertical dashed line in every
            panel, labelled once (the top panel), each label in its own row, or None.
    """
    sizes = np.asarray(sizes, dtype=float)
    if sizes.ndim != 1 or sizes.size == 0:
        raise ArgumentError("sizes", f"must be a non-empty 1-D sequence, got shape {sizes.shape}")
    for name, values in predicted_std.items():
        if len(values) != sizes.size:
            raise ArgumentError(
                "predicted_std", f"entry '{name}' has {len(values)} values; `sizes` has {sizes.size}: they must match"
            )
    panels = _panels(predicted_std) or [("", {})]
    fig = new_figure(9.0, 0.9 + 3.3 * len(panels))
    axes = fig.subplots(len(panels), 1, squeeze=False, sharex=True)[:, 0]
    ends = []  # per panel: (name, x_end, y_end, colour)
    for ax, (what, group) in zip(axes, panels, strict=True):
        panel_ends = []
        every = []
        for k, (name, values) in enumerate(group.items()):
            v = np.asarray(values, dtype=float)
            ok = np.isfinite(v) & (v > 0)
            colour = f"C{k % 10}"
            ax.plot(
                sizes[ok],
                v[ok],
                marker=_MARKERS[k % len(_MARKERS)],
                markersize=4.5,
                markerfacecolor="none" if k % 2 else colour,
                linewidth=1.3,
                linestyle=_STYLES[k % len(_STYLES)],
                color=colour,
                label=name,
            )
            if ok.any():
                last = np.flatnonzero(ok)[-1]
                panel_ends.append((name, sizes[last], v[last], colour))
                every.append(v[ok])
        ax.set_yscale("log")
        if every:
            allv = np.concatenate(every)
            lo, hi = float(allv.min()) / 1.25, float(allv.max()) * 1.25
            ax.set_ylim(lo, hi)
            _log_ticks(ax, lo, hi)
        ax.set_ylabel(ylabel, fontsize=TEXT_PT)
        if what:
            ax.set_title(what, fontsize=TEXT_PT + 0.5, color=INK, loc="left", y=1.0)
        style_axes(ax)
        ax.grid(True, which="minor", color="#f1f3f5", linewidth=0.4)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        for size in (marks or {}).values():
            ax.axvline(float(size), color=MUTED, linestyle="--", linewidth=1.0, zorder=1)
        ends.append(panel_ends)
    span = float(sizes.max() - sizes.min()) or 1.0
    axes[-1].set_xlim(float(sizes.min()) - 0.03 * span, float(sizes.max()) + 0.03 * span)
    axes[-1].set_xlabel("number of poses", fontsize=TEXT_PT)
    fig.suptitle(title, fontsize=TITLE_PT, color=INK)
    _label_marks(axes[0], marks or {}, float(sizes.min()), float(sizes.max()))
    _label_ends(fig, axes, ends)
    return fig


def _label_marks(ax, marks: dict, x_lo: float, x_hi: float) -> None:
    """Each mark's label in its own row at the top of the panel, beside its line, on white."""
    middle = 0.5 * (x_lo + x_hi)
    for row, (label, size) in enumerate(sorted(marks.items(), key=lambda kv: -float(kv[1]))):
        right_half = float(size) > middle
        ax.annotate(
            label,
            (float(size), 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(-4 if right_half else 4, -4 - 14 * row),
            textcoords="offset points",
            ha="right" if right_half else "left",
            va="top",
            fontsize=TEXT_PT,
            color=MUTED,
            bbox={"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.85},
        )


def _label_ends(fig, axes, ends) -> None:
    """Name each line at its end, right of the axes; names pushed apart vertically (display px).

    Laid out once (not drawn) with the names at their wished height so the layout leaves room for
    them, the layout then frozen, and the names spread by :func:`spread_positions`.
    """
    placed = []
    for ax, panel_ends in zip(axes, ends, strict=True):
        to = blended_transform_factory(ax.transAxes, ax.transData)
        for name, x, y, colour in panel_ends:
            text = ax.annotate(
                name,
                (x, y),
                xytext=(1.02, y),
                textcoords=to,
                va="center",
                ha="left",
                fontsize=TEXT_PT,
                color=colour,
                annotation_clip=False,
                arrowprops={"arrowstyle": "-", "color": colour, "linewidth": 0.6, "shrinkA": 1, "shrinkB": 3},
            )
            placed.append((ax, text, y))
    fit_grid(fig, axes)  # room on the right for the names
    if not placed:
        return
    renderer = laid_out(fig)
    for ax in axes:
        mine = [(t, y) for a, t, y in placed if a is ax]
        if not mine:
            continue
        height = max(text_box(t, renderer).height for t, _ in mine)
        wished = np.array([ax.transData.transform((0.0, y))[1] for _, y in mine])
        box = ax.get_window_extent(renderer)
        ys = spread_positions(wished, 1.15 * height, box.y0 + 0.5 * height, box.y1 - 0.5 * height)
        inverse = ax.transData.inverted()
        for (text, _), y_px in zip(mine, ys, strict=True):
            text.set_position((1.02, float(inverse.transform((0.0, y_px))[1])))
