"""Every figure of the reports (calibration, plan with its session figures, score, rehearsal): no text box
overlaps another in its axes or lies on another axes' area (a neighbouring panel, a colour bar), every
text and legend stays on the canvas, and every text is >= 9 pt when the figure is shown at the page's
width. Each figure is drawn once, as the page shows it."""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from optcal import forked_calls
from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import read_setup_file
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.scoring.dataset_score import score_dataset
from optcal.reports import (
    calibration_report,
    html_page,
    plan_report,
    score_report,
    session_report,
)
from optcal.reports.figure_style import PAGE_WIDTH_PX, PNG_DPI, text_box
from optcal.solvers.calibration import solve_calibration
from tests.fixture_cache import cached
from tests.helpers import leg_setup

ROOT = Path(__file__).resolve().parents[1]
MIN_PT = 9.0
SLACK_PX = 1.0  # boxes touching by a pixel (antialiasing) do not count as overlapping


def _captured(module, render, monkeypatch):
    """Render a report with ``module.figure_png``/``figure_html`` wrapped: -> [(name, Figure, shown width px)]."""
    figs, widths = {}, {}
    real_png, real_html = module.figure_png, module.figure_html

    def png(fig, *args, **kwargs):
        data = real_png(fig, *args, **kwargs)
        figs[data] = fig
        return data

    def fig_html(data, alt, caption, max_width_px=None):
        widths[data] = max_width_px
        return real_html(data, alt, caption, max_width_px)

    monkeypatch.setattr(module, "figure_png", png)
    monkeypatch.setattr(module, "figure_html", fig_html)
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 1)  # drawn here, where they are captured
    report = render()
    out = []
    for name, data in report.figures.items():
        assert data in figs, f"figure {name} was not drawn through figure_png"
        png_w, _ = html_page._png_size(data)
        shown = min(PAGE_WIDTH_PX, widths.get(data) or PAGE_WIDTH_PX, png_w)
        out.append((name, figs[data], shown / png_w))
    return out


def _texts(fig):
    """(group, Text) of every visible, non-empty text: one group per axes, one for the figure's own."""
    out = []
    for ax in fig.axes:
        group = id(ax)
        axes3 = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
        for axis in axes3:
            for tick in axis._update_ticks():
                out += [(group, t) for t in (tick.label1, tick.label2)]
            out.append((group, axis.label))
        out += [(group, t) for t in (ax.title, ax._left_title, ax._right_title)]
        out += [(group, t) for t in ax.texts]
        legend = ax.get_legend()
        if legend is not None:
            out += [(group, t) for t in (*legend.get_texts(), legend.get_title())]
    out += [("figure", t) for t in fig.texts]
    if fig._suptitle is not None:
        out.append(("figure", fig._suptitle))
    for legend in fig.legends:
        out += [("figure", t) for t in (*legend.get_texts(), legend.get_title())]
    seen, unique = set(), []
    for g, t in out:
        if id(t) not in seen and t.get_visible() and t.get_text().strip():
            seen.add(id(t))
            unique.append((g, t))
    return unique


def _legends(fig):
    """(group, Legend) of every visible legend: an axes' own (its group), the figure's."""
    out = [(id(ax), ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    out += [("figure", legend) for legend in fig.legends]
    return [(g, legend) for g, legend in out if legend.get_visible()]


def _overlap(a, b) -> bool:
    return min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK_PX and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK_PX


def _inside(b, canvas) -> bool:
    return (b.x0 >= canvas.x0 - SLACK_PX and b.y0 >= canvas.y0 - SLACK_PX
            and b.x1 <= canvas.x1 + SLACK_PX and b.y1 <= canvas.y1 + SLACK_PX)


def _problems(fig, scale: float) -> list[str]:
    texts = _texts(
        fig
    )  # refreshes the ticks: a 3-D axes places its tick labels only when drawn, so draw after
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [(g, t, text_box(t, renderer)) for g, t in texts]
    canvas = fig.bbox
    found = []
    for _, t, b in boxes:
        if t.get_fontsize() * scale < MIN_PT - 1e-9:
            found.append(f"{t.get_text()!r} is {t.get_fontsize() * scale:.1f} pt at the page's width")
        if not _inside(b, canvas):
            found.append(f"{t.get_text()!r} leaves the canvas ({b.extents.round()} in {canvas.extents})")
    areas = [(id(ax), ax.get_window_extent(renderer)) for ax in fig.axes if ax.get_visible() and ax.axison]
    for g, t, b in boxes:  # no text on another axes' area (a neighbour's panel, a colour bar)
        for other, area in areas:
            if other != g and _overlap(b, area):
                found.append(f"{t.get_text()!r} lies on another axes ({b.extents.round()} on {area.extents.round()})")
    for g, legend in _legends(fig):  # a legend's frame: on the canvas, off the other axes
        b = legend.get_window_extent(renderer)
        if not _inside(b, canvas):
            found.append(f"a legend leaves the canvas ({b.extents.round()} in {canvas.extents})")
        for other, area in areas:
            if other != g and _overlap(b, area):
                found.append(f"a legend lies on another axes ({b.extents.round()} on {area.extents.round()})")
    for (g1, t1, b1), (g2, t2, b2) in itertools.combinations(boxes, 2):
        if g1 != g2:
            continue
        if _overlap(b1, b2):
            found.append(f"{t1.get_text()!r} overlaps {t2.get_text()!r}")
    return found


# ---------------------------------------------------------------- small fixtures


@pytest.fixture(scope="module")
def calibration():
    setup = leg_setup()
    poses = read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True)
    T = poses.T_world_tool.copy()
    T[5, :3, 3] += 0.003  # one outlier: labelled in two figures
    return solve_calibration(setup, dataclasses.replace(poses, T_world_tool=T))


@pytest.fixture(scope="module")
def example_setup():
    return read_setup_file(ROOT / "examples" / "setup.toml")


def test_the_page_width_is_the_pages():
    css = html_page.render_page("t", [], "s")
    body = re.search(r"body \{[^}]*max-width: (\d+)px; padding: \d+px (\d+)px", css)
    assert body is not None and int(body[1]) - 2 * int(body[2]) == PAGE_WIDTH_PX
    assert html_page.figure_png.__defaults__ == (PNG_DPI,)


def test_calibration_report_figures_are_readable(calibration, monkeypatch):
    figs = _captured(
        calibration_report, lambda: calibration_report.render_calibration_report(calibration), monkeypatch
    )
    assert len(figs) == 6
    problems = [f"{name}: {p}" for name, fig, scale in figs for p in _problems(fig, scale)]
    assert problems == [], "\n".join(problems)


def test_plan_report_figures_are_readable(example_setup, monkeypatch, pytestconfig):
    # the plan drawn kept between runs (tests/fixture_cache.py); its figures drawn every run
    plan = cached(pytestconfig, "test_figure_layout.plan",
                  lambda: plan_session(example_setup, 12, pool_size=600, sweep=(10, 16)))
    figs = _captured(plan_report, lambda: plan_report.render_plan_report(plan), monkeypatch)
    assert {name for name, _, _ in figs} >= {"sweep_deg", "sweep_mm", "joint_coverage", "tool_positions_3d"}
    problems = [f"{name}: {p}" for name, fig, scale in figs for p in _problems(fig, scale)]
    assert problems == [], "\n".join(problems)


def _stub_session_plan(setup):
    """A plan with the session fields the session figures read: the example's 30-pose waypoints
    (``examples/through_iiwa/session.csv``) and 31 moves with margins and clearances."""
    from types import SimpleNamespace

    table = np.genfromtxt(ROOT / "examples" / "through_iiwa" / "session.csv", delimiter=",", names=True)
    limb, measurer = [f"q{i}" for i in range(1, 7)], [f"a{i}" for i in range(1, 8)]
    rng = np.random.default_rng(0)
    n_moves = 31
    order = [0, *rng.permutation(np.arange(1, 31)), 0]
    session = SimpleNamespace(
        t_s=table["t_s"],
        waypoint_q_rad=np.deg2rad(np.column_stack([table[n] for n in limb])),
        waypoint_q_measurer_rad=np.deg2rad(np.column_stack([table[n] for n in measurer])),
        limb_joint_names=limb,
        measurer_joint_names=measurer,
        waypoint_measure=np.nan_to_num(table["measure"]),
        move_time_s=rng.uniform(2.0, 9.0, n_moves),
        move_min_margin_rad=np.deg2rad(rng.uniform(5.0, 60.0, n_moves)),
        move_min_clearance_m=np.where(np.arange(n_moves) == 3, np.inf, rng.uniform(0.02, 0.3, n_moves)),
        move_from=order[:-1],
        move_to=order[1:],
    )
    return SimpleNamespace(session=session, setup=setup)


def test_plan_report_session_figures_are_readable(example_setup, monkeypatch):
    figs = {}
    real_png = session_report.figure_png

    def png(fig, *args, **kwargs):
        data = real_png(fig, *args, **kwargs)
        figs[data] = fig
        return data

    monkeypatch.setattr(session_report, "figure_png", png)
    calls = session_report.session_figure_calls(_stub_session_plan(example_setup))
    drawn = {name: figs[call()] for name, call in calls.items()}
    assert set(drawn) == {"session_timeline", "session_margins"}
    scale = PAGE_WIDTH_PX / max(PAGE_WIDTH_PX, drawn["session_timeline"].get_figwidth() * PNG_DPI)
    problems = [f"{name}: {p}" for name, fig in drawn.items() for p in _problems(fig, scale)]
    assert problems == [], "\n".join(problems)


def test_score_report_figures_are_readable(example_setup, monkeypatch):
    poses = read_poses(ROOT / "examples" / "measurements_plan.csv", example_setup.chain.joint_names)
    score = score_dataset(example_setup, poses, add=3, pool_size=600, monte_carlo_runs=5, seed=1)
    figs = _captured(
        score_report, lambda: score_report.render_score_report(score, setup=example_setup), monkeypatch
    )
    assert len(figs) >= 4
    problems = [f"{name}: {p}" for name, fig, scale in figs for p in _problems(fig, scale)]
    assert problems == [], "\n".join(problems)


def test_the_check_catches_overlap_small_text_and_clipping():
    from optcal.reports.figure_style import new_figure

    fig = new_figure(4.0, 3.0)
    ax = fig.add_subplot()
    ax.text(0.5, 0.5, "one label", fontsize=10)
    ax.text(0.5, 0.5, "another label", fontsize=10)
    ax.text(0.1, 0.1, "tiny", fontsize=6)
    ax.text(3.0, 0.5, "off the canvas", fontsize=10)
    lines = ax.plot([0, 1], label="a legend")
    other = fig.add_axes((0.75, 0.75, 0.2, 0.2))
    ax.legend(handles=lines, loc="upper left", bbox_to_anchor=(0.8, 0.9), bbox_transform=fig.transFigure)
    fig.legend(handles=lines, loc="upper right", bbox_to_anchor=(0.05, 0.5))
    other.set_title("a title on the first axes", fontsize=10, y=-1.0)
    found = _problems(fig, 1.0)
    assert any("'a title on the first axes' lies on another axes" in p for p in found)
    assert any(p.startswith("a legend leaves the canvas") for p in found)
    assert any(p.startswith("a legend lies on another axes") for p in found)
    assert any("overlaps" in p for p in found)
    assert any("'tiny' is 6.0 pt" in p for p in found)
    assert any("'off the canvas' leaves the canvas" in p for p in found)
    assert _problems(fig, 0.5)  # 10 pt shown at half size
    assert np.isfinite(PAGE_WIDTH_PX)


def test_rehearsal_report_figure_is_readable():
    """The rehearsal's time lines over a 5-minute session of stand-in values (contacts and both torques
    shown, so every legend is drawn): the fields the figure reads."""
    from types import SimpleNamespace

    from optcal.reports.rehearsal_report import rehearsal_timeline_figure

    t = np.linspace(0.0, 300.0, 3000)
    timeline = SimpleNamespace(
        t_s=t,
        deviation_rad=1e-3 * np.abs(np.sin(t / 7)),
        elbow_drift_rad=2e-3 * np.sin(t / 11),
        clearance_m=0.05 + 0.06 * np.sin(t / 13),  # below 0 in places: contacts
        limb_torque_fraction=0.5 + 0.3 * np.sin(t / 5),
        measurer_torque_fraction=0.4 + 0.2 * np.cos(t / 9),
    )
    result = SimpleNamespace(
        timeline=timeline,
        dwells=[SimpleNamespace(start_s=s, end_s=s + 5.0) for s in range(0, 300, 20)],
        moves=[SimpleNamespace(start_s=s + 5.0) for s in range(0, 300, 20)],
    )
    fig = rehearsal_timeline_figure(result)
    assert len(fig.axes) == 4 and fig.axes[2].get_legend() is not None
    scale = PAGE_WIDTH_PX / max(PAGE_WIDTH_PX, fig.get_figwidth() * PNG_DPI)
    problems = _problems(fig, scale)
    assert problems == [], "\n".join(problems)
