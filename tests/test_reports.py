"""Reports: every figure draws what it should, the HTML is self-contained, a real browser renders it."""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.container import BarContainer, ErrorbarContainer
from matplotlib.figure import Figure

from optcal.files.measurement_file import read_poses
from optcal.reports import calibration_figures, offset_figure, sweep_figure
from optcal.reports.html_report import (
    PNG_SIGNATURE,
    calibration_verdict,
    figure_png,
    next_steps,
    write_calibration_report,
    write_html,
)
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import Truth, simulate_measurements
from tests.helpers import (
    DEMO_SETUP,
    TABLE_II_RAD,
    _assert_images_decode,
    _images,
    _parse,
    _pixels,
    _probe,
    _run_chromium,
    _table_rows,
    leg_setup,
    random_poses,
    truth_away,
)

ROOT = Path(__file__).resolve().parents[1]
EVIL_LABEL = '<script>alert("x")</script>&'
N_REPORT_FIGURES = 6


# ---------------------------------------------------------------- results to report on


@pytest.fixture(scope="module")
def full_pose():
    """The README's example: 64 corner poses, full pose, two poses knocked 3 mm off (outliers)."""
    setup = leg_setup()
    poses = read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True)
    T = poses.T_world_tool.copy()
    T[5, :3, 3] += 0.003
    T[40, :3, 3] -= 0.003
    labels = list(poses.labels)
    labels[40] = EVIL_LABEL  # must come out escaped
    return solve_calibration(setup, dataclasses.replace(poses, T_world_tool=T, labels=tuple(labels)))


@pytest.fixture(scope="module")
def clean():
    setup = leg_setup()
    return solve_calibration(setup, read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True))


@pytest.fixture(scope="module")
def position_only():
    setup = leg_setup()
    poses = random_poses(setup, 40, seed=2)
    return solve_calibration(setup, simulate_measurements(setup, poses, truth_away(setup), seed=1, orientation=False))


@pytest.fixture(scope="module")
def with_datum():
    """Base and tool priors (a lab datum): all six offsets determined, q1/q6 by data + prior."""
    base = {**DEMO_SETUP["base"], "prior_std_xyz_mm": [0.05] * 3, "prior_std_rot_deg": [0.005] * 3}
    tool = {**DEMO_SETUP["tool"], "prior_std_xyz_mm": [0.1] * 3, "prior_std_rot_deg": [0.05] * 3}
    setup = leg_setup(base=base, tool=tool)
    truth = Truth(TABLE_II_RAD.copy(), setup.base.T_nominal, setup.tool.T_nominal)
    return solve_calibration(setup, simulate_measurements(setup, random_poses(setup, 50, seed=4), truth, seed=2))


@pytest.fixture(scope="module")
def full_report(full_pose, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_full")
    return write_calibration_report(full_pose, out)


@pytest.fixture(scope="module")
def position_report(position_only, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_position")
    return write_calibration_report(position_only, out)


def _no_pyplot_figures():
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


# ---------------------------------------------------------------- figures


def _check(fig, n_axes: int):
    assert isinstance(fig, Figure) and isinstance(fig.canvas, FigureCanvasAgg)
    assert len(fig.axes) == n_axes
    png = figure_png(fig)
    assert _pixels(png).std() > 0.01
    _no_pyplot_figures()
    return fig


@pytest.mark.parametrize("kind", ["full_pose", "position_only"])
def test_residual_histograms_before_after_and_the_noise_level(kind, request):
    result = request.getfixturevalue(kind)
    n = 2 if result.problem.use_orientation else 1
    fig = _check(calibration_figures.residual_histograms(result), n)
    for ax in fig.axes:
        # before, after: one stepfilled outline each, (bin edge, count) pairs along its top, back along 0
        outlines = [p for p in ax.patches if p.get_label().startswith(("before (rms", "after (rms"))]
        assert len(outlines) == 2
        for outline in outlines:
            xy = outline.get_xy()
            bins = (len(xy) - 1) // 4
            assert xy[1 : 2 * bins : 2, 1].sum() == result.problem.n_poses
            np.testing.assert_array_equal(xy[1 : 2 * bins : 2, 1], xy[2 : 2 * bins + 1 : 2, 1])
        assert [ln.get_label() for ln in ax.get_lines() if ln.get_label().startswith("noise model")]
        assert ax.get_xscale() == "log"
    assert "position" in fig.axes[0].get_xlabel() and "[mm]" in fig.axes[0].get_xlabel()
    if n == 2:
        assert "[deg]" in fig.axes[1].get_xlabel()


@pytest.mark.parametrize("kind", ["full_pose", "position_only", "with_datum"])
def test_offset_errorbars_mark_what_is_not_identifiable(kind, request):
    result = request.getfixturevalue(kind)
    reg = result.problem.parameters
    idx = reg.group_indices("offset")
    by = [result.identifiability.determined_by[i] for i in idx]
    fig = _check(offset_figure.offset_errorbars(result), len(idx))  # one panel per joint
    assert [ax.get_title() for ax in fig.axes] == list(result.problem.chain.joint_names)
    n_held = 0
    for ax, i, how in zip(fig.axes, idx, by, strict=True):
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        texts = [t.get_text() for t in ax.texts]
        hollow = [ln for ln in ax.get_lines() if ln.get_markerfacecolor() == "none"]
        if how == "convention":
            n_held += 1
            assert bars == [] and sum("not\nidentifiable" in t for t in texts) == 1
            assert sum(len(ln.get_xdata()) for ln in hollow) == 1
            continue
        value, std = result.x[i] * reg[i].to_display, result.std[i] * reg[i].to_display
        two, one = bars  # ±2σ then ±1σ, each a segment from value - kσ to value + kσ
        for k, c in ((2, two), (1, one)):
            (seg,) = c.lines[2][0].get_segments()
            np.testing.assert_allclose(seg[:, 1], [value - k * std, value + k * std], rtol=1e-12)
        lo, hi = ax.get_ylim()
        assert (
            lo < value - 2 * std and value + 2 * std < hi < lo + 20 * std
        )  # its own scale: the bar is visible
    assert n_held == by.count("convention")
    # a reference is drawn in its joint's panel
    fig = offset_figure.offset_errorbars(result, {"q3": 0.0}, "paper")
    (q3,) = [ax for ax in fig.axes if ax.get_title() == "q3"]
    assert [ln.get_ydata()[0] for ln in q3.get_lines() if ln.get_marker() == "D"] == [0.0]


@pytest.mark.parametrize("kind", ["full_pose", "position_only"])
def test_correlation_heatmap_names_the_estimated_parameters(kind, request):
    result = request.getfixturevalue(kind)
    names, R = result.correlation()
    fig = _check(calibration_figures.correlation_heatmap(result), 2)  # matrix + colour bar
    ax = fig.axes[0]
    (image,) = ax.get_images()
    np.testing.assert_allclose(image.get_array(), R, atol=0)
    assert image.get_clim() == (-1.0, 1.0)
    assert [t.get_text() for t in ax.get_yticklabels()] == list(names)
    assert [t.get_text() for t in ax.get_xticklabels()] == list(names)


@pytest.mark.parametrize("kind", ["full_pose", "position_only"])
def test_pose_residual_bars_highlight_the_outliers(kind, request):
    result = request.getfixturevalue(kind)
    n = 2 if result.problem.use_orientation else 1
    fig = _check(calibration_figures.pose_residual_bars(result), n)
    flagged = result.outliers.flagged
    for ax, values in zip(fig.axes, (result.after.position_mm, result.after.orientation_deg), strict=False):
        (bars,) = [c for c in ax.containers if isinstance(c, BarContainer)]
        np.testing.assert_allclose([p.get_height() for p in bars], values, rtol=1e-12)
        colours = np.array([p.get_facecolor() for p in bars])
        assert (colours[flagged] != colours[~flagged][0]).any(axis=1).all()
        labels = [t.get_text() for t in ax.texts]
        assert labels == [f"pose {result.problem.pose_labels[i]}" for i in np.flatnonzero(flagged)]
    if kind == "full_pose":
        assert flagged.sum() == 2 and f"pose {EVIL_LABEL}" in [t.get_text() for t in fig.axes[0].texts]


@pytest.mark.parametrize("kind", ["full_pose", "position_only"])
def test_joint_coverage_one_strip_per_joint_within_its_limits(kind, request):
    result = request.getfixturevalue(kind)
    chain = result.problem.chain
    fig = _check(calibration_figures.joint_coverage(result), chain.n_joints)
    for k, ax in enumerate(fig.axes):
        assert ax.get_ylabel() == chain.joint_names[k]
        (points,) = ax.collections
        np.testing.assert_allclose(points.get_offsets()[:, 0], np.rad2deg(result.problem.q_rad[:, k]))
        lo, hi = ax.get_xlim()
        assert lo < np.rad2deg(chain.lower_rad[k]) < np.rad2deg(chain.upper_rad[k]) < hi


@pytest.mark.parametrize("kind", ["full_pose", "position_only"])
def test_tool_positions_3d_in_the_iiwa_base_frame_coloured_by_residual(kind, request):
    result = request.getfixturevalue(kind)
    fig = _check(calibration_figures.tool_positions_3d(result), 2)  # 3-D axes + colour bar
    ax = fig.axes[0]
    assert ax.name == "3d"
    points = ax.collections[0]
    np.testing.assert_allclose(points.get_array(), result.after.position_mm)
    n_flagged = int(result.outliers.flagged.sum())
    assert [len(c.get_offsets()) for c in ax.collections[1:]] == ([n_flagged] if n_flagged else [])


def test_sweep_plot_one_log_line_per_parameter():
    stds = {"offset.q2": [0.02, 0.01, 0.005], "offset.q5": [0.05, np.nan, 0.01], "base.x": [1.0, 0.5, 0.3]}
    fig = _check(sweep_figure.sweep_plot([10, 20, 40], stds, ylabel="predicted 1σ [deg]"), 2)
    offsets, frames = fig.axes  # offsets and frame parameters apart
    assert offsets.get_yscale() == "log" and frames.get_yscale() == "log"
    lines = offsets.get_lines()
    assert [ln.get_label() for ln in lines] == ["offset.q2", "offset.q5"]
    assert [ln.get_label() for ln in frames.get_lines()] == ["base.x"]
    np.testing.assert_array_equal(lines[1].get_xdata(), [10, 40])  # the NaN is left out
    # each line named at its end, in its colour
    names = {t.get_text(): t for t in offsets.texts}
    assert set(names) == {"offset.q2", "offset.q5"}
    assert names["offset.q5"].xy == (40.0, 0.01)
    with pytest.raises(ValueError, match=r"predicted_std entry 'base.x' has 2 values.*`sizes` has 3"):
        sweep_figure.sweep_plot([10, 20, 40], {"base.x": [1.0, 0.5]})


# ---------------------------------------------------------------- HTML


@pytest.mark.parametrize("report", ["full_report", "position_report"])
def test_report_is_one_self_contained_file(report, request):
    path = request.getfixturevalue(report)
    text = path.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    for m in re.finditer(r"""\b(?:src|href|srcset|poster|data)\s*=\s*["']?([^"'\s>]*)""", text, re.I):
        assert m.group(1).startswith(("data:image/png;base64,", "#")), (
            f"external reference: {m.group(0)[:80]}"
        )
    assert "url(" not in text and "@import" not in text
    tags = {tag for tag, _ in _parse(text).tags}
    assert not tags & {"script", "link", "iframe", "object", "embed"}
    assert not list(path.parent.glob(".*.tmp"))  # atomic writes leave nothing behind


@pytest.mark.parametrize("report", ["full_report", "position_report"])
def test_every_image_is_a_valid_non_blank_png_and_saved_beside_the_report(report, request):
    path = request.getfixturevalue(report)
    images = _images(path.read_text(encoding="utf-8"))
    assert len(images) == N_REPORT_FIGURES
    saved = sorted((path.parent / "figures").glob("*.png"))
    assert len(saved) == N_REPORT_FIGURES
    assert {p.read_bytes() for p in saved} == {png for png, _ in images}
    _assert_images_decode(images)


def test_report_tables_verdict_and_escaping(full_pose, full_report):
    text = full_report.read_text(encoding="utf-8")
    page = _parse(text)
    plain = " ".join(page.text)
    # every pose label is text, never markup
    assert EVIL_LABEL not in text and "script" not in {tag for tag, _ in page.tags}
    assert EVIL_LABEL in plain
    # Table II: determined offsets with their stds, held ones as "—" with the reason
    rows = {r[0]: r for r in _table_rows(text)}
    reg = full_pose.problem.parameters
    for joint in ("q2", "q3", "q4", "q5"):
        i = reg.index(f"offset.{joint}")
        value, std = np.rad2deg(full_pose.x[i]), np.rad2deg(full_pose.std[i])
        np.testing.assert_allclose(float(rows[joint][1]), value, atol=0.05 * std)  # std to 2 digits
        np.testing.assert_allclose(float(rows[joint][2]), std, rtol=0.05)
    assert rows["q1"][1:3] == rows["q6"][1:3] == ["—", "—"]
    assert "not identifiable: held at 0 by convention (base rotation about its own z (the q1 axis))" in plain
    # Table I: the calibrated frames as xyz [m], rpy [rad]
    assert "T_world_base" in plain and "T_ankle_tool" in plain and "pitch [deg]" in plain
    assert "x [mm]" in plain
    # the verdict names the outliers and what to do
    assert "2 outlier pose(s) of 64" in plain and "Rerun with loss='huber'." in plain
    assert "offset.q1 ≡ base rotation about its own z (the q1 axis)" in plain
    assert "Solver converged" in plain


def test_write_html_escapes_headings_and_writes_atomically(tmp_path):
    png = figure_png(sweep_figure.sweep_plot([1, 2], {"a": [1.0, 0.5]}))
    path = write_html(tmp_path / "sub" / "plan.html", "Plan <1>", [("Sweep & size", "<p>fragment</p>")])
    text = path.read_text(encoding="utf-8")
    assert path.name == "plan.html" and "<title>Plan &lt;1&gt;</title>" in text
    assert "Sweep &amp; size" in text and "<p>fragment</p>" in text
    assert png.startswith(PNG_SIGNATURE) and _pixels(png).std() > 0
    assert not list(path.parent.glob(".*.tmp"))


# ---------------------------------------------------------------- verdict rules


def _levels(result) -> dict[str, str]:
    worst = {}
    order = ("ok", "info", "warn", "fail")
    for f in calibration_verdict(result):
        worst[f.topic] = max(worst.get(f.topic, "ok"), f.level, key=order.index)
    return worst


def test_verdict_of_a_clean_calibration(clean):
    levels = _levels(clean)
    assert levels == {"solver": "ok", "precision": "ok", "datum": "warn", "noise": "ok", "outliers": "ok"}
    steps = next_steps(calibration_verdict(clean))
    assert steps[0].startswith("give a datum for offset.q1: a prior on the base")
    assert steps[1].startswith("give a datum for offset.q6: a prior on the tool")


def test_verdict_outliers_first_then_noise(full_pose):
    steps = next_steps(calibration_verdict(full_pose))
    assert steps[0] == "rerun with loss='huber'"
    assert steps[1] in (
        f"check or re-measure poses 6, {EVIL_LABEL}",
        f"check or re-measure poses {EVIL_LABEL}, 6",
    )
    assert _levels(full_pose)["noise"] == "warn"  # the outliers push chi2/dof above 2


def test_verdict_weak_and_correlated_position_only(position_only):
    findings = calibration_verdict(position_only)
    (weak, corr) = [f for f in findings if f.topic == "precision"]
    assert weak.level == corr.level == "warn"
    assert "offset.q5" in weak.message and "offset.q5 / tool.x" in corr.message
    assert any("add poses" in a and "q5" in a for a in weak.actions)
    (datum,) = [f for f in findings if f.topic == "datum"]
    assert "if tool.rx, tool.ry, tool.rz matter: position-only data cannot see them" in datum.actions[-1]


def test_verdict_with_a_datum_has_nothing_held(with_datum):
    by = with_datum.identifiability.determined_by
    assert by[0] == "prior" and "convention" not in by[:6]
    levels = _levels(with_datum)
    assert "datum" not in levels and levels["precision"] == "info"
    # q6 rests on the tool prior: more poses cannot help, a tighter prior can
    (limited,) = [f for f in calibration_verdict(with_datum) if f.topic == "precision" and f.level == "info"]
    assert "offset.q6 / tool.rx" in limited.message and "more poses will not help" in limited.message
    assert limited.actions == ("tighten the base and tool priors if these need to be more precise",)
    assert not any("add poses" in a for a in next_steps(calibration_verdict(with_datum)))


def test_verdict_of_the_two_step_baseline_points_to_lm(clean):
    setup = leg_setup()
    poses = read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True)
    two_step = solve_calibration(setup, poses, method="two-step")
    findings = {f.topic: f for f in calibration_verdict(two_step) if f.level == "warn"}
    # unweighted, positions only for the offsets: residuals above the noise by construction
    assert findings["noise"].actions == ("compare with method='lm' (the weighted optimum)",)
    assert "model more geometry" not in " ".join(next_steps(calibration_verdict(two_step)))
    assert "offset.q5" in findings["precision"].message  # the README's 19x less precise q5


def test_verdict_rules_on_the_noise_floor_and_the_solver(clean):
    far = calibration_verdict(dataclasses.replace(clean, chi2_per_dof=25.0))
    assert any("model more geometry" in a for a in next_steps(far))
    high = calibration_verdict(dataclasses.replace(clean, chi2_per_dof=3.0))
    assert "rerun with std_from='residuals' for honest stds (if chi²/dof stays above 2)" in next_steps(high)
    assert _levels(dataclasses.replace(clean, chi2_per_dof=0.2))["noise"] == "info"
    failed = dataclasses.replace(clean, solver=dataclasses.replace(clean.solver, converged=False))
    assert _levels(failed)["solver"] == "fail"
    assert next_steps(calibration_verdict(failed))[0].startswith("check the measurements")


# ---------------------------------------------------------------- a real browser

# Appended to a copy of the report (the report itself has no script): after "load", log each
# image's decoded size and every resource the page fetched (data URIs are not fetched).


def test_browser_check_catches_a_broken_page(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text(
        '<!DOCTYPE html><html><body><img src="missing.png"><img src="https://example.com/x.png">'
        '<script>throw new Error("boom")</script></body></html>',
        encoding="utf-8",
    )
    record, errors, _ = _probe(tmp_path, bad)
    assert [w for _, w, _ in record["images"]] == [0, 0]  # neither image decoded
    assert record["resources"] == ["https://example.com/x.png"]
    assert any("Uncaught Error: boom" in ln for ln in errors)


def test_chromium_renders_the_report(tmp_path, full_report):
    shot = tmp_path / "shot.png"
    _run_chromium(tmp_path, f"--screenshot={shot}", "--window-size=1200,2000", full_report.as_uri())
    pixels = _pixels(shot.read_bytes())[..., :3]
    assert pixels.shape[:2] == (2000, 1200)
    assert pixels.std() > 0.08, f"screenshot looks blank (pixel std {pixels.std():.3f})"
    background = np.median(pixels.reshape(-1, 3), axis=0)
    assert np.mean(np.abs(pixels - background).max(axis=2) > 0.1) > 0.05  # content, not a bare page

    record, errors, dom = _probe(tmp_path, full_report)
    assert errors == [], "console output from the report:\n" + "\n".join(errors)
    assert record["resources"] == [], f"the report fetched {record['resources']}"
    expected = [(int(a["width"]), int(a["height"])) for _, a in _images(full_report.read_text("utf-8"))]
    assert [(w, h) for complete, w, h in record["images"] if complete] == expected  # all decoded
    assert len(_images(dom)) == N_REPORT_FIGURES  # the DOM carries every image
