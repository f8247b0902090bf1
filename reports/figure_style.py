"""The house style of the report figures: colours, a pyplot-free Agg figure, axes styling, pose ticks.

No pyplot: each figure is built on its own ``Figure`` with an Agg canvas attached,
so no global figure state is created or leaked.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    "AFTER",
    "BEFORE",
    "HIGHLIGHT",
    "INK",
    "MUTED",
    "NOISE",
    "OUTLIER",
    "PAGE_WIDTH_PX",
    "PNG_DPI",
    "TEXT_PT",
    "TITLE_PT",
    "laid_out",
    "new_figure",
    "pose_ticks",
    "spread_positions",
    "style_axes",
    "text_box",
]

BEFORE = "#a3acb9"
AFTER = "#1f5f9e"
OUTLIER = "#d1495b"
HIGHLIGHT = "#e07a1f"
NOISE = "#2e7d32"
INK = "#222831"
MUTED = "#6b7280"

TEXT_PT = 9.0  # the smallest text of a figure: >= 9 pt when shown at the page's width
TITLE_PT = 10.5
PNG_DPI = 110  # html_page.figure_png's resolution
PAGE_WIDTH_PX = 1016  # html_page: body max-width 1080 px (border-box) less 2 x 32 px padding


def new_figure(width_in: float, height_in: float) -> Figure:
    """A figure without a layout engine: its figure function places the axes (:mod:`optcal.reports.figure_layout`)."""
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def laid_out(fig: Figure):
    """The canvas' renderer, where text boxes can be measured, the axes where a draw puts them (without drawing).

    What a full ``fig.canvas.draw()`` leaves for measuring (the axes shrunk to their aspect, the
    transforms, the text extents) at a fraction of its cost: nothing is rasterised. The figure's
    layout (:func:`optcal.reports.figure_layout.fit_grid`) comes first (figures have no layout engine).
    """
    renderer = cast(FigureCanvasAgg, fig.canvas).get_renderer()
    for ax in fig.axes:  # as each axes' draw does first (a 3-D box shrinks to its aspect here)
        locator = ax.get_axes_locator()
        ax.apply_aspect(None if locator is None else locator(ax, renderer))
    return renderer


def style_axes(ax) -> None:
    ax.spines["top"].set_visible(False)
    ax.spines["right"].set_visible(False)
    ax.tick_params(which="both", labelsize=TEXT_PT, colors=INK)
    ax.grid(True, color="#e5e7eb", linewidth=0.6)
    ax.set_axisbelow(True)


def pose_ticks(ax, labels, max_ticks: int = 40) -> None:
    """Pose labels under the bars: every ``step``-th so that at most ``max_ticks`` show, at ``TEXT_PT``."""
    n = len(labels)
    step = max(1, int(np.ceil(n / max_ticks)))
    ticks = np.arange(0, n, step)
    ax.set_xticks(ticks, [labels[i] for i in ticks], fontsize=TEXT_PT, rotation=90)
    ax.set_xlim(-0.8, n - 0.2)


def spread_positions(wanted, gap: float, lo: float = -np.inf, hi: float = np.inf) -> np.ndarray:
    """1-D positions as close to ``wanted`` as can be with neighbours at least ``gap`` apart.

    The least-squares placement of ordered points under a minimum gap (blocks of
    touching labels sit at the mean of their wishes), then shifted into ``[lo, hi]``
    when it fits. Used to push direct labels apart vertically (display pixels).
    """
    y = np.asarray(wanted, dtype=float).reshape(-1)
    order = np.argsort(y, kind="stable")
    blocks: list[list[float]] = []  # [start, count]
    for v in y[order]:
        blocks.append([float(v), 1])
        while len(blocks) > 1 and blocks[-2][0] + blocks[-2][1] * gap > blocks[-1][0]:
            (s1, c1), (s2, c2) = blocks[-2], blocks.pop()
            blocks[-1] = [(c1 * s1 + c2 * (s2 - c1 * gap)) / (c1 + c2), c1 + c2]
    placed = np.concatenate([s + gap * np.arange(c) for s, c in blocks]) if blocks else y[order]
    if placed.size:
        if placed[-1] > hi:
            placed -= placed[-1] - hi
        if placed[0] < lo:
            placed += lo - placed[0]
    out = np.empty_like(y)
    out[order] = placed
    return out


def text_box(text, renderer):
    """The window extent [px] of a drawn text, a 3-D axes' text (``Text3D``) at its projected place.

    An annotation's box is its text's alone (not the arrow's). ``Text3D`` keeps its data position and projects it only while drawing, so its
    plain ``get_window_extent`` is not where it shows.
    """
    from matplotlib.cbook import _setattr_cm
    from matplotlib.text import Text
    from mpl_toolkits.mplot3d import art3d, proj3d

    if not isinstance(text, art3d.Text3D):
        return Text.get_window_extent(text, renderer)  # an annotation's text, without its arrow
    x, y, z = text.get_position_3d()
    xs, ys, _ = proj3d.proj_transform(x, y, z, text.axes.get_proj())
    with _setattr_cm(text, _x=float(xs), _y=float(ys)):
        return Text.get_window_extent(text, renderer)
