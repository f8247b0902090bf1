"""The score report: a scored dataset on one self-contained page, its figures as PNGs beside it.

The report reads the typed :class:`~optcal.planners.scoring.score_result.DatasetScore` (never its
``optcal.score/2`` document) and, for a measurement file, its calibration.
The score carries neither the setup nor a pose list's joint angles: pass
``setup`` and ``poses`` for the units from the registry, the joint limits
and the joint coverage of a pose list. The verdict at the top is the fixed set
of rules of :mod:`optcal.reports.score_verdict_rules`; then one section each for the
predicted precision, the weakest directions, the leverage of each pose, the
poses to add, the joint coverage, the Monte Carlo and the calibration's figures.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from optcal.planners.plan.plan_settings import plan_settings
from optcal.reports import figures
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
from optcal.reports.number_text import percent, std_text
from optcal.reports.pose_figures import joint_strip_values, joint_strips, pose_bars
from optcal.reports.score_verdict_rules import ScoreContext, score_headline, score_verdict
from optcal.reports.verdict import Finding, next_steps

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import Setup
    from optcal.planners.scoring.score_result import DatasetScore, PoseLeverage, PosesToAdd
    from optcal.results.calibration_result import CalibrationResult
    from optcal.synthetic.monte_carlo import MonteCarlo

__all__ = ["render_score_report", "score_figure_calls", "score_sections"]

# the order of "what to do next": a fix of the data before a refit, before more data
_ACTION_ORDER = (
    "solver",
    "outliers",
    "noise",
    "monte carlo",
    "precision",
    "efficiency",
    "add",
    "identifiability",
)
_HOW = {
    "data": "data",
    "prior": "data + prior",
    "fixed": "fixed (prior std 0)",
    "convention": "not identifiable (held by convention)",
}


def _verdict_section(score: DatasetScore, findings: list[Finding]) -> str:
    level, headline = score_headline(score, findings)
    box = verdict_html(
        level,
        headline,
        [(f.level, f.message) for f in findings],
        next_steps(findings, _ACTION_ORDER),
        "nothing; the data are as good as the setup allows.",
    )
    ident, crit, eff, meas = score.identifiability, score.criteria, score.efficiency, score.measurements
    cards = [
        ("poses", f"{score.n_poses} ({'measured' if score.measured else 'pose list'})"),
        ("rank / parameters", f"{ident.rank} / {ident.n_parameters}"),
        ("D-efficiency vs optimised plan", "—" if eff is None or eff.vs_optimised_plan is None
         else percent(eff.vs_optimised_plan)),
        ("D-efficiency vs certified bound", "—" if eff is None else percent(eff.vs_bound)),
    ]
    if meas is not None:
        cards += [
            ("chi² / dof", f"{meas.noise.chi2_per_dof:.3g}"),
            ("outlier poses", str(len(meas.outliers))),
        ]
    else:
        cards.append(("condition number (scaled)", f"{crit.condition_number:.1f}"))
    return box + cards_html(cards)


def _precision_section(score: DatasetScore, ctx: ScoreContext) -> str:
    names = score.information.problem.parameters.names
    by = dict(zip(names, score.identifiability.determined_by, strict=True))
    add = score.add
    after = add.predicted_std_after if add is not None else {}
    rows = []
    for name, v in score.predicted_std.items():
        row = [name, ctx.unit(name), _HOW.get(by.get(name, ""), by.get(name, "")), std_text(v)]
        if add is not None:
            a = after.get(name)
            change = "—" if v is None or a is None else f"{100 * (a / v - 1):+.0f} %"
            row += [std_text(a), change]
        rows.append(row)
    header = ["parameter", "unit", "determined by", "predicted 1σ"]
    if add is not None:
        header += [f"after adding {add.k}", "change"]
    note = (
        f'<p class="note">Predicted 1σ from the noise model and priors at {html.escape(score.evaluated_at)} '
        "(the Cramér–Rao bound of a calibration from these poses); — where nothing determines the parameter."
        + (f" After adding: with the {add.k} poses to add below." if add is not None else "")
        + "</p>"
    )
    return html_table(header, rows, numeric=range(3, len(header))) + note


def _weakest_section(score: DatasetScore) -> str:
    rows = [
        (
            str(k + 1),
            f"{w.singular_value_scaled:#.3g}",
            ", ".join(f"{n} {v:+.2f}" for n, v in w.components.items()),
        )
        for k, w in enumerate(score.weakest)
    ]
    crit = score.criteria
    note = (
        '<p class="note">The smallest singular values of the noise-weighted Jacobian with its columns scaled '
        "to unit norm, and their directions (components above 0.05): the combinations of parameters the data "
        f"determine worst. Condition number {crit.condition_number:.1f}; O1 {crit.O1:.4g}, O2 "
        f"{crit.O2:.4g}, O3 {crit.O3:.4g}, O4 {crit.O4:.4g}; log det {crit.log_det:.2f}.</p>"
    )
    return html_table(("direction", "scaled singular value", "components"), rows, numeric=(1,)) + note


def _drop(entry: PoseLeverage) -> float:
    """log det drop of a leverage entry; None means indispensable (infinite)."""
    return np.inf if entry.log_det_drop is None else entry.log_det_drop


def _leverage(
    score: DatasetScore, ctx: ScoreContext
) -> tuple[Sequence[PoseLeverage], list[int], str]:
    """Leverage entries in the data's order when it is known (else worst first), the top 3, and which order."""
    entries: Sequence[PoseLeverage] = score.leverage
    order = "most leverage first"
    by_label = {e.pose: e for e in entries}
    if ctx.labels is not None and len(by_label) == len(entries) == len(ctx.labels):
        if set(by_label) == {str(v) for v in ctx.labels}:
            entries, order = [by_label[str(v)] for v in ctx.labels], "in the data's order"
    top = sorted(range(len(entries)), key=lambda i: -_drop(entries[i]))[:3]
    return entries, top, order


def _leverage_png(score: DatasetScore, ctx: ScoreContext) -> bytes:
    entries, top, _ = _leverage(score, ctx)
    pct = [np.inf if e.worst_std_increase_percent is None else e.worst_std_increase_percent for e in entries]
    fig = pose_bars(
        [e.pose for e in entries],
        {
            "log det drop\nwithout the pose": [_drop(e) for e in entries],
            "worst std increase\nwithout it [%]": pct,
        },
        highlight_label=f"the {len(top)} tallest bars of each panel",
        top=len(top),
        title="Leverage of each pose: what removing it costs",
    )
    return figure_png(fig)


def _leverage_caption(score: DatasetScore, ctx: ScoreContext) -> str:
    return (
        f"Each pose's leverage, {_leverage(score, ctx)[2]}: the drop of log det without it and the largest "
        "increase of a predicted std; orange: the three tallest bars of each panel (the two measures can rank "
        "poses differently)."
    )


def _increase(pct) -> str:
    return "—" if pct is None or not np.isfinite(pct) else f"{pct:+.1f} %"


def _leverage_table(score: DatasetScore) -> str:
    rows = [
        (
            e.pose,
            f"{_drop(e):.3f}" if np.isfinite(_drop(e)) else "∞",
            _increase(e.worst_std_increase_percent),
            e.parameter,
        )
        for e in score.leverage[:10]
    ]
    note = (
        '<p class="note">The poses the precision leans on most (the ten largest log det drops of '
        f"{len(score.leverage)}): the drop of log det M without the pose, and the largest relative increase of "
        "a predicted std, with its parameter. ∞: the data lose a parameter without the pose.</p>"
    )
    return (
        html_table(
            ("pose", "log det drop", "worst std increase", "parameter"),
            rows,
            numeric=(1, 2),
            classes="compact",
        )
        + note
    )


def _add_section(add: PosesToAdd, ctx: ScoreContext) -> str:
    q_deg, m_deg = np.rad2deg(add.q_rad), np.rad2deg(add.q_measurer_rad)
    joints = list(add.joint_names) if add.k else []
    n_m = m_deg.shape[1] if add.k else 0
    m_names = (
        list(ctx.measurer.joint_names)
        if ctx.measurer is not None and len(ctx.measurer.joint_names) == n_m
        else [f"m{j + 1}" for j in range(n_m)]
    )
    rows = [
        (f"add {i + 1}", *(f"{v:.2f}" for v in q), *(f"{v:.1f}" for v in m))
        for i, (q, m) in enumerate(zip(q_deg, m_deg, strict=True))
    ]
    table = html_table(
        ("pose", *joints, *m_names), rows, numeric=range(1, 1 + len(joints) + n_m), classes="compact"
    )
    note = (
        f'<p class="note">The {add.k} feasible poses that, added to the data, raise log det most (greedy, the '
        "data kept): limb joints and a measurer configuration for each, in deg; the same list is "
        "<code>add.csv</code>.</p>"
    )
    return f'<div class="scroll">{table}</div>{note}'


def _monte_carlo_section(mc: MonteCarlo, ctx: ScoreContext) -> str:
    rows = [
        (
            p.name,
            ctx.unit(p.name),
            f"{p.predicted_std:.2g}",
            f"{p.empirical_std:.2g}",
            f"{p.ratio:.2f}",
            f"{p.rmse:.2g}",
        )
        for p in mc.parameters()
    ]
    tol = 3.0 / np.sqrt(2.0 * max(mc.n_converged, 1))
    note = (
        f'<p class="note">{mc.n_runs} simulated sessions at the same poses with the noise model, each calibrated '
        f"({mc.n_converged} converged). A std estimated from N runs has a relative standard error of about "
        f"1/√(2N): ratios within ±{100 * tol:.0f} % agree at 3σ.</p>"
    )
    header = ("parameter", "unit", "predicted 1σ", "empirical 1σ", "empirical / predicted", "rmse")
    return html_table(header, rows, numeric=range(2, 6)) + note


_CALIBRATION_FIGURES = (
    ("residual_histograms", "Per-pose residual norms before and after calibration (log scale).", None),
    ("pose_residual_bars", "Residual of every pose after calibration; outlier poses in red, labelled.", None),
    (
        "offset_errorbars",
        "Joint offsets, one panel per joint on its own scale, ±1σ (thick) and ±2σ (thin); hollow: held at 0.",
        None,
    ),
    ("tool_positions_3d", "Measured tool positions in the iiwa base frame, coloured by residual.", 760),
)


def render_score_report(
    score: DatasetScore, setup: Setup | None = None, poses: PoseSet | None = None
) -> RenderedReport:
    """Render the report of ``score`` (figures and HTML) without writing anything (:func:`score_sections`)."""
    sections, pngs, subtitle = score_sections(score, setup, poses)
    page = render_page(
        "Dataset score report",
        sections,
        subtitle,
        footer="optcal score report. Figures also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, pngs)


def _coverage_strips(score: DatasetScore, ctx: ScoreContext, setup: Setup | None) -> dict | None:
    """The arguments of the joint coverage's :func:`joint_strips`: the data and the poses to add against
    the limits (None without a chain or joint angles)."""
    add_q = None if score.add is None else score.add.q_rad
    if ctx.chain is None or (ctx.q_rad is None and add_q is None):
        return None
    parts = [q for q in (ctx.q_rad, add_q) if q is not None]
    q_deg, lower, upper, names = joint_strip_values(
        np.vstack(parts), ctx.chain.lower_rad, ctx.chain.upper_rad, ctx.chain.joint_names, ctx.chain.prismatic
    )
    n_data = 0 if ctx.q_rad is None else ctx.q_rad.shape[0]
    added = np.arange(q_deg.shape[0]) >= n_data
    return {
        "q_deg": q_deg,
        "lower_deg": lower,
        "upper_deg": upper,
        "names": names,
        "highlight": added if added.any() else None,
        "highlight_label": "poses to add",
        "margin_deg": None if setup is None else float(np.rad2deg(plan_settings(setup).joint_margin_rad)),
        "title": f"Joint coverage: {n_data} poses" + (f" and {int(added.sum())} to add" if added.any() else ""),
    }


def _coverage_html(png: bytes, setup: Setup | None) -> str:
    return figure_html(
        png,
        "joint coverage",
        "Joint angles of the data (and the poses to add) against the limits"
        + ("; dotted: the planner's joint margin." if setup is not None else "."),
    )


def _calibration_png(name: str, calibration: CalibrationResult) -> bytes:
    return figure_png(getattr(figures, name)(calibration))


def _calibration_html(pngs: dict) -> str:
    """The figures of the measurement file's calibration."""
    note = (
        '<p class="note">The calibration of the measurement file with the setup (method lm); '
        "<code>optcal calibrate --report</code> gives its full report.</p>"
    )
    return note + "".join(
        figure_html(pngs[name], name.replace("_", " "), caption, width) for name, caption, width in _CALIBRATION_FIGURES
    )


def score_figure_calls(
    score: DatasetScore, setup: Setup | None = None, poses: PoseSet | None = None
) -> dict[str, Callable[[], bytes]]:
    """Figure name -> the call that draws it (PNG bytes), one per figure of :func:`score_sections`
    (arguments as there), to be drawn in any order or process."""
    ctx = ScoreContext(score, setup, poses)
    calls: dict[str, Callable[[], bytes]] = {"leverage": lambda: _leverage_png(score, ctx)}
    strips = _coverage_strips(score, ctx, setup)
    if strips is not None:
        calls["joint_coverage"] = lambda: figure_png(joint_strips(**strips))
    if score.calibration is not None:
        calls.update({name: partial(_calibration_png, name, score.calibration) for name, _, _ in _CALIBRATION_FIGURES})
    return calls


def score_sections(
    score: DatasetScore,
    setup: Setup | None = None,
    poses: PoseSet | None = None,
    pngs: Mapping[str, bytes] | None = None,
) -> tuple[list, dict, str]:
    """``(sections, figures, subtitle)`` of the score report.

    Args:
        score: the scored dataset (:func:`optcal.planners.scoring.dataset_score.score_dataset`).
        setup: optional, the setup it was scored with: units from its registry, the
            joint limits and the measurer's joint names (a measurement file's
            calibration carries all but the measurer's names).
        poses: optional, the pose list scored: its joint angles for the joint coverage
            (a measurement file's calibration carries them).

    Sections: the verdict (:func:`score_verdict`), the predicted precision (and
    after adding), the weakest directions, the leverage of each pose, the poses
    to add, the joint coverage, the Monte Carlo and the calibration's figures. ``pngs``: the values of
    :func:`score_figure_calls` where the caller drew them (the demo, with its other figures); None: drawn here.
    """
    ctx = ScoreContext(score, setup, poses)
    findings = score_verdict(score, setup)
    pngs = render_named(score_figure_calls(score, setup, poses)) if pngs is None else dict(pngs)
    sections = [
        ("", _verdict_section(score, findings)),
        ("Predicted precision", _precision_section(score, ctx)),
        ("Weakest directions", _weakest_section(score)),
        (
            "Leverage of each pose",
            figure_html(pngs["leverage"], "leverage", _leverage_caption(score, ctx)) + _leverage_table(score),
        ),
    ]
    if score.add is not None:
        sections.append((f"Poses to add ({score.add.k})", _add_section(score.add, ctx)))
    if "joint_coverage" in pngs:
        sections.append(("Joint coverage", _coverage_html(pngs["joint_coverage"], setup)))
    if score.monte_carlo is not None:
        sections.append(("Monte Carlo", _monte_carlo_section(score.monte_carlo, ctx)))
    if score.calibration is not None:
        sections.append(("Calibration of the measurements", _calibration_html(pngs)))
    subtitle = (
        f"{score.n_poses} poses from {score.source} ({'measured' if score.measured else 'pose list'}, "
        f"{'full pose' if score.use_orientation else 'position only'}); evaluated at {score.evaluated_at}"
    )
    return sections, pngs, subtitle
