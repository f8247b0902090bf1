"""One noise verdict, one text: the summary, the calibration report and the score report print the same words.

The rule (:func:`optcal.results.noise_check.noise_verdict`) is tested on its own over the chi²/dof
bands, then end to end on a noise model 100 times too large: the command line's summary, the
calibration report and the score report each carry the same warning text.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

import pytest

import optcal.app as jobs
from optcal.app.setup_loading import parse_setup
from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import read_setup_file
from optcal.planners.scoring.dataset_score import score_dataset
from optcal.reports import calibration_report, score_report
from optcal.reports.figure_style import new_figure
from optcal.reports.html_page import figure_png
from optcal.results.noise_check import CHI2_FAR, CHI2_FAR_LOW, CHI2_HIGH, CHI2_LOW, noise_check, noise_verdict

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("chi2", "level", "words"),
    [
        (0.5 * CHI2_FAR_LOW, "warn", "many times too large"),
        (0.5 * (CHI2_FAR_LOW + CHI2_LOW), "info", "pessimistic"),
        (1.0, "ok", "Consistent"),
        (0.5 * (CHI2_HIGH + CHI2_FAR), "warn", "too optimistic"),
        (2.0 * CHI2_FAR, "warn", "misses geometry"),
    ],
)
def test_each_band_of_chi2_has_its_level_and_words(chi2, level, words):
    v = noise_verdict(noise_check(chi2, 500))
    assert v.level == level and words in v.text, v
    assert (v.actions == ()) == (level == "ok")


def test_the_context_changes_the_advice_not_the_rule():
    far_above = noise_check(2.0 * CHI2_FAR, 500)
    assert "says little about the model" in noise_verdict(far_above, method="two-step").text
    robust_first = noise_verdict(far_above, outliers_flagged=True)
    assert "loss='huber'" in robust_first.text and robust_first.actions == ("rerun with loss='huber'",)  # a Python caller's words
    assert noise_verdict(far_above, outliers_flagged=True, loss="huber").text.startswith("Far above")
    scaled = noise_verdict(noise_check(3.0, 500), std_from="residuals")
    assert "model-based stds are too small" not in scaled.text and "scaled by the residuals" in scaled.text
    below = noise_check(0.5 * CHI2_FAR_LOW, 500)
    assert {noise_verdict(below, m).text for m in ("lm", "two-step")} == {noise_verdict(below).text}


_TINY = figure_png(new_figure(0.2, 0.2), dpi=10)


class _NoFigures:
    """Stands for a figure module: every figure is an empty one (the test reads the reports' words)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: new_figure(0.2, 0.2)


def _words_only(monkeypatch) -> None:
    for module in (calibration_report, score_report):
        monkeypatch.setattr(module, "figure_png", lambda fig, *args, **kwargs: _TINY)
        monkeypatch.setattr(module, "figures", _NoFigures())
    monkeypatch.setattr(score_report, "joint_strips", _NoFigures().joint_strips)
    monkeypatch.setattr(score_report, "pose_bars", _NoFigures().pose_bars)


def test_a_noise_model_far_too_large_is_the_same_warning_in_summary_and_both_reports(monkeypatch):
    raw = read_setup_file(ROOT / "examples" / "setup.toml").raw
    raw = {**raw, "noise": {"position_mm": 15.0, "orientation_deg": 1.0}}  # 100x the iiwa's
    raw.pop("measurer")  # the score's pool and bound are not what this test reads
    setup = parse_setup(raw, str(ROOT / "examples" / "setup.toml"), ROOT / "examples")
    poses = read_poses(ROOT / "examples" / "measurements.csv", setup.chain.joint_names, True)
    calibration = jobs.calibrate(setup, poses)
    verdict = calibration.result.noise_verdict
    assert calibration.result.noise_check.verdict == "far below" and verdict.level == "warn"

    summary = calibration.summary()
    _words_only(monkeypatch)
    cal_page = calibration_report.render_calibration_report(calibration.result).html
    score = score_dataset(setup, poses, pool_size=50)
    score_page = score_report.render_score_report(score, setup=setup).html

    assert f"warning: {verdict.text}" in summary and verdict.actions[0] in summary
    assert f"warning: {verdict.text}" in jobs.Score(score, poses).summary()
    for page in (cal_page, score_page):  # each report: the same text on a line badged warn, its action next
        badged = re.findall(r'<li><span class="badge (\w+)">\w+</span>([^<]*)</li>', page)
        assert [lv for lv, msg in badged if verdict.text in html.unescape(msg)] == ["warn"], badged
        assert verdict.actions[0][1:] in html.unescape(page)
