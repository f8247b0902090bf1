"""The calibration report: one self-contained HTML file, its figures as PNGs beside it.

``report.html`` embeds every figure as a base64 PNG data URI and carries its
CSS inline (:mod:`.html_page`). The report only reads the result object: the
verdict at the top is :func:`.verdict.calibration_verdict`, then the figures,
the offsets (Table II), the base and tool (Table I), residuals, outlier poses,
what the data cannot identify and the solver's report.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path

import numpy as np

from optcal.reports import figures, pose_figures
from optcal.reports.calibration_tables import (
    frames_tables,
    offsets_table,
    outliers_table,
    residuals_table,
    rms,
)
from optcal.reports.figure_workers import render_named
from optcal.reports.html_page import (
    RenderedReport,
    cards_html,
    figure_html,
    figure_png,
    html_table,
    render_page,
    verdict_html,
)
from optcal.reports.verdict import Finding, calibration_headline, calibration_verdict, next_steps
from optcal.results.calibration_result import STD_KINDS, CalibrationResult
from optcal.results.compliance_result import joint_compliances, loaded_deflections
from optcal.solvers.two_step_valley import valley_note

__all__ = [
    "calibration_figure_calls",
    "calibration_sections",
    "render_calibration_report",
    "write_calibration_report",
]


# ---------------------------------------------------------------- report sections


def _e(text) -> str:
    return html.escape(str(text))


def _verdict_section(result: CalibrationResult, findings: list[Finding]) -> str:
    level, headline = calibration_headline(findings)
    box = verdict_html(
        level,
        headline,
        [(f.level, f.message) for f in findings],
        next_steps(findings),
        "nothing; use the offsets and frames below.",
    )
    after = result.after
    cards = [
        ("position residual after (rms)", f"{rms(after.position_mm):.3g} mm"),
        (
            "orientation residual after (rms)",
            "not measured" if after.orientation_deg is None else f"{rms(after.orientation_deg):.3g}°",
        ),
        ("chi² / dof", f"{result.chi2_per_dof:.3g}"),
        ("rank / parameters", f"{result.identifiability.rank} / {result.identifiability.n_parameters}"),
        ("outlier poses", f"{len(result.outlier_poses())} of {result.problem.n_poses}"),
    ]
    return box + cards_html(cards)


def _identifiability_section(result: CalibrationResult) -> str:
    ident = result.identifiability
    head = (
        f"<p>Rank {ident.rank} of {ident.n_parameters} parameters; {ident.n_estimated} estimated "
        f"({'full pose' if result.problem.use_orientation else 'position-only'} data).</p>"
    )
    reg = result.problem.parameters
    by_prior = [reg[i].name for i in range(len(reg)) if ident.determined_by[i] == "prior"]
    prior_note = (
        f"<p>Not identifiable from the data alone, determined with the datum (the priors): "
        f"{_e(', '.join(by_prior))}.</p>"
        if by_prior
        else ""
    )
    if not ident.unidentifiable:
        if not by_prior:
            return head + "<p>Every parameter is determined by the data.</p>"
        return head + prior_note
    items = []
    for sentence in ident.unidentifiable:
        name = sentence.split(" ", 1)[0].rstrip(":")
        partners = ident.datum_of.get(name, [])
        extra = f". Held at its nominal; absorbed by {', '.join(partners)}." if partners else "."
        items.append(f"<li>{_e(sentence)}{_e(extra)}</li>")
    echoed = None if result.two_step is None else result.two_step.offsets_as_iterated_deg
    note = ""
    if echoed:
        values = ", ".join(f"{j} = {v:+.4f}°" for j, v in echoed.items())
        note = (
            f'<p class="note">The two-step\'s sub-steps also "estimated" {_e(values)}: the data cannot; these '
            "values only echo the start and are folded into the frames.</p>"
        )
    return (
        head
        + prior_note
        + "<p>The data cannot tell these directions apart from others (the datum rule holds them):</p>"
        + f"<ul>{''.join(items)}</ul>"
        + '<p class="note">To determine a held offset give a datum in the setup: a prior on the base '
        "(<code>[base] prior_std_xyz_mm</code>, <code>prior_std_rot_deg</code>), on the tool, or on the "
        "offset itself (<code>[offsets] prior_std_deg</code>).</p>" + note
    )


def _solver_section(result: CalibrationResult) -> str:
    s = result.solver
    rows = [
        ("method", s.method),
        ("converged", "yes" if s.converged else "NO"),
        ("status", f"{s.status}: {s.message}"),
        ("evaluations / Jacobians", f"{s.n_evaluations} / {s.n_jacobians}"),
        ("iterations", "—" if s.iterations is None else str(s.iterations)),
        ("final Gauss-Newton step / std", f"{s.final_step_over_std:.2e}"),
        ("optimality (‖gradient‖∞)", f"{s.optimality:.2e}"),
        ("loss", result.loss),
        ("stds from", result.std_from),
        ("std kind", f"{result.std_kind}: {STD_KINDS[result.std_kind]}"),
        ("start", result.start),
    ]
    valley = valley_note(result.two_step)
    if valley:
        rows.insert(-1, ("two-step stds", valley))
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


_FIGURES = (
    (
        "residual_histograms",
        "Per-pose residual norms before and after calibration (log scale). Green: the noise model's "
        "expected level (mean norm, dashed; 5–95 % band).",
        None,
    ),
    (
        "pose_residual_bars",
        "Residual of every pose after calibration; outlier poses in red, labelled.",
        None,
    ),
    (
        "offset_errorbars",
        "Joint offsets, one panel per joint on its own scale: the estimate with ±1σ (thick) and ±2σ (thin) "
        "bars, its value ± σ under it; hollow: held at 0 by the datum convention (not identifiable).",
        None,
    ),
    ("correlation_heatmap", "Correlation of the estimated parameters; |r| ≥ 0.5 written, > 0.95 bold.", None),
    ("joint_coverage", "Encoder readings of the measured poses against the joint limits.", None),
    ("tool_positions_3d", "Measured tool positions in the iiwa base frame, coloured by residual.", 760),
)


def _figure_png(name: str, result: CalibrationResult) -> bytes:
    return figure_png(getattr(figures, name)(result))


def _loaded_deflection_png(result: CalibrationResult) -> bytes:
    labels, deflection, residual = loaded_deflections(result)
    fig = pose_figures.pose_bars(
        list(labels),
        {"deflection a rigid model leaves [mm]": deflection, "residual after [mm]": residual},
        title="Loaded poses: the tool deflection the compliances explain, and what is left",
    )
    return figure_png(fig)


def _compliance_sections(result: CalibrationResult, pngs: Mapping[str, bytes]) -> list[tuple[str, str]]:
    """With ``[model] compliance``: each joint's compliance and stiffness, and the deflection of the loaded
    poses a rigid model would leave against the calibrated model's residual (its figure from ``pngs``)."""
    rows = joint_compliances(result)
    if not rows:
        return []
    table = html_table(
        ("joint", "compliance", "±1σ", "stiffness 1/c", "determined by"),
        [
            (
                c.joint,
                f"{c.compliance_display:.3g} {c.unit}",
                "—" if not np.isfinite(c.std_display) else f"{c.std_display:.2g}",
                "—" if not np.isfinite(c.stiffness_display) else f"{c.stiffness_display:.4g} {c.stiffness_unit}",
                c.determined_by,
            )
            for c in rows
        ],
        numeric=(1, 2, 3),
    )
    labels, deflection, residual = loaded_deflections(result)
    body = table
    if len(labels):
        body += figure_html(
            pngs["loaded_deflection"],
            "loaded deflection",
            f"Before: a rigid model leaves each loaded pose's deflection unexplained (mean {deflection.mean():.3f} mm, "
            f"max {deflection.max():.3f} mm); after: the calibrated model's residual there (mean "
            f"{residual.mean():.3f} mm).",
        )
    return [("Joint compliance and deflection under load", body)]


def calibration_figure_calls(
    result: CalibrationResult,
    offset_reference_deg: Mapping[str, float] | None = None,
    offset_reference_label: str = "reference",
) -> dict[str, Callable[[], bytes]]:
    """Figure name -> the call that draws it (PNG bytes), one per figure of :func:`calibration_sections`
    (arguments as there), to be drawn in any order or process."""
    calls: dict[str, Callable[[], bytes]] = {name: partial(_figure_png, name, result) for name, _, _ in _FIGURES}
    calls["offset_errorbars"] = lambda: figure_png(
        figures.offset_errorbars(result, offset_reference_deg, offset_reference_label)
    )
    if joint_compliances(result) and len(loaded_deflections(result)[0]):
        calls["loaded_deflection"] = lambda: _loaded_deflection_png(result)
    return calls


def render_calibration_report(
    result: CalibrationResult,
    offset_reference_deg: Mapping[str, float] | None = None,
    offset_reference_label: str = "reference",
) -> RenderedReport:
    """Render the report of ``result`` (figures and HTML) without writing anything.

    Args:
        offset_reference_deg: joint name -> a reference offset [deg] drawn in the offsets'
            panels (the truth of a simulation, the paper's Table II), or None.
        offset_reference_label: its name in the figure's legend.
    """
    sections, pngs, subtitle = calibration_sections(result, offset_reference_deg, offset_reference_label)
    page = render_page(
        "Calibration report",
        sections,
        subtitle,
        footer="optcal calibration report. Figures also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, pngs)


def calibration_sections(
    result: CalibrationResult,
    offset_reference_deg: Mapping[str, float] | None = None,
    offset_reference_label: str = "reference",
    pngs: Mapping[str, bytes] | None = None,
) -> tuple[list, dict, str]:
    """``(sections, figures, subtitle)`` of the calibration report (arguments as :func:`render_calibration_report`).

    ``pngs``: the values of :func:`calibration_figure_calls` where the caller drew them (the demo, with its
    other figures); None: drawn here.
    """
    if pngs is None:
        pngs = render_named(calibration_figure_calls(result, offset_reference_deg, offset_reference_label))
    pngs = dict(pngs)
    findings = calibration_verdict(result)
    fig_html = "".join(
        figure_html(pngs[name], name.replace("_", " "), caption, width) for name, caption, width in _FIGURES
    )
    p = result.problem
    sections = [
        ("", _verdict_section(result, findings)),
        ("Figures", fig_html),
        ("Joint offsets (Table II)", offsets_table(result)),
        ("Base and tool", frames_tables(result)),
        ("Residuals", residuals_table(result)),
        ("Outlier poses", outliers_table(result)),
        ("What the data cannot identify", _identifiability_section(result)),
        *_compliance_sections(result, pngs),
        ("Solver", _solver_section(result)),
    ]
    subtitle = (
        f"{p.n_poses} poses, {'full pose' if p.use_orientation else 'position only'}; joints "
        f"{', '.join(p.chain.joint_names)}; method {result.solver.method}"
    )
    return sections, pngs, subtitle


def write_calibration_report(result: CalibrationResult, out_dir, offset_reference_deg=None) -> Path:
    """Write ``out_dir/report.html`` (self-contained) and ``out_dir/figures/*.png``.

    Everything is rendered before anything is written (:func:`render_calibration_report`);
    each file is written atomically. Returns the path of ``report.html``.
    """
    return render_calibration_report(result, offset_reference_deg).write(out_dir)
