"""Fixed margins for the report figures, from their text's font metrics: the room a layout engine makes, unmeasured.

Matplotlib's constrained layout measures every tick label, axis label and title by laying
the figure out twice before it is drawn (and ``savefig`` then pre-draws once more): most of a
report figure's cost. :func:`fit_grid` makes the same room from estimates instead: each
text's width from the font's advance widths (:func:`text_size_pt`, cached per string) and its
height from the font's line height, the tick labels from the axis' own locator and formatter
(no tick is created). It sets the figure's subplot parameters so that a grid of axes
(``fig.subplots``) has, around every axes, its tick labels, axis labels, title, the legends
anchored outside it (above or below) and the notes right of it; above the grid the suptitle,
below it a figure legend (``loc="outside lower center"``). Three times: the ticks a locator picks
depend on the axes' size, and so do the legends wider than their axes. All sizes in points (1/72 in); the figure's dpi does not matter.
"""

from __future__ import annotations

import re
from functools import lru_cache

import numpy as np
from matplotlib import rcParams
from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.cbook import is_math_text
from matplotlib.font_manager import FontProperties
from matplotlib.ticker import NullFormatter
from matplotlib.transforms import Transform

__all__ = ["PAD_PT", "axes_room_pt", "fit_grid", "legend_size_pt", "text_size_pt"]

PAD_PT = 4.0  # around the grid, at the figure's edge, and between one axes' decorations and the next's
_LINE_EM = 1.2 * 1.17  # a line's height: the line spacing times the font's ascent + descent (DejaVu Sans)
_SLACK = 1.04  # estimates a little wide: hinting and kerning differ from the advance widths by a few %
_UPPER, _LOWER = {1, 2, 9}, {3, 4, 8}  # legend loc codes: upper right/left/center, lower left/right/center


@lru_cache(maxsize=1)
def _renderer() -> RendererAgg:
    return RendererAgg(1, 1, 72)  # at 72 dpi a pixel is a point


@lru_cache(maxsize=64)
def _font(size: float, weight: str) -> FontProperties:
    return FontProperties(size=size, weight=weight)


def _plain(math: str) -> str:
    """A math text's characters as plain text (``$\\mathdefault{2\\times10^{-1}}$`` -> ``2×10-1``): its exponents
    at full size, so a little wider than typeset (parsing the math would cost ~10 ms a label)."""
    text = math.replace("$", "").replace("\\mathdefault", "").replace("\\times", "×").replace("\\cdot", "·")
    return re.sub(r"[{}^_\\]", "", text)


@lru_cache(maxsize=8192)
def _line_pt(line: str, size: float, weight: str) -> tuple[float, float]:
    """Width and height [pt] of one line of text (the font's metrics, no drawing); math (a log axis'
    ``10^{-1}``) as its plain characters, a third of a line taller for the exponents."""
    if not line:
        return 0.0, _LINE_EM * size
    math = is_math_text(line)
    w, h, _ = _renderer().get_text_width_height_descent(_plain(line) if math else line, _font(size, weight), False)
    return w * _SLACK, max(_LINE_EM * size, 1.1 * h) * (1.3 if math else 1.0)


def text_size_pt(text: str, size: float, rotation: float = 0.0, weight: str = "normal") -> tuple[float, float]:
    """The axis-aligned box [pt] (width, height) of a text at ``size`` pt, rotated ``rotation`` degrees."""
    lines = [_line_pt(line, float(size), str(weight)) for line in str(text).split("\n")]
    w = max(v[0] for v in lines)
    h = sum(v[1] for v in lines)
    c, s = abs(np.cos(np.deg2rad(rotation))), abs(np.sin(np.deg2rad(rotation)))
    return float(w * c + h * s), float(w * s + h * c)


def _artist_pt(t) -> tuple[float, float]:
    if t is None or not t.get_visible() or not t.get_text().strip():
        return 0.0, 0.0
    return text_size_pt(t.get_text(), t.get_fontsize(), t.get_rotation(), str(t.get_fontweight()))


def _tick_labels(axis, which: str):
    """The strings the axis will show (its locator and formatter, within the view) and their Text's style."""
    ticker = axis.major if which == "major" else axis.minor
    if isinstance(ticker.formatter, NullFormatter):
        return [], None
    locs = np.asarray(ticker.locator(), dtype=float)
    ticks = axis.majorTicks if which == "major" else axis.minorTicks
    if locs.size == 0 or not ticks:
        return [], None
    labels = ticker.formatter.format_ticks(list(locs))
    lo, hi = sorted(axis.get_view_interval())
    tol = 1e-9 * max(abs(hi - lo), 1e-300)
    shown = [s for v, s in zip(locs, labels, strict=True) if lo - tol <= v <= hi + tol and s]
    return shown, ticks[0]


def _axis_room_pt(axis, horizontal: bool) -> tuple[float, float, float]:
    """(across the axis, side 1 [bottom/left]; side 2 [top/right]; the half-width spilling past the ends)."""
    room1 = room2 = spill = 0.0
    for which in ("major", "minor"):
        labels, tick = _tick_labels(axis, which)
        if tick is None:
            continue
        length = tick.get_tick_padding() + tick.get_pad()
        for label, side in ((tick.label1, 1), (tick.label2, 2)):
            if not label.get_visible() or not labels:
                continue
            sizes = [text_size_pt(s, label.get_fontsize(), label.get_rotation()) for s in labels]
            across = max(h if horizontal else w for w, h in sizes) + length
            along = max(w if horizontal else h for w, h in sizes)
            spill = max(spill, 0.5 * along)
            if side == 1:
                room1 = max(room1, across)
            else:
                room2 = max(room2, across)
    label = axis.label
    w, h = _artist_pt(label)
    if w:
        extra = axis.labelpad + (h if horizontal else w)
        if axis.get_label_position() in ("bottom", "left"):
            room1 += extra
        else:
            room2 += extra
    return room1, room2, spill


def legend_size_pt(legend) -> tuple[float, float]:
    """(width, height) [pt] of a legend's box: its texts in ``ncols`` columns, handles, pads (rcParams)."""
    texts = [t for t in legend.get_texts() if t.get_visible()]
    if not texts:
        return 0.0, 0.0
    em = texts[0].get_fontsize()
    ncols = max(1, int(getattr(legend, "_ncols", 1)))
    rows = int(np.ceil(len(texts) / ncols))
    sizes = [text_size_pt(t.get_text(), t.get_fontsize()) for t in texts]
    columns = [sizes[i * rows : (i + 1) * rows] for i in range(ncols)]
    handle = (legend.handlelength + legend.handletextpad) * em
    width = sum(handle + max(w for w, _ in col) for col in columns if col)
    width += (sum(1 for col in columns if col) - 1) * legend.columnspacing * em + 2 * legend.borderpad * em
    row_h = [max([col[r][1] for col in columns if r < len(col)] + [legend.handleheight * em]) for r in range(rows)]
    height = sum(row_h) + (rows - 1) * legend.labelspacing * em + 2 * legend.borderpad * em
    return width, height


def _legend_side(ax, legend) -> str:
    """'above', 'below' or 'inside' ``ax``: a legend anchored on or past its top or bottom edge, outwards."""
    box = legend.get_bbox_to_anchor().transformed(ax.transAxes.inverted())
    code = legend._loc if isinstance(legend._loc, int) else -1
    if box.y0 >= 0.999 and code in _LOWER:
        return "above"
    if box.y1 <= 0.001 and code in _UPPER:
        return "below"
    return "inside"


def _right_notes_pt(ax, width_pt: float) -> float:
    """Room right of ``ax`` for its texts placed past its right edge (in axes fraction, left-aligned)."""
    room = 0.0
    for t in ax.texts:
        coords = getattr(t, "anncoords", None)
        if isinstance(coords, Transform):
            xy, transform = t.xyann, coords
        elif t.get_transform() is ax.transAxes:
            xy, transform = t.get_position(), ax.transAxes
        else:
            continue
        x = ax.transAxes.inverted().transform(transform.transform(xy))[0]
        if x > 1.0 and t.get_visible():
            room = max(room, (x - 1.0) * width_pt + _artist_pt(t)[0])
    return room


def axes_room_pt(ax, width_pt: float, height_pt: float) -> dict[str, float]:
    """The decorations of a 2-D axes [pt] outside its box, per side: left, right, bottom, top (and 'below',
    the bottom without the legends under it)."""
    b, t, x_spill = _axis_room_pt(ax.xaxis, horizontal=True)
    left, right, y_spill = _axis_room_pt(ax.yaxis, horizontal=False)
    title = max(_artist_pt(x)[1] for x in (ax.title, ax._left_title, ax._right_title))
    top = max(t, t + title + (rcParams["axes.titlepad"] if title else 0.0), y_spill)
    offset = max(_artist_pt(ax.yaxis.offsetText)[1], 0.0)
    top += offset
    room = {"left": max(left, x_spill), "right": max(right, x_spill, _right_notes_pt(ax, width_pt)),
            "bottom": max(b, y_spill), "top": top}
    room["below"] = room["bottom"]
    legend = ax.get_legend()
    if legend is not None and legend.get_visible():
        side = _legend_side(ax, legend)
        w, h = legend_size_pt(legend)
        pad = legend.borderaxespad * legend.get_texts()[0].get_fontsize() if legend.get_texts() else 0.0
        if side == "above":
            room["top"] = max(room["top"], h + pad)
        elif side == "below":
            room["bottom"] = room["below"] + h + pad
        if side != "inside":  # a legend wider than the axes: past its ends, by where it is anchored
            past = max(w - width_pt, 0.0)
            code = legend._loc
            left, right = (0.5 * past, 0.5 * past) if code in (8, 9) else (past, 0.0) if code in (1, 4) else (0.0, past)
            room["left"], room["right"] = max(room["left"], left), max(room["right"], right)
    return room


def _figure_legend_pt(fig) -> float:
    total = 0.0
    for legend in fig.legends:
        texts = legend.get_texts()
        if texts:
            total = max(total, legend_size_pt(legend)[1] + 2 * legend.borderaxespad * texts[0].get_fontsize())
    return total


def fit_grid(fig, axes=None, reserve_pt=(0.0, 0.0, 0.0, 0.0), rounds: int = 3) -> None:
    """Set ``fig``'s subplot parameters so that its grid of axes (those of ``fig.subplots``) keeps every
    decoration inside the figure and off the neighbouring axes (module docstring).

    ``axes``: the grid's axes (default: every axes of the figure); ``reserve_pt``: extra room (left,
    right, bottom, top) [pt] the caller fills itself (a colour bar). Legends anchored below an axes are
    moved to just under its x labels.
    """
    axes = [ax for ax in (fig.axes if axes is None else axes) if ax.get_visible() and ax.get_subplotspec() is not None]
    if not axes:
        return
    grid = axes[0].get_subplotspec().get_gridspec()
    nrows, ncols = grid.get_geometry()
    W, H = (v * 72.0 for v in fig.get_size_inches())
    sup = fig._suptitle
    sup_h = _artist_pt(sup)[1]
    top_fig = sup_h + (PAD_PT if sup_h else 0.0)
    bottom_fig = _figure_legend_pt(fig)
    rl, rr, rb, rt = reserve_pt
    for _ in range(rounds):
        aw = W * (fig.subplotpars.right - fig.subplotpars.left) / ncols
        ah = H * (fig.subplotpars.top - fig.subplotpars.bottom) / nrows
        rooms = {}
        for ax in axes:
            spec = ax.get_subplotspec()
            rooms[ax] = (spec.rowspan, spec.colspan, axes_room_pt(ax, aw, ah))
        left = PAD_PT + rl + max(r["left"] for rs, cs, r in rooms.values() if cs.start == 0)
        right = PAD_PT + rr + max(r["right"] for rs, cs, r in rooms.values() if cs.stop == ncols)
        bottom = PAD_PT + rb + bottom_fig + max(r["bottom"] for rs, cs, r in rooms.values() if rs.stop == nrows)
        top = PAD_PT + rt + top_fig + max(r["top"] for rs, cs, r in rooms.values() if rs.start == 0)
        wgap = max([r["right"] for rs, cs, r in rooms.values() if cs.stop < ncols]
                   + [0.0]) + max([r["left"] for rs, cs, r in rooms.values() if cs.start > 0] + [0.0]) + PAD_PT
        hgap = max([r["bottom"] for rs, cs, r in rooms.values() if rs.stop < nrows]
                   + [0.0]) + max([r["top"] for rs, cs, r in rooms.values() if rs.start > 0] + [0.0]) + PAD_PT
        aw = max((W - left - right - (ncols - 1) * wgap) / ncols, 1.0)
        ah = max((H - top - bottom - (nrows - 1) * hgap) / nrows, 1.0)
        fig.subplots_adjust(left=left / W, right=1 - right / W, bottom=bottom / H, top=1 - top / H,
                            wspace=wgap / aw if ncols > 1 else 0.0, hspace=hgap / ah if nrows > 1 else 0.0)
    if sup is not None:
        sup.set_y(1.0 - (PAD_PT + rt) / H)
        sup.set_verticalalignment("top")
    for ax, (_, _, room) in rooms.items():
        legend = ax.get_legend()
        if legend is not None and legend.get_visible() and _legend_side(ax, legend) == "below":
            box = legend.get_bbox_to_anchor().transformed(ax.transAxes.inverted())
            legend.set_bbox_to_anchor((box.x0, -room["below"] / ah), transform=ax.transAxes)
