"""The HTML reports of optcal, one import away: calibration, plan and score.

Each report is one self-contained ``report.html`` (figures as PNG data URIs,
CSS inline, no script) with its PNGs in ``figures/`` beside it. This module
only re-exports; the parts live in their own modules:

- :mod:`.html_page`: the page, its CSS, figures as PNG, :class:`RenderedReport`;
- :mod:`.verdict`: the calibration verdict rules; :mod:`.score_verdict_rules`: the score's;
- :mod:`.calibration_report`, :mod:`.plan_report`, :mod:`.score_report`: the reports.
"""

from __future__ import annotations

from optcal.reports.calibration_report import render_calibration_report, write_calibration_report
from optcal.reports.html_page import PNG_SIGNATURE, RenderedReport, figure_png, png_data_uri, write_html
from optcal.reports.plan_report import render_plan_report
from optcal.reports.plan_verdict_rules import plan_verdict
from optcal.reports.score_report import render_score_report
from optcal.reports.score_verdict_rules import score_verdict
from optcal.reports.verdict import (
    CHI2_FAR,
    CHI2_HIGH,
    CHI2_LOW,
    HIGH_CORRELATION,
    WEAK_STD_RATIO,
    Finding,
    calibration_verdict,
    next_steps,
)

__all__ = [
    "CHI2_FAR",
    "CHI2_HIGH",
    "CHI2_LOW",
    "HIGH_CORRELATION",
    "PNG_SIGNATURE",
    "WEAK_STD_RATIO",
    "Finding",
    "RenderedReport",
    "calibration_verdict",
    "figure_png",
    "next_steps",
    "plan_verdict",
    "png_data_uri",
    "render_calibration_report",
    "render_plan_report",
    "render_score_report",
    "score_verdict",
    "write_calibration_report",
    "write_html",
]
