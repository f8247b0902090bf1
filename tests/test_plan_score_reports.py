"""Plan and score reports: self-contained, the numbers they print are the plan's and the score's, a browser renders them."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.container import BarContainer

from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import read_setup_file
from optcal.planners.plan.plan_result import SizeSweep
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.scoring.dataset_score import score_dataset
from optcal.reports import pose_figures, positions_figure, sweep_figure
from optcal.reports.html_page import png_data_uri, render_page
from optcal.reports.html_report import (
    RenderedReport,
    calibration_verdict,
    figure_png,
    plan_verdict,
    render_plan_report,
    render_score_report,
    score_verdict,
)
from optcal.reports.plan_report import plan_figure_calls, plan_sections
from optcal.reports.plan_verdict_rules import SIZE_GAIN, plan_size_advice
from optcal.reports.score_report import score_figure_calls, score_sections
from optcal.results.noise_check import noise_check
from optcal.results.outliers import FlaggedPose
from tests.fixture_cache import cached
from tests.helpers import (
    EXAMPLE,
    _assert_images_decode,
    _images,
    _parse,
    _pixels,
    _probe,
    _run_chromium,
    _table_rows,
)

ROOT = Path(__file__).resolve().parents[1]
EVIL = '<script>alert("x")</script>&'
POOL = 1000  # small pools keep the module fast (the conic bound up to 2000 candidates)


# ---------------------------------------------------------------- a plan and two scores


@pytest.fixture(scope="module")
def setup():
    return read_setup_file(ROOT / "examples" / "setup.toml")


@pytest.fixture(scope="module")
def plan(setup, pytestconfig):
    # the three values kept between runs: tests/fixture_cache.py (the reports are drawn every run)
    return cached(pytestconfig, "test_plan_score_reports.plan",
                  lambda: plan_session(setup, 20, pool_size=POOL, sweep=(15, 30)))


@pytest.fixture(scope="module")
def measured(setup, pytestconfig):
    """The example measurements of an optimised plan: calibrated, 5 poses to add, a Monte Carlo, compared
    with an optimised plan of the same size."""
    poses = read_poses(ROOT / "examples" / "measurements_plan.csv", setup.chain.joint_names)
    return cached(pytestconfig, "test_plan_score_reports.measured",
                  lambda: score_dataset(setup, poses, add=5, pool_size=POOL, monte_carlo_runs=20, seed=1,
                                        compare_plan=True))


@pytest.fixture(scope="module")
def pose_list(setup, pytestconfig):
    poses = read_poses(ROOT / "examples" / "plan.csv", setup.chain.joint_names)
    poses = dataclasses.replace(poses, source=EVIL)  # must come out escaped
    return poses, cached(pytestconfig, "test_plan_score_reports.pose_list",
                         lambda: score_dataset(setup, poses, pool_size=POOL))


def _written(report: RenderedReport, tmp_path_factory, name: str) -> Path:
    assert isinstance(report, RenderedReport)
    return report.write(tmp_path_factory.mktemp(name))


@pytest.fixture(scope="module")
def plan_report(plan, tmp_path_factory):
    return _written(render_plan_report(plan), tmp_path_factory, "plan_report")


@pytest.fixture(scope="module")
def measured_report(measured, setup, tmp_path_factory):
    return _written(render_score_report(measured, setup=setup), tmp_path_factory, "score_report")


@pytest.fixture(scope="module")
def pose_list_report(pose_list, setup, tmp_path_factory):
    poses, score = pose_list
    return _written(render_score_report(score, setup=setup, poses=poses), tmp_path_factory, "list_report")


REPORTS = {"plan_report": 4, "measured_report": 6, "pose_list_report": 2}  # report -> its figures


def _plain(text: str) -> str:
    return " ".join(" ".join(_parse(text).text).split())


def _cards(text: str) -> dict[str, str]:
    found = re.findall(r'<div class="k">(.*?)</div><div class="v">(.*?)</div>', text)
    return {_plain(k): _plain(v) for k, v in found}


def _headings(text: str) -> list[str]:
    return [_plain(h) for h in re.findall(r"<h2[^>]*>(.*?)</h2>", text)]


def _pct(cell: str) -> float:
    assert cell.endswith(" %"), cell
    return float(cell[:-2]) / 100


# ---------------------------------------------------------------- self-contained, valid images


@pytest.mark.parametrize("report", list(REPORTS))
def test_report_is_one_self_contained_file(report, request):
    path = request.getfixturevalue(report)
    text = path.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    for m in re.finditer(r"""\b(?:src|href|srcset|poster|data)\s*=\s*["']?([^"'\s>]*)""", text, re.I):
        assert m.group(1).startswith(("data:image/png;base64,", "#")), (
            f"external reference: {m.group(0)[:80]}"
        )
    assert "url(" not in text and "@import" not in text
    assert not {tag for tag, _ in _parse(text).tags} & {"script", "link", "iframe", "object", "embed"}
    assert not list(path.parent.glob(".*.tmp"))


@pytest.mark.parametrize("report", list(REPORTS))
def test_every_image_is_a_non_blank_png_saved_beside_the_report(report, request):
    path = request.getfixturevalue(report)
    images = _images(path.read_text(encoding="utf-8"))
    assert len(images) == REPORTS[report]
    saved = sorted((path.parent / "figures").glob("*.png"))
    assert {p.read_bytes() for p in saved} == {png for png, _ in images} and len(saved) == len(images)
    _assert_images_decode(images)


@pytest.mark.parametrize(
    ("report", "calls"),
    [
        ("plan_report", lambda plan, measured, setup: plan_figure_calls(plan)),
        ("measured_report", lambda plan, measured, setup: score_figure_calls(measured, setup=setup)),
    ],
)
def test_each_figure_is_its_own_call_and_the_sections_embed_what_it_drew(report, calls, plan, measured, setup, request):
    # the names of the calls are the report's figures: what the demo draws with its other figures
    path = request.getfixturevalue(report)
    saved = {p.stem: p.read_bytes() for p in (path.parent / "figures").glob("*.png")}
    named = calls(plan, measured, setup)
    assert set(named) == set(saved)
    # sections built from PNGs drawn elsewhere embed exactly those (the same page as when drawn here)
    if report == "plan_report":
        sections, figures, _ = plan_sections(plan, pngs=saved)
    else:
        sections, figures, _ = score_sections(measured, setup=setup, pngs=saved)
    assert figures == saved
    page = "".join(body for _, body in sections)
    assert all(page.count(png_data_uri(png)) == 1 for png in saved.values())
    assert render_page("t", sections, "s").count("<img") == len(saved)


# ---------------------------------------------------------------- the plan report


def test_plan_report_prints_the_plans_numbers(plan, plan_report):
    text = plan_report.read_text(encoding="utf-8")
    plain = _plain(text)
    assert _headings(text) == [
        "Predicted precision",
        "Plan size",
        "Coverage",
        "Pose list",
        "Candidate pool and certificate",
    ]
    # the verdict: D-efficiency to the shown precision, the bound's kind, the pool and why candidates failed
    cards = _cards(text)
    np.testing.assert_allclose(
        _pct(cards["D-efficiency vs certified bound"]), plan.plan.d_efficiency, atol=5e-4
    )
    assert (
        f"D-efficiency {100 * plan.plan.d_efficiency:.1f} % of the certified bound ({plan.bound.kind}"
        in plain
    )
    pool = plan.pool
    assert f"{pool.feasible} of {pool.size} candidates ({100 * pool.feasible_fraction:.1f} %)" in plain
    for reason, n in pool.failed.items():
        assert f"{reason} ({n})" in plain
    assert "offset.q1 ≡ base rotation about its own z (the q1 axis)" in plain
    advice = plan_size_advice(plan.sweep, 20)
    assert (
        f"beyond {advice.n_poses} poses, each added pose improves every predicted std by less than 5 %"
        in plain
    )
    # the precision table: the plan and both baselines, to two significant digits
    designs = [plan.plan, *plan.baselines]
    rows = {r[0]: r for r in _table_rows(text)}
    assert [d.name for d in designs] == ["optimised", "random", "paper recipe"]
    for d in designs:
        np.testing.assert_allclose(_pct(rows[d.name][2]), d.d_efficiency, atol=5e-4)
        for name, std in d.predicted_std.items():
            cell = rows[name][2 + designs.index(d)]
            np.testing.assert_allclose(float(cell), std, rtol=0.05, err_msg=f"{d.name} {name}")
    # the pose list: limb and measurer joints in deg, in measuring order
    q, qm = np.rad2deg(plan.q_rad), np.rad2deg(plan.q_measurer_rad)
    for i in range(q.shape[0]):
        row = rows[str(i + 1)]
        np.testing.assert_allclose([float(v) for v in row[1:7]], q[i], atol=0.005)
        np.testing.assert_allclose([float(v) for v in row[7:]], qm[i], atol=0.05)


def test_plan_report_without_a_sweep(plan):
    report = render_plan_report(dataclasses.replace(plan, sweep=None))
    assert "Plan size" not in _headings(report.html)
    assert sorted(report.figures) == ["joint_coverage", "tool_positions_3d"]
    assert "No sweep: rerun with --sweep MIN:MAX" in _plain(report.html)


def test_plan_verdict_rules(plan):
    levels = {f.topic: f.level for f in plan_verdict(plan)}
    assert levels["efficiency"] == "ok" and levels["feasibility"] == "ok" and levels["datum"] == "info"
    weak = dataclasses.replace(plan, plan=dataclasses.replace(plan.plan, d_efficiency=0.7))
    (eff,) = [f for f in plan_verdict(weak) if f.topic == "efficiency"]
    assert eff.level == "warn" and "larger pool_size" in eff.actions[0]
    cramped = dataclasses.replace(
        plan,
        pool=dataclasses.replace(plan.pool, feasible=round(0.05 * plan.pool.size), clearance_checked=False),
    )
    (feas,) = [f for f in plan_verdict(cramped) if f.topic == "feasibility"]
    assert feas.level == "warn" and "NOT checked" in feas.message and len(feas.actions) == 2
    singular = dataclasses.replace(
        plan, plan=dataclasses.replace(plan.plan, d_efficiency=None, log_det=float("-inf"))
    )
    assert "Do not measure" in render_plan_report(singular).html


def _sweep(sizes, stds) -> SizeSweep:
    return SizeSweep(tuple(sizes), tuple(0.0 for _ in sizes), stds)


def test_plan_size_advice_known_answers():
    sizes = list(range(10, 21))
    k = np.array(sizes, dtype=float)
    steep = np.where(k <= 14, 2.0 ** -(k - 10), 2.0**-4)  # halves per pose up to 14, then flat
    sweep = _sweep(sizes, {"a": list(1 / np.sqrt(k)), "b": list(steep)})
    adv = plan_size_advice(sweep, 12)
    assert adv.n_poses == 14 and not adv.still_improving and adv.gain == SIZE_GAIN
    assert adv.plan_parameter == "b"
    np.testing.assert_allclose(adv.plan_excess, 3.0, rtol=1e-12)  # std(12) / std(14) = 4
    # 1/sqrt(k) alone gains 1/(2k) < 5 % per pose from 10 on; a parameter first determined at 11 counts
    only_sqrt = _sweep(sizes, {"a": list(1 / np.sqrt(k)), "c": [None, *(1 / np.sqrt(k[1:]))]})
    assert plan_size_advice(only_sqrt, 20).n_poses == 11
    still = _sweep(sizes, {"a": list(0.5**k)})
    assert plan_size_advice(still, 15).still_improving
    assert plan_size_advice(_sweep([10], {"a": [1.0]}), 10) is None


# ---------------------------------------------------------------- the score report


def test_score_report_prints_the_scores_numbers(measured, measured_report):
    text = measured_report.read_text(encoding="utf-8")
    plain, doc = _plain(text), measured.to_json()
    assert _headings(text) == [
        "Predicted precision",
        "Weakest directions",
        "Leverage of each pose",
        "Poses to add (5)",
        "Joint coverage",
        "Monte Carlo",
        "Calibration of the measurements",
    ]
    cards = _cards(text)
    eff = doc["d_efficiency"]
    np.testing.assert_allclose(
        _pct(cards["D-efficiency vs optimised plan"]), eff["vs_optimised_plan"], atol=5e-4
    )
    np.testing.assert_allclose(_pct(cards["D-efficiency vs certified bound"]), eff["vs_bound"], atol=5e-4)
    assert cards["chi² / dof"] == f"{doc['measurements']['chi2_per_dof']:.3g}"
    assert "offset.q6 ≡ tool rotation about the q6 axis" in plain
    assert f"chi²/dof = {doc['measurements']['chi2_per_dof']:.3g}" in plain
    assert f"Monte Carlo ({doc['monte_carlo']['n_runs']} simulated sessions" in plain
    # predicted std, after adding, Monte Carlo: to their printed precision
    tables = [_table_rows(t) for t in re.findall(r"<table.*?</table>", text, re.S)]
    precision = {r[0]: r for r in tables[0]}
    for name, std in doc["predicted_std"].items():
        if std is None:
            assert precision[name][3] == "—"
            continue
        np.testing.assert_allclose(float(precision[name][3]), std, rtol=0.05)
        np.testing.assert_allclose(
            float(precision[name][4]), doc["add"]["predicted_std_after"][name], rtol=0.05
        )
    monte = {
        r[0]: r
        for t in tables
        if t[0][:4] == ["parameter", "unit", "predicted 1σ", "empirical 1σ"]
        for r in t
    }
    for name, p in doc["monte_carlo"]["parameters"].items():
        np.testing.assert_allclose(float(monte[name][3]), p["empirical_std"], rtol=0.05)
        np.testing.assert_allclose(float(monte[name][4]), p["ratio"], atol=0.005)
    # leverage: the ten poses the precision leans on most, worst first; the poses to add in deg
    lev = next(t for t in tables if t[0][:2] == ["pose", "log det drop"])[1:]
    assert [r[0] for r in lev] == [str(e["pose"]) for e in doc["leverage"][:10]]
    add = {r[0]: r for t in tables if t[0][:2] == ["pose", "q1"] for r in t}
    for i, q in enumerate(np.rad2deg(measured.add.q_rad)):
        np.testing.assert_allclose([float(v) for v in add[f"add {i + 1}"][1:7]], q, atol=0.005)


def test_score_report_of_a_pose_list_escapes_and_leaves_out_what_it_lacks(pose_list, pose_list_report):
    _, score = pose_list
    text = pose_list_report.read_text(encoding="utf-8")
    assert EVIL not in text and EVIL in " ".join(_parse(text).text)
    headings = _headings(text)
    assert "Monte Carlo" not in headings and "Calibration of the measurements" not in headings
    cards = _cards(text)
    assert "chi² / dof" not in cards
    # scored without --compare-plan: the bound alone
    assert cards["D-efficiency vs optimised plan"] == "—" and score.efficiency.vs_optimised_plan is None
    np.testing.assert_allclose(_pct(cards["D-efficiency vs certified bound"]), score.efficiency.vs_bound, atol=5e-4)
    # without setup and poses the score alone still renders: units from its rule, no coverage
    bare = render_score_report(score)
    assert sorted(bare.figures) == ["leverage"]
    assert "Joint coverage" not in _headings(bare.html)


def test_score_verdict_rules(measured):
    levels = {f.topic: f.level for f in score_verdict(measured)}
    assert levels == {
        "identifiability": "info",
        "precision": "ok",
        "efficiency": "ok",
        "workspace": "ok",
        "noise": "ok",
        "outliers": "ok",
        "monte carlo": "ok",
        "add": "info",
    }
    # without the comparison plan the rule reads the bound, which no plan beats: never a better level
    eff = measured.efficiency
    for vs_bound, level in ((eff.vs_bound, "ok"), (0.9, "info"), (0.7, "warn")):
        bare = dataclasses.replace(eff, vs_optimised_plan=None, optimised_plan_vs_bound=None, vs_bound=vs_bound)
        (found,) = [f for f in score_verdict(dataclasses.replace(measured, efficiency=bare)) if f.topic == "efficiency"]
        assert found.level == level and "of the certified bound" in found.message
        assert "compare_plan=True" in found.message and "optimised plan of the same size" not in found.message
    meas, mc = measured.measurements, measured.monte_carlo
    k4 = mc.names.index("offset.q4")
    empirical = mc.empirical_std.copy()
    empirical[k4] = 2.0 * mc.predicted_std[k4]
    bad_score = dataclasses.replace(
        measured,
        measurements=dataclasses.replace(
            meas,
            noise=noise_check(3.0, meas.noise.dof),
            outliers=(FlaggedPose(EVIL, 0, 1.0, None, 50.0, 1e-9),),
        ),
        monte_carlo=dataclasses.replace(mc, empirical_std=empirical),
        predicted_std={
            **measured.predicted_std,
            "offset.q5": 1.0,
        },  # weak: far above the median of the degrees
    )
    bad = {f.topic: f for f in score_verdict(bad_score)}
    assert {t: bad[t].level for t in ("noise", "outliers", "monte carlo", "precision")} == dict.fromkeys(
        ("noise", "outliers", "monte carlo", "precision"), "warn"
    )
    assert "offset.q4" in bad["monte carlo"].message and "offset.q5" in bad["precision"].message
    assert bad["outliers"].actions[0] == f"check or re-measure poses {EVIL}"
    failed = render_score_report(
        dataclasses.replace(
            bad_score, measurements=dataclasses.replace(bad_score.measurements, converged=False)
        )
    )
    assert "Do not use: the calibration of these measurements did not converge." in failed.html
    steps = re.findall(r"<ol class='next'>(.*?)</ol>", failed.html)[0]
    assert steps.startswith("<li>Run optcal calibrate")  # the solver first, then the outliers


# ---------------------------------------------------------------- generic figures


def test_joint_strips_draw_the_given_angles_and_the_highlighted_poses():
    q = np.array([[0.0, 10.0], [5.0, -20.0], [9.0, 50.0]])
    fig = pose_figures.joint_strips(q, [-10, -30], [10, 40], ["a", "b"], highlight=[False, True, False])
    assert [ax.get_ylabel() for ax in fig.axes] == ["a", "b"]
    plain, marked, outside = fig.axes[1].collections
    np.testing.assert_array_equal(plain.get_offsets()[:, 0], [10.0])
    np.testing.assert_array_equal(marked.get_offsets()[:, 0], [-20.0])
    np.testing.assert_array_equal(outside.get_offsets()[:, 0], [50.0])  # beyond the limit
    assert _pixels(figure_png(fig)).std() > 0.02
    with pytest.raises(ValueError, match=r"q_deg must have shape \(k, 2\), got \(3,\)"):
        pose_figures.joint_strips(q[:, 0], [-10, -30], [10, 40], ["a", "b"])
    with pytest.raises(ValueError, match=r"highlight must be a boolean mask of shape \(3,\)"):
        pose_figures.joint_strips(q, [-10, -30], [10, 40], ["a", "b"], highlight=[True])


def test_positions_3d_and_pose_bars():
    p = np.array([[0.0, 0.0, 0.0], [100.0, 50.0, 20.0], [200.0, -30.0, 80.0]])
    fig = positions_figure.positions_3d(
        p, [1, 2, 3], value_label="order", path="order", landmarks={"origin": [0, 0, 0]}
    )
    ax = fig.axes[0]
    assert ax.name == "3d" and len(fig.axes) == 2  # + colour bar
    np.testing.assert_array_equal(ax.collections[0].get_array(), [1, 2, 3])
    assert [t.get_text() for t in ax.texts] == ["  origin"]
    with pytest.raises(ValueError, match=r"values must have one value per point \(3\)"):
        positions_figure.positions_3d(p, [1, 2])
    fig = pose_figures.pose_bars(["1", "2", "3"], {"drop": [0.5, np.inf, 0.2], "pct": [1.0, 2.0, 3.0]})
    drop, pct = (next(c for c in a.containers if isinstance(c, BarContainer)) for a in fig.axes)
    heights = [b.get_height() for b in drop]
    assert heights[1] == max(heights) and drop[1].get_hatch() == "///"  # infinite: hatched to the top
    np.testing.assert_allclose([b.get_height() for b in pct], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"panels entry 'pct' has 2 values; `labels` has 3"):
        pose_figures.pose_bars(["1", "2", "3"], {"pct": [1.0, 2.0]})


def test_sweep_plot_marks_sizes():
    fig = sweep_figure.sweep_plot([10, 20, 30], {"a": [1.0, 0.5, 0.4]}, marks={"plan: 20": 20})
    ax = fig.axes[0]
    assert [ln.get_xdata()[0] for ln in ax.get_lines()[1:]] == [20.0]
    assert [t.get_text() for t in ax.texts] == ["plan: 20", "a"]  # the mark, then the line's name at its end


# ---------------------------------------------------------------- a real browser


@pytest.mark.parametrize("report", ["plan_report", "measured_report"])
def test_chromium_renders_the_report(report, request, tmp_path):
    path = request.getfixturevalue(report)
    shot = tmp_path / "shot.png"
    _run_chromium(tmp_path, f"--screenshot={shot}", "--window-size=1200,2000", path.as_uri())
    pixels = _pixels(shot.read_bytes())[..., :3]
    assert pixels.shape[:2] == (2000, 1200)
    assert pixels.std() > 0.08, f"screenshot looks blank (pixel std {pixels.std():.3f})"
    background = np.median(pixels.reshape(-1, 3), axis=0)
    assert np.mean(np.abs(pixels - background).max(axis=2) > 0.1) > 0.05  # content, not a bare page

    record, errors, dom = _probe(tmp_path, path)
    assert errors == [], "console output from the report:\n" + "\n".join(errors)
    assert record["resources"] == [], f"the report fetched {record['resources']}"
    expected = [(int(a["width"]), int(a["height"])) for _, a in _images(path.read_text("utf-8"))]
    assert [(w, h) for complete, w, h in record["images"] if complete] == expected  # all decoded
    assert len(_images(dom)) == REPORTS[report]


def test_issue_16_cases_get_the_right_level():
    """Data outside the shared workspace and offsets held at 0 in offsets.csv are WARNs, with a next step."""
    import optcal

    setup = optcal.load_setup(EXAMPLE)
    score = optcal.score(setup, EXAMPLE.parent / "measurements.csv", pool=POOL)
    (ws,) = [f for f in score_verdict(score.score) if f.topic == "workspace"]
    assert ws.level == "warn" and "36 of the 64 poses lie outside the shared workspace" in ws.message
    assert ws.actions and "[base]" in ws.actions[0]
    cal = optcal.calibrate(setup, EXAMPLE.parent / "measurements.csv")
    (datum,) = [f for f in calibration_verdict(cal.result) if f.topic == "datum"]
    assert datum.level == "warn" and "offsets.csv writes 0 for q1, q6" in datum.message
    assert "controller" in datum.message and any("prior on the base" in a for a in datum.actions)


def test_summaries_give_the_right_advice_for_the_two_step_and_for_outliers():
    """Issue 16 (10): the two-step's excess residuals are the method's; outliers advise the robust refit first."""
    import optcal
    from optcal.app.summary import calibration_summary
    from optcal.synthetic.simulation import simulate_measurements
    from tests.helpers import leg_setup, random_poses, truth_away

    setup = leg_setup()
    meas = simulate_measurements(setup, random_poses(setup, 40, seed=2), truth_away(setup), seed=1)
    two = optcal.calibrate(setup, meas, method="two-step").result
    text = calibration_summary(two)
    assert "std_from='residuals'" not in text and "compare with method='lm'" in text
    assert "the two-step estimator is not it" in text.splitlines()[0]
    bad = meas.T_world_tool.copy()
    bad[[3, 11, 17], :3, 3] += 0.01  # three 10 mm outliers
    lm = optcal.calibrate(setup, dataclasses.replace(meas, T_world_tool=bad)).result
    text = calibration_summary(lm)
    assert "refit with loss='huber' before judging the model" in text and "std_from='residuals'" not in text
