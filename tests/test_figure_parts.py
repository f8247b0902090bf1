"""The parts of the report figures: labels pushed apart, the tallest bars, the limb's stick figure,
margins on the coverage strips, Table I near pitch ±90°, the layout measured without drawing, the
figures drawn apart from their sections."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from matplotlib.container import BarContainer

from optcal.files.measurement_file import read_poses
from optcal.reports import calibration_figures, pose_figures, positions_figure
from optcal.reports.calibration_report import (
    calibration_figure_calls,
    calibration_sections,
    render_calibration_report,
)
from optcal.reports.figure_style import HIGHLIGHT, laid_out, new_figure, spread_positions, text_box
from optcal.reports.html_page import PNG_SIGNATURE, png_data_uri
from optcal.solvers.calibration import solve_calibration
from tests.helpers import _table_rows, leg_setup

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def result():
    setup = leg_setup()
    return solve_calibration(setup, read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True))


def test_spread_positions_keep_the_gap_and_move_least():
    np.testing.assert_allclose(spread_positions([0.0, 10.0, 30.0], 5.0), [0.0, 10.0, 30.0])  # already apart
    # two wishes 2 apart with a gap of 10: each moves 4, about their mean
    np.testing.assert_allclose(spread_positions([12.0, 10.0], 10.0), [16.0, 6.0])
    # three at one place: spread symmetrically about it, order kept (stable)
    np.testing.assert_allclose(spread_positions([5.0, 5.0, 5.0], 2.0), [3.0, 5.0, 7.0])
    # pushed into [lo, hi]
    np.testing.assert_allclose(spread_positions([0.0, 0.0], 4.0, lo=0.0), [0.0, 4.0])
    rng = np.random.default_rng(0)
    y = rng.uniform(0, 20, 12)
    out = spread_positions(y, 3.0)
    assert np.all(np.diff(np.sort(out)) >= 3.0 - 1e-9)
    np.testing.assert_array_equal(np.argsort(out, kind="stable"), np.argsort(y, kind="stable"))


def test_pose_bars_top_highlights_the_tallest_bars_of_each_panel():
    drop = [0.5, np.inf, 0.2, 0.9, 0.1]
    pct = [1.0, 2.0, 30.0, 3.0, 20.0]
    fig = pose_figures.pose_bars(list("abcde"), {"drop": drop, "pct": pct}, top=2)
    for ax, want in zip(fig.axes, ([1, 3], [2, 4]), strict=True):
        (bars,) = [c for c in ax.containers if isinstance(c, BarContainer)]
        marked = [
            i
            for i, b in enumerate(bars)
            if np.allclose(b.get_facecolor()[:3], _rgb(HIGHLIGHT))
            or np.allclose(b.get_edgecolor()[:3], _rgb(HIGHLIGHT))
        ]
        assert marked == want


def _rgb(hex_colour: str):
    return [int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)]


def test_limb_sticks_run_from_the_base_through_the_joints_to_the_model_tool(result):
    picks = [0, 7]
    sticks = calibration_figures.limb_sticks_mm(result, picks)
    T_wb, _ = result.frames()
    tool = result.problem.predict(result.x)[picks, :3, 3]
    n = result.problem.chain.n_joints
    for stick, p in zip(sticks, tool, strict=True):
        assert stick.shape == (n + 2, 3)
        np.testing.assert_allclose(stick[0], 1000.0 * T_wb[:3, 3], atol=1e-9)
        np.testing.assert_allclose(stick[-1], 1000.0 * p, atol=1e-9)
    # the model tool is where the tool was measured, to the residual
    measured = 1000.0 * result.problem.T_world_tool_measured[picks, :3, 3]
    np.testing.assert_allclose(
        np.linalg.norm(np.array([s[-1] for s in sticks]) - measured, axis=1),
        result.after.position_mm[picks],
        rtol=1e-6,
    )
    fig = calibration_figures.tool_positions_3d(result, stick_poses=picks)
    ax = fig.axes[0]
    drawn = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == n + 2]
    assert len(drawn) == 2
    numbers = [t.get_text().strip() for t in ax.texts if t.get_visible()]
    assert 0 < len(numbers) <= 8 + 1 and set(numbers) <= {*map(str, result.problem.pose_labels), "iiwa base"}
    assert calibration_figures.tool_positions_3d(result, stick_poses=()).axes[0].get_legend() is None


def test_joint_strips_draw_the_planning_margin_without_jitter():
    q = np.array([[0.0], [5.0], [5.0]])
    fig = pose_figures.joint_strips(q, [-10], [10], ["a"], margin_deg=2.0)
    ax = fig.axes[0]
    np.testing.assert_array_equal(ax.collections[0].get_offsets()[:, 1], 0.0)  # one row: no jitter
    dotted = sorted(ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == ":")
    assert dotted == [-8.0, 8.0]
    assert "planning margin" in ax.get_xlabel()


def test_table_one_in_mm_and_deg_with_the_matrix_near_pitch_90(result):
    page = render_calibration_report(result).html
    tables = [_table_rows(chunk.split("</table>")[0]) for chunk in page.split("<table")[1:]]
    (frames,) = [t for t in tables if t[0][:2] == ["frame", "x [mm]"]]
    T_wb, _ = result.frames()
    base = next(r for r in frames[1:] if r[0].startswith("base"))
    np.testing.assert_allclose([float(v) for v in base[1:4]], 1000.0 * T_wb[:3, 3], atol=1e-4)
    matrices = [t for t in tables if t[0] == ["", "x", "y", "z"]]
    assert matrices, "the base's pitch is -90°: its rotation matrix must be shown"
    np.testing.assert_allclose([[float(v) for v in r[1:]] for r in matrices[0][1:]], T_wb[:3, :3], atol=1e-6)
    assert any(t[0][:2] == ["frame", "ρx [mm]"] for t in tables)  # the corrections table stays


def test_both_robots_meet_at_the_planned_tool_point():
    from optcal.files.setup_file import read_setup_file
    from optcal.planners.plan.session_plan import plan_session
    from optcal.reports.robot_sticks import session_sticks_mm

    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    plan = plan_session(setup, 6, pool_size=300)
    sticks = session_sticks_mm(setup, plan.q_rad, plan.q_measurer_rad, [0, 3])
    limb, measurer = sticks.values()
    assert list(sticks) == ["limb at pose 1, 4", "measurer at pose 1, 4"]
    for i, a, b in zip([0, 3], limb, measurer, strict=True):
        np.testing.assert_allclose(a[0], 1000.0 * setup.base.T_nominal[:3, 3], atol=1e-9)  # the limb's base
        np.testing.assert_allclose(b[0], 0.0, atol=1e-12)  # the measurer's base: the world's origin
        np.testing.assert_allclose(a[-1], 1000.0 * plan.T_world_tool[i, :3, 3], atol=1e-6)
        np.testing.assert_allclose(b[-1], a[-1], atol=1e-6)  # the TCP holds the limb's tool
    fig = positions_figure.positions_3d(
        1000.0 * plan.T_world_tool[:, :3, 3], labels=[str(i + 1) for i in range(6)], sticks=sticks
    )
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == list(sticks)
    assert session_sticks_mm(setup, plan.q_rad, None, [0]).keys() == {"limb at pose 1"}


def test_the_calibration_report_draws_a_given_offset_reference(result):
    plain = calibration_figure_calls(result)
    with_ref = calibration_figure_calls(result, {"q2": -0.2}, "paper")
    assert list(with_ref) == list(plain)
    assert with_ref["offset_errorbars"]() != plain["offset_errorbars"]()
    # the other figures are drawn by the same calls on the same result: the reference reaches none of them
    others = [name for name in plain if name != "offset_errorbars"]
    assert [(with_ref[n].func, with_ref[n].args) for n in others] == [(plain[n].func, plain[n].args) for n in others]


def _fake_png(width: int, height: int) -> bytes:
    """The bytes a figure's HTML reads: the PNG signature and an IHDR chunk with the size."""
    return PNG_SIGNATURE + b"\x00\x00\x00\rIHDR" + struct.pack(">II", width, height) + b"\x08\x06\x00\x00\x00"


def test_the_calibration_sections_embed_the_figures_drawn_elsewhere(result):
    # what the demo does: every figure drawn with its other figures, the sections built from their PNGs
    pngs = {name: _fake_png(100 + i, 50) for i, name in enumerate(calibration_figure_calls(result))}
    sections, figures, _ = calibration_sections(result, pngs=pngs)
    assert figures == pngs
    page = "".join(body for _, body in sections)
    for name, png in pngs.items():
        assert page.count(png_data_uri(png)) == 1, name
        assert f'width="{100 + list(pngs).index(name)}" height="50"' in page


def test_laid_out_leaves_the_text_boxes_a_full_draw_leaves():
    def figure():
        fig = new_figure(6.0, 5.0)
        ax = fig.add_subplot(projection="3d")
        ax.plot([0, 1000], [0, 200], [0, 500])
        ax.set_box_aspect((1000, 200, 500), zoom=0.86)  # the box shrinks to its aspect when laid out
        ax.set_title("title")
        labels = [ax.text(x, 0, x / 2, f" {x}") for x in (0, 300, 700)]
        flat = fig.add_axes((0.05, 0.05, 0.2, 0.2))
        labels.append(flat.text(0.5, 0.5, "2-D"))
        return fig, labels

    drawn, drawn_labels = figure()
    drawn.canvas.draw()
    boxes = [text_box(t, drawn.canvas.get_renderer()).bounds for t in drawn_labels]
    fig, labels = figure()
    renderer = laid_out(fig)
    np.testing.assert_allclose([text_box(t, renderer).bounds for t in labels], boxes, rtol=0, atol=1e-9)
