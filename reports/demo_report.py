"""The demo's report: the plan, its score, every fit against the known truth, and the calibration, on one page.

``optcal demo`` simulates a session on a robot whose offsets are known, so the
page can show what a lab never sees: each method's estimates against the
truth, with their errors in their own stds. The plan's, the score's and the
chosen calibration's sections follow, as their own reports show them
(:func:`optcal.reports.plan_report.plan_sections`, :func:`optcal.reports.score_report.score_sections`,
:func:`optcal.reports.calibration_report.calibration_sections`).
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from optcal.reports.calibration_report import calibration_figure_calls, calibration_sections
from optcal.reports.figure_workers import FigureBatch
from optcal.reports.html_page import RenderedReport, html_table, render_page
from optcal.reports.plan_report import plan_figure_calls, plan_sections
from optcal.reports.score_report import score_figure_calls, score_sections

if TYPE_CHECKING:
    from optcal.results.calibration_result import CalibrationResult

__all__ = ["DemoFigures", "render_demo_report"]


def _cell(result: CalibrationResult, joint: str, true_deg: float) -> tuple[str, str]:
    reg = result.problem.parameters
    i = reg.index(f"offset.{joint}")
    value = float(np.rad2deg(result.x[i]))
    std = float(np.rad2deg(result.std[i]))
    how = result.identifiability.determined_by[i]
    if how == "convention" or not np.isfinite(std) or std == 0:
        return f"{value:+.4f} ({how})", "—"
    return f"{value:+.4f} ± {std:.4f}", f"{(value - true_deg) / std:+.1f}"


def _truth_section(fits: dict, truth_deg: dict, main: str) -> str:
    joints = list(truth_deg)
    header = ["joint", "true [deg]"]
    for label in fits:
        header += [f"{label} [deg]", "error / σ"]
    rows = []
    for j in joints:
        row = [j, f"{truth_deg[j]:+.4f}"]
        for result in fits.values():
            row += list(_cell(result, j, truth_deg[j]))
        rows.append(row)
    residual_rows = [
        (
            label,
            f"{r.after.position_mm.mean():.3f}",
            "—" if r.after.orientation_deg is None else f"{r.after.orientation_deg.mean():.4f}",
            f"{r.chi2_per_dof:.2f}",
            r.std_kind if hasattr(r, "std_kind") else "",
            "yes" if r.converged else "NO",
        )
        for label, r in fits.items()
    ]
    note = (
        '<p class="note">The simulated robot\'s true offsets against each fit. From the data alone, q1 and q6 '
        "cannot be told apart from the base and tool rotations: they are held at 0 by the datum convention "
        "(and the two-step's echoes of its start are folded into the frames). With the lab's datum (priors on "
        f"base and tool) all six are determined. The calibration sections below are the <b>{html.escape(main)}</b> "
        "fit's; every fit's files are in its own folder.</p>"
    )
    return (
        '<div class="scroll">'
        + html_table(header, rows, numeric=range(1, len(header)))
        + "</div>"
        + html_table(
            ("fit", "residual mm (mean)", "residual deg (mean)", "chi²/dof", "std kind", "converged"),
            residual_rows,
            numeric=(1, 2, 3),
        )
        + note
    )


class DemoFigures:
    """The demo page's figures, each part's drawn in forked workers from the moment its result is known.

    The demo adds its plan's figures once it has planned and its score's once it has scored, so that they
    are drawn while it goes on simulating and calibrating (a core the demo's own work leaves idle);
    :func:`render_demo_report` adds the calibration's and collects them all. Use as a context manager:
    figures never collected (the demo failed) are given up.
    """

    def __init__(self) -> None:
        self._batch: FigureBatch[tuple[str, str], bytes] = FigureBatch()
        self._parts: dict[str, object] = {}  # part -> the result its figures draw

    def _add(self, part: str, of: object, calls: Callable[[], Mapping[str, Callable[[], bytes]]]) -> None:
        if part in self._parts:
            if self._parts[part] is not of:
                raise ValueError(f"the demo's {part} figures were started for another {part} result")
            return
        self._parts[part] = of
        self._batch.add({(part, name): call for name, call in calls().items()})

    def add_plan(self, plan) -> None:
        """Start drawing the plan's figures (:func:`optcal.reports.plan_report.plan_figure_calls`)."""
        self._add("plan", plan, lambda: plan_figure_calls(plan))

    def add_score(self, score) -> None:
        """Start drawing the score's figures (a score job's result: its ``score`` and ``poses``)."""
        self._add("score", score, lambda: score_figure_calls(score.score, setup=score.score.setup, poses=score.poses))

    def add_calibration(self, result: CalibrationResult, truth_offsets_deg: Mapping[str, float]) -> None:
        """Start drawing the shown calibration's figures, its offsets against the truth."""
        self._add("calibration", result, lambda: calibration_figure_calls(result, truth_offsets_deg, "truth"))

    def pngs(self) -> dict[tuple[str, str], bytes]:
        """Every figure added, (part, name) -> PNG bytes, once all are drawn (here too, beside the workers)."""
        return self._batch.results()

    def close(self) -> None:
        self._batch.close()

    def __enter__(self) -> DemoFigures:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_demo_report(
    plan, score, fits: dict, truth_offsets_deg: dict, main: str, figures: DemoFigures | None = None
) -> RenderedReport:
    """The demo's page: ``fits`` label -> :class:`~optcal.results.calibration_result.CalibrationResult` (``main`` is
    the one whose sections are shown), ``truth_offsets_deg`` joint -> the simulated robot's offset [deg].

    ``figures``: where the caller started drawing some parts' figures already (the same ``plan`` and
    ``score``); the others are added here.
    """
    sections = [("Every fit against the truth", _truth_section(fits, truth_offsets_deg, main))]
    parts: dict[str, tuple[str, Callable[[dict], tuple]]] = {
        "plan": ("Plan", lambda drawn: plan_sections(plan, drawn)),
        "score": (
            "Score of the plan",
            lambda drawn: score_sections(score.score, setup=score.score.setup, poses=score.poses, pngs=drawn),
        ),
        "calibration": (
            f"Calibration ({main})",
            lambda drawn: calibration_sections(fits[main], truth_offsets_deg, "truth", pngs=drawn),
        ),
    }
    # every figure of the three parts its own call, shared among the workers (reports/figure_workers.py)
    with figures or DemoFigures() as started:
        started.add_plan(plan)
        started.add_score(score)
        started.add_calibration(fits[main], truth_offsets_deg)
        drawn = started.pngs()
    pngs: dict[str, bytes] = {}
    for key, (prefix, sections_of) in parts.items():
        part, part_pngs, _ = sections_of({name: png for (k, name), png in drawn.items() if k == key})
        for heading, body in part:
            sections.append((f"{prefix}: {heading}" if heading else prefix, body))
        pngs.update({f"{key}_{name}": png for name, png in part_pngs.items()})
    page = render_page(
        "optcal demo report",
        sections,
        "A simulated lab session on the built-in AR-601M leg beside an iiwa 14, the paper's Table II as the truth",
        footer="optcal demo report. Figures also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, pngs)
